//! The small CSV dialect pose trackers write: one record per line, fields separated by commas
//! (OpenFace writes ", ", so fields are trimmed) or, in a line without commas, by whitespace
//! (numpy's `savetxt` default). No quoting: pose tables hold numbers and plain column names.
//! Empty fields and `nan` spellings (`nan`, `NaN`, `-nan`, `-nan(ind)`) read as NaN, so a
//! frame without a face reads as a non-finite row rather than an error.

use std::path::Path;

use crate::error::{AugmentError, Result};

/// One non-blank line: its 1-based line number and its trimmed fields.
#[derive(Debug, Clone)]
pub(crate) struct Record<'a> {
    pub line: usize,
    pub fields: Vec<&'a str>,
}

/// Reads the whole file as UTF-8 text (a pose CSV is small; the allocation is the file's
/// real length).
pub(crate) fn read_text(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| AugmentError::io(path, "read the file", e))?;
    String::from_utf8(bytes)
        .map_err(|e| AugmentError::track(path, format!("not a text file ({e})")))
}

/// The records of `text`; blank lines are skipped.
pub(crate) fn records(text: &str) -> Vec<Record<'_>> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| Record {
            line: i + 1,
            fields: split_fields(l.trim_end_matches('\r')),
        })
        .collect()
}

fn split_fields(line: &str) -> Vec<&str> {
    if line.contains(',') {
        line.split(',').map(str::trim).collect()
    } else {
        line.split_whitespace().collect()
    }
}

/// A field as a number: `Some(NaN)` for empty and nan spellings, `None` when it is not a
/// number at all.
pub(crate) fn parse_number(field: &str) -> Option<f64> {
    let f = field.trim();
    if f.is_empty() {
        return Some(f64::NAN);
    }
    let unsigned = f.trim_start_matches(['+', '-']);
    // Bytes, not a str slice: the third byte may fall inside a multi-byte character.
    if unsigned.len() >= 3 && unsigned.as_bytes()[..3].eq_ignore_ascii_case(b"nan") {
        return Some(f64::NAN);
    }
    f.parse::<f64>().ok()
}

/// Whether a record is a header (some field is not a number).
pub(crate) fn is_header(record: &Record) -> bool {
    record.fields.iter().any(|f| parse_number(f).is_none())
}

/// Rows of exactly `width` numbers, after an optional header line; `what` names the values
/// for error messages ("3 rotation-vector components").
pub(crate) fn numeric_rows(
    path: &Path,
    text: &str,
    width: usize,
    what: &str,
) -> Result<Vec<Vec<f64>>> {
    let mut records = records(text);
    if records.first().is_some_and(is_header) {
        records.remove(0);
    }
    if records.is_empty() {
        return Err(AugmentError::track(path, "no data rows"));
    }
    records
        .iter()
        .map(|r| {
            if r.fields.len() != width {
                return Err(AugmentError::track(
                    path,
                    format!(
                        "line {}: {} values, expected {width} ({what})",
                        r.line,
                        r.fields.len()
                    ),
                ));
            }
            r.fields
                .iter()
                .enumerate()
                .map(|(c, f)| {
                    parse_number(f).ok_or_else(|| {
                        AugmentError::track(
                            path,
                            format!("line {}, column {}: {f:?} is not a number", r.line, c + 1),
                        )
                    })
                })
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_split_on_commas_or_whitespace_and_trim() {
        let r = records("frame, face_id,timestamp\n\n1 2\t3\r\n");
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].fields, ["frame", "face_id", "timestamp"]);
        assert_eq!((r[1].line, r[1].fields.clone()), (3, vec!["1", "2", "3"]));
    }

    #[test]
    fn nan_spellings_and_empty_fields_are_nan_but_words_are_not_numbers() {
        for f in ["", " ", "nan", "NaN", "-nan", "-nan(ind)", "+NAN"] {
            assert!(parse_number(f).unwrap().is_nan(), "{f:?}");
        }
        assert_eq!(parse_number(" -0.25 "), Some(-0.25));
        assert_eq!(parse_number("1e-3"), Some(1e-3));
        assert!(parse_number("abc").is_none());
        assert!(parse_number("pose_Rx").is_none());
        assert!(parse_number("na").is_none());
    }
}
