//! CSV rows in and out. Columns are found by name; extra columns are
//! ignored. Accelerations are m/s² in files and g inside.
//! Parsing works on any reader, so it is tested without files.

use crate::core::attitude::{Attitude, STANDARD_GRAVITY, wrap_toolface};
use crate::core::stations::TestRow;
use crate::core::stations::{FitRow, StandAccuracy, check_fit_values};
use nalgebra::Vector3;
use std::io::Read;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum CsvError {
    #[error("{path}: {reason}")]
    File { path: String, reason: String },
    #[error("{path}: missing column `{column}` (header has: {header})")]
    MissingColumn {
        path: String,
        column: String,
        header: String,
    },
    #[error("{path}:{line}: column `{column}`: {reason}")]
    Value {
        path: String,
        line: u64,
        column: String,
        reason: String,
    },
    #[error("{path}: no data rows")]
    NoRows { path: String },
}

/// A parsed table: the named numeric columns asked for, row by row.
struct Table {
    rows: Vec<Vec<Option<f64>>>,
    /// The file line of each row.
    lines: Vec<u64>,
}

fn read_table(
    path: &str,
    reader: impl Read,
    required: &[&str],
    optional: &[&str],
) -> Result<Table, CsvError> {
    let mut rows = Vec::new();
    let mut lines = Vec::new();
    stream_table(path, reader, required, optional, |line, row| {
        rows.push(row.to_vec());
        lines.push(line);
        Ok::<(), CsvError>(())
    })?;
    Ok(Table { rows, lines })
}

/// The named numeric columns, row by row, to `each` with the row's line; no
/// row is kept. Returns the number of rows.
fn stream_table<E: From<CsvError>>(
    path: &str,
    reader: impl Read,
    required: &[&str],
    optional: &[&str],
    mut each: impl FnMut(u64, &[Option<f64>]) -> Result<(), E>,
) -> Result<u64, E> {
    let mut csv = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(crate::io::limits::LineLimited::new(reader));
    let header = csv
        .headers()
        .map_err(|e| CsvError::File {
            path: path.into(),
            reason: e.to_string(),
        })?
        .clone();
    let find = |name: &str| header.iter().position(|h| h == name);
    let mut columns = Vec::new();
    for &name in required {
        columns.push(Some(find(name).ok_or_else(|| CsvError::MissingColumn {
            path: path.into(),
            column: name.into(),
            header: header.iter().collect::<Vec<_>>().join(","),
        })?));
    }
    for &name in optional {
        columns.push(find(name));
    }
    let names: Vec<&str> = required.iter().chain(optional).copied().collect();
    let mut count = 0u64;
    let mut row = Vec::with_capacity(columns.len());
    for record in csv.records() {
        let record = record.map_err(|e| {
            let line = e.position().map(|p| p.line()).unwrap_or(0);
            CsvError::Value {
                path: path.into(),
                line,
                column: "(row)".into(),
                reason: e.to_string(),
            }
        })?;
        let line = record.position().map(|p| p.line()).unwrap_or(0);
        row.clear();
        for (col, name) in columns.iter().zip(&names) {
            let Some(index) = col else {
                row.push(None);
                continue;
            };
            let text = record.get(*index).unwrap_or("");
            let value = text.parse::<f64>().map_err(|_| CsvError::Value {
                path: path.into(),
                line,
                column: name.to_string(),
                reason: if text.is_empty() {
                    "empty value".into()
                } else {
                    format!("`{text}` is not a number")
                },
            })?;
            if !value.is_finite() {
                return Err(CsvError::Value {
                    path: path.into(),
                    line,
                    column: name.to_string(),
                    reason: format!("`{text}` is not finite"),
                }
                .into());
            }
            row.push(Some(value));
        }
        each(line, &row)?;
        count += 1;
    }
    if count == 0 {
        return Err(CsvError::NoRows { path: path.into() }.into());
    }
    Ok(count)
}

fn accel(r: &[Option<f64>]) -> Vector3<f64> {
    Vector3::new(r[0].unwrap(), r[1].unwrap(), r[2].unwrap()) / STANDARD_GRAVITY
}

fn attitude(i: Option<f64>, t: Option<f64>) -> Attitude {
    reference(i.unwrap(), t.unwrap())
}

