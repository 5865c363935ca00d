//! The recording journal: every accepted station, appended and synced to
//! disk before it is acknowledged, readable without the node.
//!
//! Format: a CSV file, one row per kept (averaged) sample:
//!
//! ```text
//! ax,ay,az,inclination_deg,toolface_deg,station,sample,samples,spread_x,spread_y,spread_z,request,check
//! ```
//!
//! `ax,ay,az` m/s² (one averaged sample), the station's reference angles in
//! degrees, the station id, this row's index within the station and the
//! station's row count, the spread (1σ, m/s²) of the raw samples per axis,
//! `request`, a key of the service request that recorded the station (so a
//! request delivered again, for example after a restart, is answered from the
//! journal instead of being recorded twice; empty if none), and `check`, the FNV-1a 32-bit hash (8 hex digits) of the row's text
//! before `,check`. A station's rows are written in one append and synced,
//! so a crash can only leave a torn tail: a last row without its newline or
//! with a wrong check, or a station with fewer rows than it says. Reading
//! drops such a tail with a warning and never takes it as data; a bad row
//! anywhere else is an error naming the line. `tiltcal fit` reads journals
//! (it recognises the `check` column).

use crate::core::recorder::RecordedStation;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

pub const HEADER: &str = "ax,ay,az,inclination_deg,toolface_deg,station,sample,samples,spread_x,spread_y,spread_z,request,check";

#[derive(Debug, Error)]
pub enum JournalError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error(
        "{}: the journal directory is in use by process {pid} (another tiltcal_tumble?); one recorder per journal",
        dir.display()
    )]
    Locked { dir: PathBuf, pid: u32 },
    #[error("{path}:{line}: {reason}")]
    Corrupt {
        path: String,
        line: usize,
        reason: String,
    },
}

/// A short stable key for any identity text (FNV-1a, 64 bits, hex).
pub fn key(text: &str) -> String {
    let h = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    });
    format!("{h:016x}")
}

fn fnv1a(text: &str) -> u32 {
    text.bytes().fold(0x811c_9dc5u32, |h, b| {
        (h ^ b as u32).wrapping_mul(0x0100_0193)
    })
}

/// The rows of one station, each with its newline.
pub fn encode(station: &RecordedStation) -> String {
    let mut out = String::new();
    let n = station.samples.len();
    for (k, s) in station.samples.iter().enumerate() {
        let body = format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            s[0],
            s[1],
            s[2],
            station.inclination_deg,
            station.toolface_deg,
            station.id,
            k,
            n,
            station.spread[0],
            station.spread[1],
            station.spread[2],
            station.request
        );
        let check = fnv1a(&body);
        out.push_str(&format!("{body},{check:08x}\n"));
    }
    out
}

/// What reading a journal found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Recovered {
    pub stations: Vec<RecordedStation>,
    /// Byte length of the good part (everything before a torn tail).
    pub good_len: usize,
    /// What was dropped, for the log.
    pub warnings: Vec<String>,
}

/// Parses a journal's text. `path` is for messages.
pub fn parse(path: &str, text: &str) -> Result<Recovered, JournalError> {
    let corrupt = |line: usize, reason: String| JournalError::Corrupt {
        path: path.into(),
        line,
        reason,
    };
    let mut out = Recovered::default();
    let Some(header_end) = text.find('\n') else {
        if !text.is_empty() {
            out.warnings.push(format!("{path}: torn header dropped"));
        }
        return Ok(out);
    };
    if &text[..header_end] != HEADER {
        return Err(corrupt(
            1,
            format!("not a tiltcal journal (header `{}`)", &text[..header_end]),
        ));
    }
    let mut offset = header_end + 1;
    out.good_len = offset;
    let mut pending: Option<(RecordedStation, usize)> = None; // station, rows expected
    let mut line_no = 1;
    let mut committed_len = offset;
    while offset < text.len() {
        line_no += 1;
        let rest = &text[offset..];
        let (line, complete) = match rest.find('\n') {
            Some(i) => (&rest[..i], true),
            None => (rest, false),
        };
        let end = offset + line.len() + usize::from(complete);
        let is_last = end >= text.len();
        let parsed = parse_row(line, complete);
        match parsed {
            Err(reason) if is_last => {
                out.warnings.push(format!(
                    "{path}:{line_no}: torn last row dropped ({reason})"
                ));
                break;
            }
            Err(reason) => return Err(corrupt(line_no, reason.to_string())),
            Ok(row) => match take_row(&mut pending, row) {
                Ok(Some(station)) => {
                    out.stations.push(station);
                    committed_len = end;
                }
                Ok(None) => {}
                Err(_) if is_last => {
                    out.warnings.push(format!(
                        "{path}:{line_no}: torn last row dropped (out of sequence)"
                    ));
                    break;
                }
                Err(e) => return Err(corrupt(line_no, e.to_string())),
            },
        }
        offset = end;
    }
    if let Some((station, expected)) = pending {
        out.warnings.push(format!(
            "{path}: station {} has {} of its {expected} rows: torn, dropped",
            station.id,
            station.samples.len()
        ));
    }
    out.good_len = committed_len;
    Ok(out)
}

