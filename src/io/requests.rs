//! The recorder's request log, `journal_dir/requests.csv`: every request to
//! `record_station`, `clear` and `refit`, keyed, written and synced when it
//! starts and again with its outcome before the reply. A request delivered
//! again (a client's resend, or, after a restart, a reliable writer's
//! history) is answered from the log and never run again; one that had
//! started but has no outcome (the recorder stopped under it) is refused,
//! since it may have done part of its work.
//!
//! Format: a CSV file with the header below, one row per event:
//! `key,service,state,success,station,count,mean_x,mean_y,mean_z,spread_x,spread_y,spread_z,message,check`
//! where `state` is `started` or `done`, `message` is percent-encoded (`%`,
//! `,`, CR and LF), and `check` the FNV-1a 32-bit hash of the row before
//! `,check`, as in the journal. A torn last row is dropped with a warning.

use crate::io::journal::JournalError;
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

pub const HEADER: &str = "key,service,state,success,station,count,mean_x,mean_y,mean_z,spread_x,spread_y,spread_z,message,check";

/// Which service a request was for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Service {
    RecordStation,
    Clear,
    Refit,
}

impl Service {
    fn name(self) -> &'static str {
        match self {
            Service::RecordStation => "record_station",
            Service::Clear => "clear",
            Service::Refit => "refit",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        [Service::RecordStation, Service::Clear, Service::Refit]
            .into_iter()
            .find(|v| v.name() == s)
    }
}

/// The reply a request got, as the log keeps it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Outcome {
    pub success: bool,
    pub message: String,
    /// For a recorded station: its id, sample count, mean and spread (m/s²);
    /// for a `clear`, `station` is the session it started.
    pub station: u32,
    pub count: u32,
    pub mean: [f64; 3],
    pub spread: [f64; 3],
}

/// What the log knows of a request.
#[derive(Debug, Clone, PartialEq)]
pub enum Logged {
    /// It started and has no outcome: the recorder stopped under it.
    Interrupted(Service),
    Done(Service, Outcome),
}

fn fnv1a(text: &str) -> u32 {
    text.bytes().fold(0x811c_9dc5u32, |h, b| {
        (h ^ b as u32).wrapping_mul(0x0100_0193)
    })
}

fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '%' => out.push_str("%25"),
            ',' => out.push_str("%2C"),
            '\n' => out.push_str("%0A"),
            '\r' => out.push_str("%0D"),
            c => out.push(c),
        }
    }
    out
}

fn unescape(s: &str) -> Option<String> {
    let mut out = String::with_capacity(s.len());
    let mut it = s.chars();
    while let Some(c) = it.next() {
        if c == '%' {
            let hex: String = it.by_ref().take(2).collect();
            out.push(u8::from_str_radix(&hex, 16).ok()? as char);
        } else {
            out.push(c);
        }
    }
    Some(out)
}

fn row(key: &str, service: Service, state: &str, o: &Outcome) -> String {
    let body = format!(
        "{key},{},{state},{},{},{},{},{},{},{},{},{},{}",
        service.name(),
        o.success,
        o.station,
        o.count,
        o.mean[0],
        o.mean[1],
        o.mean[2],
        o.spread[0],
        o.spread[1],
        o.spread[2],
        escape(&o.message)
    );
    format!("{body},{:08x}\n", fnv1a(&body))
}

/// One row read back: the key, and what it says.
fn parse_row(line: &str) -> Option<(String, Logged)> {
    let (body, check) = line.rsplit_once(',')?;
    if u32::from_str_radix(check, 16).ok()? != fnv1a(body) {
        return None;
    }
    let f: Vec<&str> = body.split(',').collect();
    if f.len() != 13 {
        return None;
    }
    let service = Service::parse(f[1])?;
    let num = |i: usize| f[i].parse::<f64>().ok().filter(|v| v.is_finite());
    let logged = match f[2] {
        "started" => Logged::Interrupted(service),
        "done" => Logged::Done(
            service,
            Outcome {
                success: f[3].parse().ok()?,
                station: f[4].parse().ok()?,
                count: f[5].parse().ok()?,
                mean: [num(6)?, num(7)?, num(8)?],
                spread: [num(9)?, num(10)?, num(11)?],
                message: unescape(f[12])?,
            },
        ),
        _ => return None,
    };
    Some((f[0].to_string(), logged))
}

/// The open log: what every key got, appends synced before they return.
pub struct RequestLog {
    path: PathBuf,
    file: std::fs::File,
    entries: HashMap<String, Logged>,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> JournalError + '_ {
    move |source| JournalError::Io {
        path: path.display().to_string(),
        source,
    }
}