/// A stand's reference in degrees as a fit row takes it (tool face wrapped
/// to [0, 2π)); a bag's rows use it too, so both give the same calibration.
pub fn reference(inclination_deg: f64, toolface_deg: f64) -> Attitude {
    let a = Attitude::from_degrees(inclination_deg, toolface_deg);
    Attitude {
        inclination: a.inclination,
        toolface: wrap_toolface(a.toolface),
    }
}

const ACCEL: [&str; 3] = ["ax", "ay", "az"];
const REFERENCE: [&str; 5] = ["ax", "ay", "az", "inclination_deg", "toolface_deg"];

/// A number as a reader would write it: plain, or in exponent form when huge or tiny.
pub fn short(v: f64) -> String {
    if v == 0.0 || (1e-4..1e9).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// The comment a stand's export (or `tiltcal simulate`) puts before the
/// header to say how well its references are known.
pub const STAND_ACCURACY_COMMENT: &str = "# stand_accuracy_deg:";

/// The declaration line for `accuracy`.
pub fn stand_accuracy_comment(accuracy: &StandAccuracy) -> String {
    let values: Vec<String> = accuracy.declared_degrees().into_iter().map(short).collect();
    format!("{STAND_ACCURACY_COMMENT} {}", values.join(", "))
}

/// The stand accuracy a fit CSV declares in a comment line (anywhere, as
/// the reader skips every `#` line), if it does. Spacing and case of the
/// key are free; a bad value, a comment that names the key but is no
/// declaration, or a second declaration is refused naming the line.
pub fn declared_stand_accuracy(path: &str, text: &str) -> Result<Option<StandAccuracy>, CsvError> {
    let refuse = |line: usize, reason: String| CsvError::Value {
        path: path.into(),
        line: line as u64,
        column: "stand_accuracy_deg".into(),
        reason,
    };
    let mut found: Option<(usize, StandAccuracy)> = None;
    for (n, line) in text.lines().enumerate() {
        let Some(body) = line.trim_start_matches('\u{feff}').strip_prefix('#') else {
            continue;
        };
        let body = body.trim();
        let lower = body.to_ascii_lowercase();
        if !lower.contains("stand_accuracy") {
            continue;
        }
        let values = lower
            .strip_prefix("stand_accuracy_deg")
            .and_then(|rest| rest.trim_start().strip_prefix(':'))
            .ok_or_else(|| {
                refuse(
                    n + 1,
                    format!(
                        "`{body}` is no declaration: write `{STAND_ACCURACY_COMMENT} I, T` \
                         (or I, T, O, W with shared errors)"
                    ),
                )
            })?;
        let values: Result<Vec<f64>, _> = values.split(',').map(|v| v.trim().parse()).collect();
        let accuracy = values
            .map_err(|e| format!("`{body}`: {e}"))
            .and_then(|v| StandAccuracy::checked_degrees(&v))
            .map_err(|reason| refuse(n + 1, reason))?;
        if let Some((first, _)) = found {
            return Err(refuse(
                n + 1,
                format!("a second declaration (the first is on line {})", first + 1),
            ));
        }
        found = Some((n, accuracy));
    }
    Ok(found.map(|(_, a)| a))
}

/// Rows for `tiltcal fit`.
pub fn read_fit_rows(path: &str, reader: impl Read) -> Result<Vec<FitRow>, CsvError> {
    let table = read_table(path, reader, &REFERENCE, &[])?;
    for (r, &line) in table.rows.iter().zip(&table.lines) {
        let a = accel(r);
        check_fit_values(a.into(), r[3].unwrap(), r[4].unwrap()).map_err(|e| CsvError::Value {
            path: path.into(),
            line,
            column: e.column.into(),
            reason: format!(
                "{} is beyond the plausible range {}",
                if e.column.starts_with('a') {
                    format!("{} m/s²", short(e.value * STANDARD_GRAVITY))
                } else {
                    short(e.value)
                },
                e.range
            ),
        })?;
    }
    Ok(table
        .rows
        .iter()
        .map(|r| FitRow {
            accel_g: accel(r),
            reference: attitude(r[3], r[4]),
        })
        .collect())
}

/// Accelerations in m/s², as g.
pub fn read_accel_rows(path: &str, reader: impl Read) -> Result<Vec<Vector3<f64>>, CsvError> {
    Ok(read_accel_lines(path, reader)?
        .into_iter()
        .map(|(_, a)| a / STANDARD_GRAVITY)
        .collect())
}

/// Accelerations as the file has them (the calibration's input unit:
/// m/s², or e.g. counts for a stand-free calibration), each with its line.
pub fn read_accel_lines(
    path: &str,
    reader: impl Read,
) -> Result<Vec<(u64, Vector3<f64>)>, CsvError> {
    let table = read_table(path, reader, &ACCEL, &[])?;
    Ok(table
        .lines
        .iter()
        .zip(&table.rows)
        .map(|(&l, r)| (l, Vector3::new(r[0].unwrap(), r[1].unwrap(), r[2].unwrap())))
        .collect())
}

/// Streams accelerations as the file has them, row by row, with their
/// lines: memory does not grow with the file.
pub fn for_each_accel_row<E: From<CsvError>>(
    path: &str,
    reader: impl Read,
    mut each: impl FnMut(u64, Vector3<f64>) -> Result<(), E>,
) -> Result<u64, E> {
    stream_table(path, reader, &ACCEL, &[], |line, r| {
        each(
            line,
            Vector3::new(r[0].unwrap(), r[1].unwrap(), r[2].unwrap()),
        )
    })
}

/// The columns of a recording: a continuous stream, for `fit
/// --reference-free` and `check`.
pub const RECORDING_COLUMNS: [&str; 4] = ["time_s", "ax", "ay", "az"];

/// A continuous recording: times (s) and accelerations in any linear unit.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub times: Vec<f64>,
    pub samples: Vec<Vector3<f64>>,
    /// The file line of each sample.
    pub lines: Vec<u64>,
}