/// Adds a row to the station it continues (or starts); returns the station
/// once it has all its rows.
fn take_row(
    pending: &mut Option<(RecordedStation, usize)>,
    row: Row,
) -> Result<Option<RecordedStation>, RowError> {
    let (station, expected) = pending.get_or_insert_with(|| {
        (
            RecordedStation {
                id: row.station,
                inclination_deg: row.inclination_deg,
                toolface_deg: row.toolface_deg,
                samples: Vec::new(),
                spread: row.spread,
                request: row.request.clone(),
            },
            row.samples,
        )
    });
    if row.station != station.id || row.sample != station.samples.len() || row.samples != *expected
    {
        return Err(RowError::Sequence {
            sample: row.sample,
            station: row.station,
            due: station.samples.len(),
            due_station: station.id,
        });
    }
    station.samples.push(row.accel);
    if station.samples.len() == *expected {
        return Ok(pending.take().map(|p| p.0));
    }
    Ok(None)
}

struct Row {
    accel: [f64; 3],
    inclination_deg: f64,
    toolface_deg: f64,
    station: u32,
    sample: usize,
    samples: usize,
    spread: [f64; 3],
    request: String,
}

/// What is wrong with one journal row.
#[derive(Debug, Clone, PartialEq, Error)]
enum RowError {
    #[error("no newline")]
    NoNewline,
    #[error("no check column")]
    NoCheck,
    #[error("check does not match")]
    Check,
    #[error("{0} columns, expected 13")]
    Columns(usize),
    #[error("request key `{0}` is not hexadecimal")]
    RequestKey(String),
    #[error("`{0}` is not a finite number")]
    Number(String),
    #[error("`{0}` is not a count")]
    Count(String),
    #[error("spread `{0}` is negative")]
    Spread(String),
    #[error("row {sample} of station {station} where row {due} of station {due_station} was due")]
    Sequence {
        sample: usize,
        station: u32,
        due: usize,
        due_station: u32,
    },
}

fn parse_row(line: &str, complete: bool) -> Result<Row, RowError> {
    if !complete {
        return Err(RowError::NoNewline);
    }
    let (body, check) = line.rsplit_once(',').ok_or(RowError::NoCheck)?;
    if check.len() != 8 || u32::from_str_radix(check, 16).ok() != Some(fnv1a(body)) {
        return Err(RowError::Check);
    }
    let f: Vec<&str> = body.split(',').collect();
    if f.len() != 12 {
        return Err(RowError::Columns(f.len() + 1));
    }
    if !f[11].chars().all(|c| c.is_ascii_hexdigit()) {
        return Err(RowError::RequestKey(f[11].into()));
    }
    let num = |i: usize| match f[i].parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(RowError::Number(f[i].into())),
    };
    let int = |i: usize| {
        f[i].parse::<u64>()
            .map_err(|_| RowError::Count(f[i].into()))
    };
    let spread = [num(8)?, num(9)?, num(10)?];
    if let Some(k) = (0..3).find(|&k| spread[k] < 0.0) {
        return Err(RowError::Spread(f[8 + k].into()));
    }
    Ok(Row {
        accel: [num(0)?, num(1)?, num(2)?],
        inclination_deg: num(3)?,
        toolface_deg: num(4)?,
        station: int(5)? as u32,
        sample: int(6)? as usize,
        samples: int(7)? as usize,
        spread,
        request: f[11].to_string(),
    })
}

