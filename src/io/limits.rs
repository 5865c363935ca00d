//! Limits on what tiltcal reads, checked before a parser sees the text: a
//! file's size, and YAML's nesting (serde_yaml's time grows with the square
//! of the depth: 20,000 levels, 40 KB, took 2.6 s to refuse). Each limit is
//! documented in README and refused with the number.

use std::io::Read;
use std::path::Path;
use thiserror::Error;

/// A calibration file: the paper plan's is about 30 KB.
pub const MAX_CALIBRATION_BYTES: u64 = 4 << 20;
/// A station plan or a node's parameter file.
pub const MAX_PLAN_BYTES: u64 = 1 << 20;
/// Nesting of a YAML document (a calibration's is 6).
pub const MAX_YAML_DEPTH: usize = 64;

#[derive(Debug, Error)]
pub enum LimitError {
    #[error("cannot read: {0}")]
    Io(#[from] std::io::Error),
    #[error("{bytes} bytes or more, beyond the limit of {limit} bytes")]
    TooLarge { bytes: u64, limit: u64 },
    #[error("line {line}: nested deeper than the limit of {limit} levels")]
    TooDeep { line: usize, limit: usize },
}

/// The longest line a CSV may have: a row of numbers is short; an endless
/// line (a device, a binary file) is refused instead of filling memory.
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// Reads through, failing when a line runs past `MAX_LINE_BYTES`.
pub struct LineLimited<R> {
    inner: R,
    since_newline: usize,
}

impl<R> LineLimited<R> {
    pub fn new(inner: R) -> Self {
        Self {
            inner,
            since_newline: 0,
        }
    }
}

impl<R: Read> Read for LineLimited<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        for &b in &buf[..n] {
            self.since_newline = if b == b'\n' {
                0
            } else {
                self.since_newline + 1
            };
            if self.since_newline > MAX_LINE_BYTES {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("a line longer than the limit of {MAX_LINE_BYTES} bytes: not a CSV"),
                ));
            }
        }
        Ok(n)
    }
}

/// The largest fit input (CSV or journal) read whole: 256 MiB.
pub const MAX_FIT_BYTES: u64 = 256 << 20;

/// The file's text, refused unread if it is larger than `limit` bytes.
pub fn read_bounded(path: &Path, limit: u64) -> Result<String, LimitError> {
    let file = std::fs::File::open(path)?;
    let size = file.metadata()?.len();
    if size > limit {
        return Err(LimitError::TooLarge { bytes: size, limit });
    }
    // The file may grow after the check: read no more than the limit allows.
    let mut text = String::new();
    file.take(limit + 1).read_to_string(&mut text)?;
    if text.len() as u64 > limit {
        return Err(LimitError::TooLarge {
            bytes: text.len() as u64,
            limit,
        });
    }
    Ok(text)
}

/// A YAML text within `max_bytes` and `MAX_YAML_DEPTH`, checked before any
/// parser sees it.
pub fn check_yaml(text: &str, max_bytes: u64) -> Result<(), LimitError> {
    if text.len() as u64 > max_bytes {
        return Err(LimitError::TooLarge {
            bytes: text.len() as u64,
            limit: max_bytes,
        });
    }
    check_yaml_depth(text)
}

/// Refuses YAML nested deeper than `MAX_YAML_DEPTH`: block indentation
/// levels, `- ` entries on one line, and `[`/`{` flow collections, counted
/// together (an over-estimate, never an under-estimate, outside strings).
pub fn check_yaml_depth(text: &str) -> Result<(), LimitError> {
    let mut indents: Vec<usize> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let body = line.trim_start();
        if body.is_empty() || body.starts_with('#') {
            continue;
        }
        let indent = line.len() - body.len();
        while indents.last().is_some_and(|&i| i >= indent) {
            indents.pop();
        }
        indents.push(indent);
        let mut rest = body;
        let mut dashes = 0;
        while let Some(r) = rest
            .strip_prefix("- ")
            .or_else(|| rest.strip_prefix('-').filter(|r| r.is_empty()))
        {
            dashes += 1;
            rest = r.trim_start();
        }
        let (mut flow, mut deepest, mut quote) = (0usize, 0usize, None);
        for c in rest.chars() {
            match (quote, c) {
                (Some(q), c) if c == q => quote = None,
                (Some(_), _) => {}
                (None, '"' | '\'') => quote = Some(c),
                (None, '[' | '{') => {
                    flow += 1;
                    deepest = deepest.max(flow);
                }
                (None, ']' | '}') => flow = flow.saturating_sub(1),
                (None, '#') => break,
                _ => {}
            }
        }
        if indents.len() + dashes + deepest > MAX_YAML_DEPTH {
            return Err(LimitError::TooDeep {
                line: n + 1,
                limit: MAX_YAML_DEPTH,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deep_yaml_is_refused_before_parsing_and_ordinary_yaml_passes() {
        let flow = format!("a: {}1{}\n", "[".repeat(20_000), "]".repeat(20_000));
        let started = std::time::Instant::now();
        assert!(matches!(
            check_yaml_depth(&flow),
            Err(LimitError::TooDeep { line: 1, .. })
        ));
        assert!(started.elapsed().as_secs_f64() < 0.1);
        let dashes = format!("{}x\n", "- ".repeat(100));
        assert!(check_yaml_depth(&dashes).is_err());
        let block: String = (0..100)
            .map(|i| format!("{}k{i}:\n", " ".repeat(i)))
            .collect();
        assert!(matches!(
            check_yaml_depth(&block),
            Err(LimitError::TooDeep { line: 65, .. })
        ));
        let example = include_str!("../../params/example_calibration.yaml");
        check_yaml_depth(example).unwrap();
        // Brackets inside strings and comments do not count.
        check_yaml_depth(&format!(
            "a: \"{}\" # {}\n",
            "[".repeat(100),
            "{".repeat(100)
        ))
        .unwrap();
    }

    #[test]
    fn a_file_over_the_limit_is_refused_unread() {
        let p = std::env::temp_dir().join(format!("tiltcal-limit-{}", std::process::id()));
        std::fs::write(&p, vec![b'a'; 2000]).unwrap();
        assert!(matches!(
            read_bounded(&p, 1000),
            Err(LimitError::TooLarge {
                bytes: 2000,
                limit: 1000
            })
        ));
        assert_eq!(read_bounded(&p, 2000).unwrap().len(), 2000);
        std::fs::remove_file(&p).unwrap();
    }
}