impl RequestLog {
    /// Opens (or starts) `dir/requests.csv`; a torn last row is cut off
    /// with a warning; a bad row elsewhere is an error naming its line.
    pub fn open(dir: &Path) -> Result<(RequestLog, Vec<String>), JournalError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join("requests.csv");
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(io(&path)(e)),
        };
        let (entries, good_len, warnings) = Self::parse(&path, &text)?;
        let file = std::fs::OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&path)
            .map_err(io(&path))?;
        if good_len != text.len() || text.is_empty() {
            file.set_len(good_len as u64).map_err(io(&path))?;
            if good_len == 0 {
                (&file)
                    .write_all(format!("{HEADER}\n").as_bytes())
                    .map_err(io(&path))?;
            }
            file.sync_all().map_err(io(&path))?;
        }
        Ok((
            RequestLog {
                path,
                file,
                entries,
            },
            warnings,
        ))
    }

    #[allow(clippy::type_complexity)]
    fn parse(
        path: &Path,
        text: &str,
    ) -> Result<(HashMap<String, Logged>, usize, Vec<String>), JournalError> {
        let mut entries = HashMap::new();
        let mut warnings = Vec::new();
        let Some(header_end) = text.find('\n') else {
            return Ok((entries, 0, warnings));
        };
        if &text[..header_end] != HEADER {
            return Err(JournalError::Corrupt {
                path: path.display().to_string(),
                line: 1,
                reason: "not a tiltcal request log".into(),
            });
        }
        let mut offset = header_end + 1;
        let mut line_no = 1;
        while offset < text.len() {
            line_no += 1;
            let rest = &text[offset..];
            let (line, end) = match rest.find('\n') {
                Some(i) => (&rest[..i], offset + i + 1),
                None => (rest, text.len()),
            };
            let complete = end <= text.len() && text[..end].ends_with('\n');
            match parse_row(line).filter(|_| complete) {
                Some((key, logged)) => {
                    entries.insert(key, logged);
                }
                None if end >= text.len() => {
                    warnings.push(format!(
                        "{}:{line_no}: torn last row dropped",
                        path.display()
                    ));
                    return Ok((entries, offset, warnings));
                }
                None => {
                    return Err(JournalError::Corrupt {
                        path: path.display().to_string(),
                        line: line_no,
                        reason: "not a request log row (or its check does not match)".into(),
                    });
                }
            }
            offset = end;
        }
        Ok((entries, offset, warnings))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// What `dir/requests.csv` holds, read only (while a recorder may be
    /// writing it: a torn last row is left out, not cut).
    pub fn read(dir: &Path) -> Result<HashMap<String, Logged>, JournalError> {
        let path = dir.join("requests.csv");
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        Ok(Self::parse(&path, &text)?.0)
    }

    pub fn get(&self, key: &str) -> Option<&Logged> {
        self.entries.get(key)
    }

    fn append(&mut self, key: &str, text: &str, logged: Logged) -> Result<(), JournalError> {
        (&self.file)
            .write_all(text.as_bytes())
            .and_then(|_| self.file.sync_data())
            .map_err(io(&self.path))?;
        self.entries.insert(key.to_string(), logged);
        Ok(())
    }

    /// A request starts: logged (and synced) before any of its work.
    pub fn started(&mut self, key: &str, service: Service) -> Result<(), JournalError> {
        let text = row(key, service, "started", &Outcome::default());
        self.append(key, &text, Logged::Interrupted(service))
    }

    /// Its outcome: logged (and synced) before the reply goes out.
    pub fn done(
        &mut self,
        key: &str,
        service: Service,
        outcome: Outcome,
    ) -> Result<(), JournalError> {
        let text = row(key, service, "done", &outcome);
        self.append(key, &text, Logged::Done(service, outcome))
    }

    /// Whether a logged, successful refit's message contains `mark` (its
    /// calibration's id).
    pub fn refit_succeeded(&self, mark: &str) -> bool {
        self.entries.values().any(|l| {
            matches!(l, Logged::Done(Service::Refit, o) if o.success && o.message.contains(mark))
        })
    }

    /// The highest session a logged `clear` started (its message names it).
    pub fn sessions_started(&self) -> impl Iterator<Item = u32> + '_ {
        self.entries.values().filter_map(|l| match l {
            Logged::Done(Service::Clear, o) if o.success => Some(o.station),
            _ => None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outcomes_survive_a_reopen_and_a_torn_tail_is_dropped() {
        let dir = std::env::temp_dir().join(format!("tiltcal-requests-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (mut log, w) = RequestLog::open(&dir).unwrap();
        assert!(w.is_empty());
        let outcome = Outcome {
            success: false,
            message: "not recorded: no data, arriving\nat all 100%".into(),
            ..Outcome::default()
        };
        log.started("aa", Service::RecordStation).unwrap();
        log.done("aa", Service::RecordStation, outcome.clone())
            .unwrap();
        log.started("bb", Service::Refit).unwrap();
        drop(log);
        // A torn row at the end (a crash mid-write).
        let path = dir.join("requests.csv");
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("cc,clear,done,tr");
        std::fs::write(&path, &text).unwrap();
        let (log, w) = RequestLog::open(&dir).unwrap();
        assert_eq!(w.len(), 1, "{w:?}");
        assert_eq!(
            log.get("aa"),
            Some(&Logged::Done(Service::RecordStation, outcome))
        );
        assert_eq!(log.get("bb"), Some(&Logged::Interrupted(Service::Refit)));
        assert_eq!(log.get("cc"), None);
        assert!(!std::fs::read_to_string(&path).unwrap().contains("cc,"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