/// Whether a file's first line is the journal header.
pub fn is_journal(text: &str) -> bool {
    text.lines().next() == Some(HEADER)
}

/// A journal with lines put before its header (a comment added by hand):
/// read as a CSV it would escape the journal's row checks.
pub fn is_journal_behind_comments(text: &str) -> bool {
    text.lines()
        .map(|l| l.trim_start_matches('\u{feff}'))
        .find(|l| !l.trim().is_empty() && !l.starts_with('#'))
        == Some(HEADER)
        && !is_journal(text)
}

/// An open session journal: appends are synced before they return.
pub struct Journal {
    path: PathBuf,
    file: std::fs::File,
    pub stations: Vec<RecordedStation>,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> JournalError + '_ {
    move |source| JournalError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn sync_dir(dir: &Path) -> Result<(), JournalError> {
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io(dir))
}

impl Journal {
    /// Opens (or creates) a session file, drops a torn tail from disk and
    /// returns what it holds, with the warnings.
    pub fn open(path: &Path) -> Result<(Journal, Vec<String>), JournalError> {
        let dir = path.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let existed = path.exists();
        let file = std::fs::OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)
            .map_err(io(path))?;
        let text = std::fs::read_to_string(path).map_err(io(path))?;
        let mut recovered = parse(&path.display().to_string(), &text)?;
        if text.len() != recovered.good_len || !existed || text.is_empty() {
            // Cut the torn tail (or write the header of a new file) and sync.
            let keep = recovered.good_len;
            file.set_len(keep as u64).map_err(io(path))?;
            if keep == 0 {
                (&file)
                    .write_all(format!("{HEADER}\n").as_bytes())
                    .map_err(io(path))?;
            }
            file.sync_all().map_err(io(path))?;
            sync_dir(dir)?;
        }
        let warnings = std::mem::take(&mut recovered.warnings);
        Ok((
            Journal {
                path: path.to_path_buf(),
                file,
                stations: recovered.stations,
            },
            warnings,
        ))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn next_id(&self) -> u32 {
        self.stations.iter().map(|s| s.id + 1).max().unwrap_or(0)
    }

    /// Appends a station and syncs it to stable storage.
    pub fn append(&mut self, station: RecordedStation) -> Result<(), JournalError> {
        let text = encode(&station);
        let before = self.file.metadata().map_err(io(&self.path))?.len();
        let written = (&self.file)
            .write_all(text.as_bytes())
            .and_then(|_| self.file.sync_data());
        if let Err(e) = written {
            // Leave no half station behind for the next append to follow.
            let _ = self.file.set_len(before);
            let _ = self.file.sync_data();
            return Err(io(&self.path)(e));
        }
        self.stations.push(station);
        Ok(())
    }
}

/// A journal directory held by one recorder: the file `.lock` in it, with
/// the holder's PID. A lock whose process is gone (a kill -9) is taken over;
/// dropping the lock removes it.
#[derive(Debug)]
pub struct JournalLock {
    path: PathBuf,
}

impl JournalLock {
    pub fn acquire(dir: &Path) -> Result<JournalLock, JournalError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join(".lock");
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(format!("{}\n", std::process::id()).as_bytes())
                        .and_then(|_| f.sync_all())
                        .map_err(io(&path))?;
                    return Ok(JournalLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|t| t.trim().parse::<u32>().ok());
                    match holder {
                        Some(pid) if Path::new(&format!("/proc/{pid}")).exists() => {
                            return Err(JournalError::Locked {
                                dir: dir.to_path_buf(),
                                pid,
                            });
                        }
                        // Its holder is gone: a stale lock, taken over.
                        _ => std::fs::remove_file(&path).map_err(io(&path))?,
                    }
                }
                Err(e) => return Err(io(&path)(e)),
            }
        }
        Err(JournalError::Locked {
            dir: dir.to_path_buf(),
            pid: 0,
        })
    }
}

impl Drop for JournalLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Session files in a directory: `session-0001.csv`, ...; the numbers found.
pub fn sessions(dir: &Path) -> Vec<u32> {
    let mut found: Vec<u32> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_prefix("session-")?
                .strip_suffix(".csv")?
                .parse()
                .ok()
        })
        .collect();
    found.sort();
    found
}

pub fn session_path(dir: &Path, n: u32) -> PathBuf {
    dir.join(format!("session-{n:04}.csv"))
}