pub fn read_recording(path: &str, reader: impl Read) -> Result<Recording, CsvError> {
    let table = read_table(path, reader, &RECORDING_COLUMNS, &[])?;
    let mut recording = Recording {
        times: Vec::with_capacity(table.rows.len()),
        samples: Vec::with_capacity(table.rows.len()),
        lines: table.lines,
    };
    for (k, r) in table.rows.iter().enumerate() {
        let t = r[0].unwrap();
        if let Some(&before) = recording.times.last().filter(|&&b| t <= b) {
            return Err(CsvError::Value {
                path: path.into(),
                line: recording.lines[k],
                column: "time_s".into(),
                reason: format!("{t} does not increase (the row before says {before})"),
            });
        }
        recording.times.push(t);
        recording
            .samples
            .push(Vector3::new(r[1].unwrap(), r[2].unwrap(), r[3].unwrap()));
    }
    Ok(recording)
}

/// The columns of a test set: the sample, the stand's reference, the truth
/// and (from a simulator) the noise floor; the last two are optional.
pub const TEST_COLUMNS: [&str; 9] = [
    "ax",
    "ay",
    "az",
    "inclination_deg",
    "toolface_deg",
    "true_inclination_deg",
    "true_toolface_deg",
    "floor_inclination_deg",
    "floor_toolface_deg",
];

/// Held-out rows with truth for `tiltcal evaluate`.
pub fn read_test_rows(path: &str, reader: impl Read) -> Result<Vec<TestRow>, CsvError> {
    let required = &TEST_COLUMNS[..7];
    let table = read_table(
        path,
        reader,
        required,
        &["floor_inclination_deg", "floor_toolface_deg"],
    )?;
    Ok(table
        .rows
        .iter()
        .map(|r| TestRow {
            accel_g: accel(r),
            reference: attitude(r[3], r[4]),
            truth: attitude(r[5], r[6]),
            floor: r[7].zip(r[8]).map(|(i, t)| attitude(Some(i), Some(t))),
        })
        .collect())
}

/// Writes a header and rows of numbers in the shortest form that reads
/// back to the same f64 (Rust's `{}`).
pub fn write_rows(
    out: &mut impl std::io::Write,
    header: &[&str],
    rows: impl Iterator<Item = Vec<f64>>,
) -> std::io::Result<()> {
    writeln!(out, "{}", header.join(","))?;
    for row in rows {
        write_row(out, &row)?;
    }
    Ok(())
}

