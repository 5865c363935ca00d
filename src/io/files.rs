//! Writing files so that a crash leaves the old version or the new one,
//! whole: a temporary file in the same directory, synced, renamed over the
//! target, and the directory synced.

use std::io::Write;
use std::path::Path;

/// The file a path finally names: a symbolic link is followed (to a target
/// that may not exist yet), so that writing through it replaces the target
/// and keeps the link.
pub fn resolve_links(path: &Path) -> std::io::Result<std::path::PathBuf> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let target = std::fs::read_link(&p)?;
                p = match p.parent() {
                    Some(dir) if target.is_relative() => dir.join(target),
                    _ => target,
                };
            }
            _ => return Ok(p),
        }
    }
    Err(std::io::Error::other("too many levels of symbolic links"))
}

/// A process id written as digits only.
pub fn process_id(text: &str) -> Option<u32> {
    if text.is_empty() || !text.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    text.parse().ok()
}

/// Removes what writers that were killed before they could clean up left
/// in `dir`: entries named `prefix` and a PID (digits) of a process that is
/// gone, files or directories; a running writer's are kept, and so are
/// another target's whose name begins with ours (`out.csv.tmp5...`).
pub fn remove_stale(dir: &Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.filter_map(|e| e.ok()) {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = file_name.strip_prefix(prefix).and_then(process_id) else {
            continue;
        };
        if !Path::new(&format!("/proc/{pid}")).exists() {
            let path = entry.path();
            let _ = if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            };
        }
    }
}

pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<&std::fs::File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let path = &resolve_links(path)?;
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => {
            return Err(std::io::Error::new(
                std::io::ErrorKind::IsADirectory,
                "is a directory",
            ));
        }
        // A device or a FIFO (/dev/null, a pipe) is written in place: it
        // cannot be replaced atomically, and must never be replaced by a file.
        Ok(m) if !m.is_file() => {
            let file = std::fs::OpenOptions::new().write(true).open(path)?;
            let mut w = std::io::BufWriter::new(&file);
            write(&mut w)?;
            return w.flush();
        }
        _ => {}
    }
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "no file name"))?;
    remove_stale(dir, &format!(".{}.tmp", name.to_string_lossy()));
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        {
            let mut w = std::io::BufWriter::new(&file);
            write(&mut w)?;
            w.flush()?;
        }
        file.sync_all()?;
        std::fs::rename(&tmp, path)?;
        std::fs::File::open(dir)?.sync_all()
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A killed writer's temporary is removed; another target's, whose name
    /// begins with ours, and a running writer's are kept.
    #[test]
    fn only_dead_writers_temporaries_are_removed() {
        let dir = std::env::temp_dir().join(format!("tiltcal-stale-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let dead = dir.join(".out.csv.tmp4000000000");
        let other = dir.join(".out.csv.tmp5.tmp4000000000");
        let running = dir.join(format!(".out.csv.tmp{}", std::process::id()));
        for f in [&dead, &other] {
            std::fs::write(f, "partial").unwrap();
        }
        remove_stale(&dir, ".out.csv.tmp");
        assert!(!dead.exists() && other.exists());
        std::fs::write(&running, "ours").unwrap();
        remove_stale(&dir, ".out.csv.tmp");
        assert!(running.exists());
        assert_eq!(process_id("12a"), None);
        assert_eq!(process_id("42"), Some(42));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn replaces_whole_and_leaves_nothing_on_failure() {
        let dir = std::env::temp_dir().join(format!("tiltcal-files-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.txt");
        write_atomic(&p, |w| w.write_all(b"one")).unwrap();
        write_atomic(&p, |w| w.write_all(b"two")).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "two");
        let err = write_atomic(&p, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "two");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        // Through a symbolic link: the target is replaced, the link stays.
        let link = dir.join("link.txt");
        std::os::unix::fs::symlink("a.txt", &link).unwrap();
        write_atomic(&link, |w| w.write_all(b"three")).unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "three");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