/// The number of the newest session in `dir`, or 1 when there is none.
pub fn newest_session(dir: &Path) -> u32 {
    sessions(dir).last().copied().unwrap_or(1)
}

/// The stations of the newest session in `dir` (none when there is no session).
pub fn read_newest(dir: &Path) -> Result<Recovered, JournalError> {
    let Some(&n) = sessions(dir).last() else {
        return Ok(Recovered::default());
    };
    let path = session_path(dir, n);
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    parse(&path.display().to_string(), &text)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn station(id: u32) -> RecordedStation {
        RecordedStation {
            id,
            inclination_deg: 3.006,
            toolface_deg: 15.0 + id as f64,
            samples: (0..8)
                .map(|k| [0.1 + k as f64 * 1e-6, -0.2, -9.8])
                .collect(),
            spread: [1e-4, 2e-4, 3e-4],
            request: format!("{id:x}"),
        }
    }

    #[test]
    fn round_trip_and_every_torn_tail_is_dropped() {
        let text = format!("{HEADER}\n{}{}", encode(&station(0)), encode(&station(1)));
        let all = parse("j", &text).unwrap();
        assert_eq!(all.stations, vec![station(0), station(1)]);
        assert_eq!(all.good_len, text.len());
        let one = format!("{HEADER}\n{}", encode(&station(0))).len();
        // Cut anywhere inside station 1: station 0 survives whole, nothing of 1 is read.
        for cut in one..text.len() {
            let r = parse("j", &text[..cut]).unwrap();
            assert_eq!(r.stations, vec![station(0)], "cut at {cut}");
            assert_eq!(r.good_len, one);
            if cut > one {
                assert!(!r.warnings.is_empty(), "cut at {cut} not reported");
            }
        }
        // A flipped digit in the last row is torn; in a middle row it is an error.
        let last = text.rfind("-9.8").unwrap();
        let mut bad = text.clone().into_bytes();
        bad[last + 3] = b'7';
        let r = parse("j", std::str::from_utf8(&bad).unwrap()).unwrap();
        assert_eq!(r.stations.len(), 1);
        let first = text.find("-9.8").unwrap();
        let mut bad = text.into_bytes();
        bad[first + 3] = b'7';
        let e = parse("j", std::str::from_utf8(&bad).unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("j:2:") && e.contains("check"), "{e}");
    }

    /// A negative spread (which the recorder never writes) is no journal
    /// row; a journal behind hand-added comments is told apart from a CSV.
    #[test]
    fn negative_spreads_and_comments_before_the_header_are_recognised() {
        let mut bad = station(0);
        bad.spread = [-1.0, 1e-4, 0.0];
        let text = format!("{HEADER}\n{}{}", encode(&station(1)), encode(&bad));
        let e = parse("j", &text).unwrap_err().to_string();
        assert!(e.contains("j:10") && e.contains("negative"), "{e}");
        let good = format!("{HEADER}\n{}", encode(&station(0)));
        assert!(is_journal(&good) && !is_journal_behind_comments(&good));
        let commented = format!("# stand_accuracy_deg: 0.5, 0.5\n\n{good}");
        assert!(!is_journal(&commented) && is_journal_behind_comments(&commented));
        assert!(!is_journal_behind_comments("# x\nax,ay,az\n"));
    }

    #[test]
    fn open_cuts_a_torn_tail_and_appends_after_it() {
        let dir = std::env::temp_dir().join(format!("tiltcal-journal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = session_path(&dir, 1);
        let (mut j, w) = Journal::open(&path).unwrap();
        assert!(w.is_empty());
        j.append(station(0)).unwrap();
        j.append(station(1)).unwrap();
        drop(j);
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, &text[..text.len() - 30]).unwrap();
        let (mut j, w) = Journal::open(&path).unwrap();
        assert_eq!(j.stations.len(), 1);
        assert!(!w.is_empty(), "the torn tail is reported");
        assert_eq!(j.next_id(), 1);
        j.append(station(1)).unwrap();
        drop(j);
        let (j, w) = Journal::open(&path).unwrap();
        assert!(w.is_empty());
        assert_eq!(j.stations, vec![station(0), station(1)]);
        assert_eq!(sessions(&dir), vec![1]);
        let rows = crate::core::recorder::fit_rows(&j.stations);
        assert_eq!(rows.len(), 16);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