/// One row of numbers, as `write_rows` writes them.
pub fn write_row(out: &mut impl std::io::Write, row: &[f64]) -> std::io::Result<()> {
    for (i, v) in row.iter().enumerate() {
        if i > 0 {
            out.write_all(b",")?;
        }
        write!(out, "{v}")?;
    }
    out.write_all(b"\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stand_declaration_is_found_wherever_it_is_written_and_never_dropped() {
        let rows = "ax,ay,az,inclination_deg,toolface_deg\n0,0,-9.8,0,0\n";
        let found =
            |text: &str| declared_stand_accuracy("f.csv", text).map(|a| a.map(|a| a.degrees()));
        assert_eq!(found(rows).unwrap(), None);
        for text in [
            format!("# stand_accuracy_deg: 0.002, 0.001\n{rows}"),
            format!("\u{feff}# stand_accuracy_deg: 0.002, 0.001\n{rows}"),
            format!("\n#stand_accuracy_deg:0.002,0.001\n{rows}"),
            format!("# Stand_Accuracy_Deg : 0.002 , 0.001\n{rows}"),
            format!("{rows}# stand_accuracy_deg: 0.002, 0.001\n"),
        ] {
            let [i, t] = found(&text).unwrap().unwrap_or_else(|| panic!("{text:?}"));
            assert!(
                (i - 0.002).abs() < 1e-15 && (t - 0.001).abs() < 1e-15,
                "{text:?}"
            );
        }
        for (text, line, why) in [
            (
                format!(
                    "# stand_accuracy_deg: 0.001, 0.001\n# stand_accuracy_deg: 0.5, 0.5\n{rows}"
                ),
                2,
                "second declaration",
            ),
            (format!("# stand_accuracy 0.5\n{rows}"), 1, "no declaration"),
            (format!("# stand_accuracy_deg: -1, 0\n{rows}"), 1, "outside"),
        ] {
            let e = found(&text).unwrap_err().to_string();
            assert!(
                e.contains(&format!("f.csv:{line}")) && e.contains(why),
                "{e}"
            );
        }
        // What simulate writes reads back, and stays short for tiny values.
        let tiny = StandAccuracy::from_degrees([1e-320, 0.001]);
        let line = stand_accuracy_comment(&tiny);
        assert!(line.len() < 60, "{line}");
        assert!(found(&format!("{line}\n{rows}")).unwrap().is_some());
        // Shared errors travel with the rows, and only where declared.
        let shared =
            StandAccuracy::from_degrees([0.001, 0.001]).with_shared_degrees([0.0003, 0.0004]);
        let line = stand_accuracy_comment(&shared);
        assert_eq!(line, "# stand_accuracy_deg: 0.001, 0.001, 0.0003, 0.0004");
        let back = declared_stand_accuracy("f.csv", &format!("{line}\n{rows}"))
            .unwrap()
            .unwrap();
        assert!((back.shared_wobble - shared.shared_wobble).abs() < 1e-18);
        let e = found(&format!("# stand_accuracy_deg: 0.001, 0.001, 0.2\n{rows}"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("f.csv:1") && e.contains("four"), "{e}");
    }

    #[test]
    fn columns_by_name_extras_ignored() {
        let text = "toolface_deg,extra,az,ay,ax,inclination_deg\n10,x,-9.8,0,0.1,1.8\n";
        let rows = read_fit_rows("f.csv", text.as_bytes()).unwrap();
        assert_eq!(rows.len(), 1);
        assert!((rows[0].accel_g.z + 9.8 / STANDARD_GRAVITY).abs() < 1e-15);
        assert!((rows[0].reference.toolface.to_degrees() - 10.0).abs() < 1e-12);
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let e =
            read_fit_rows("f.csv", "ax,ay,az,inclination_deg\n1,2,3,4\n".as_bytes()).unwrap_err();
        assert!(
            e.to_string().contains("f.csv") && e.to_string().contains("toolface_deg"),
            "{e}"
        );
        let e = read_fit_rows(
            "f.csv",
            "ax,ay,az,inclination_deg,toolface_deg\n1,2,3,4,5\n1,2,abc,4,5\n".as_bytes(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("f.csv:3: column `az`"), "{e}");
        let e = read_accel_rows("g.csv", "ax,ay,az\n1,NaN,3\n".as_bytes())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("g.csv:2") && e.contains("`ay`") && e.contains("not finite"),
            "{e}"
        );
        let e = read_accel_rows("h.csv", "ax,ay,az\n".as_bytes())
            .unwrap_err()
            .to_string();
        assert!(e.contains("h.csv: no data rows"), "{e}");
    }

    #[test]
    fn numbers_are_written_to_read_back_exactly() {
        let mut out = Vec::new();
        let v = vec![0.1 + 0.2, -9.806_650_000_000_001, 1e-300, 123456.789e10];
        write_rows(&mut out, &["a", "b", "c", "d"], std::iter::once(v.clone())).unwrap();
        let text = String::from_utf8(out).unwrap();
        let line = text.lines().nth(1).unwrap();
        let back: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(back, v);
    }
}
