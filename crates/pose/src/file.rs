//! Pose tracks as text tables: the one set of rules for the CSV and text files that
//! `hava animate --pose-file` and `hava augment-pose` read (the callers read the file and
//! add its path to errors; this module only parses text).
//!
//! - Lines: blank lines and `#` comments are skipped.
//! - Fields: in a line with commas or semicolons, split at each of them and trimmed (OpenFace
//!   writes `", "`), a piece holding spaces or tabs split again there; in a line without
//!   either, split on whitespace (numpy's `savetxt` default). An empty field is a missing
//!   value. No quoting: pose tables hold numbers and plain column names.
//! - Numbers: Rust's float syntax; empty fields and `nan` spellings (`nan`, `NaN`, `-nan`,
//!   `-nan(ind)`) read as NaN, so a frame without a face reads as a non-finite row rather
//!   than an error.
//! - Headers: every line before the first all-number line is a header; after it, a field
//!   that is not a number is an error naming its line and column.
//! - Pose rows ([`rotation_rows`]): with a header naming the rotation columns (`rx,ry,rz`,
//!   `pose_Rx,...` as OpenFace writes them, `x,y,z`, `pitch,yaw,roll`, ...), those columns;
//!   without one, a row of 3 values is the rotation and a longer row gives its last 3 (a
//!   leading frame number or timestamp is common; empty fields a trailing separator leaves
//!   are dropped first).

use std::fmt;

/// One non-blank, non-comment line: its 1-based line number and its trimmed fields.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record<'a> {
    pub line: usize,
    pub fields: Vec<&'a str>,
}

/// Why a table's text is not a pose table. Says the line; the caller names the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TableError {
    /// No data rows (after the header lines).
    NoRows,
    /// A row has another number of values than the table's.
    Width {
        line: usize,
        found: usize,
        expected: usize,
    },
    /// A data row has fewer than the 3 values of a rotation.
    ShortRow { line: usize, found: usize },
    /// A data field is not a number.
    NotANumber {
        line: usize,
        column: usize,
        field: String,
    },
    /// The header puts a rotation column past the end of a row.
    MissingColumn {
        line: usize,
        found: usize,
        column: usize,
    },
}

impl fmt::Display for TableError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TableError::NoRows => f.write_str("no data rows"),
            TableError::Width {
                line,
                found,
                expected,
            } => write!(f, "line {line}: {found} values, expected {expected}"),
            TableError::ShortRow { line, found } => {
                write!(
                    f,
                    "line {line}: {found} values, a pose row needs 3 (x, y, z)"
                )
            }
            TableError::NotANumber {
                line,
                column,
                field,
            } => write!(f, "line {line}, column {column}: {field:?} is not a number"),
            TableError::MissingColumn {
                line,
                found,
                column,
            } => write!(
                f,
                "line {line}: {found} fields, the header puts the rotation in column {column}"
            ),
        }
    }
}

impl std::error::Error for TableError {}

/// The records of `text`; blank lines and `#` comments are skipped.
pub fn records(text: &str) -> Vec<Record<'_>> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| {
            let l = l.trim();
            !l.is_empty() && !l.starts_with('#')
        })
        .map(|(i, l)| Record {
            line: i + 1,
            fields: split_fields(l.trim()),
        })
        .collect()
}

fn split_fields(line: &str) -> Vec<&str> {
    if line.contains([',', ';']) {
        line.split([',', ';'])
            .flat_map(|piece| {
                let piece = piece.trim();
                // An empty piece stays one (missing) field; a piece with spaces is several.
                let split: Vec<&str> = if piece.is_empty() {
                    vec![piece]
                } else {
                    piece.split_whitespace().collect()
                };
                split
            })
            .collect()
    } else {
        line.split_whitespace().collect()
    }
}

/// A field as a number: `Some(NaN)` for empty and nan spellings, `None` when it is not a
/// number at all.
pub fn parse_number(field: &str) -> Option<f64> {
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
pub fn is_header(record: &Record) -> bool {
    record.fields.iter().any(|f| parse_number(f).is_none())
}

/// The header records (every one before the first all-number record) and the data records.
pub fn split_header<'r, 'a>(records: &'r [Record<'a>]) -> (&'r [Record<'a>], &'r [Record<'a>]) {
    let first_data = records
        .iter()
        .position(|r| !is_header(r))
        .unwrap_or(records.len());
    records.split_at(first_data)
}

fn numbers(record: &Record) -> Result<Vec<f64>, TableError> {
    record
        .fields
        .iter()
        .enumerate()
        .map(|(c, f)| {
            parse_number(f).ok_or_else(|| TableError::NotANumber {
                line: record.line,
                column: c + 1,
                field: (*f).to_string(),
            })
        })
        .collect()
}

/// Rows of exactly `width` numbers after the header lines.
pub fn numeric_rows(text: &str, width: usize) -> Result<Vec<Vec<f64>>, TableError> {
    let records = records(text);
    let (_, data) = split_header(&records);
    if data.is_empty() {
        return Err(TableError::NoRows);
    }
    data.iter()
        .map(|r| {
            if r.fields.len() != width {
                return Err(TableError::Width {
                    line: r.line,
                    found: r.fields.len(),
                    expected: width,
                });
            }
            numbers(r)
        })
        .collect()
}

/// Names of rotation columns, in x, y, z order, that a header may use.
const COLUMN_NAMES: [[&str; 3]; 6] = [
    ["rx", "ry", "rz"],
    ["pose_rx", "pose_ry", "pose_rz"],
    ["rot_x", "rot_y", "rot_z"],
    ["x", "y", "z"],
    ["pitch", "yaw", "roll"],
    ["axis_angle_x", "axis_angle_y", "axis_angle_z"],
];

/// The column indices of the rotation in a header line, if it names them.
fn header_columns(fields: &[&str]) -> Option<[usize; 3]> {
    let lower: Vec<String> = fields
        .iter()
        .map(|f| f.trim_matches('"').to_ascii_lowercase())
        .collect();
    COLUMN_NAMES.iter().find_map(|names| {
        let mut cols = [0usize; 3];
        for (k, name) in names.iter().enumerate() {
            cols[k] = lower.iter().position(|f| f == name)?;
        }
        Some(cols)
    })
}

/// The 3 values of each data row (see the module's rules; non-finite values are kept, for
/// the caller to refuse or fill). No data rows give an empty list.
pub fn rotation_rows(text: &str) -> Result<Vec<[f64; 3]>, TableError> {
    let records = records(text);
    let (headers, data) = split_header(&records);
    // The last header naming the columns wins.
    let columns = headers
        .iter()
        .filter_map(|h| header_columns(&h.fields))
        .next_back();
    data.iter()
        .map(|r| {
            let values = numbers(r)?;
            match columns {
                Some(cols) => {
                    let get = |c: usize| {
                        values.get(c).copied().ok_or(TableError::MissingColumn {
                            line: r.line,
                            found: values.len(),
                            column: c + 1,
                        })
                    };
                    Ok([get(cols[0])?, get(cols[1])?, get(cols[2])?])
                }
                None => {
                    let mut len = values.len();
                    while len > 3 && r.fields[len - 1].is_empty() {
                        len -= 1;
                    }
                    if len < 3 {
                        return Err(TableError::ShortRow {
                            line: r.line,
                            found: len,
                        });
                    }
                    Ok([values[len - 3], values[len - 2], values[len - 1]])
                }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_split_on_commas_semicolons_or_whitespace_and_trim() {
        let r = records("frame, face_id,timestamp\n\n# note\n1 2\t3\r\n7;1; 2 ,3\n");
        assert_eq!(r.len(), 3);
        assert_eq!(r[0].fields, ["frame", "face_id", "timestamp"]);
        assert_eq!((r[1].line, r[1].fields.clone()), (4, vec!["1", "2", "3"]));
        assert_eq!(r[2].fields, ["7", "1", "2", "3"]);
        assert_eq!(records("1,,2")[0].fields, ["1", "", "2"]);
        assert_eq!(records("1, 2 3")[0].fields, ["1", "2", "3"]);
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

    #[test]
    fn headers_comments_and_leading_columns_are_tolerated() {
        let text = "# exported\nframe,time,rx,ry,rz\n0,0.0,0.1,0.2,0.3\n1,0.1,0.4,0.5,0.6\n";
        assert_eq!(
            rotation_rows(text).unwrap(),
            vec![[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]
        );
        let openface = "frame, pose_Rz, pose_Rx, pose_Ry\n1, 3, 1, 2\n";
        assert_eq!(rotation_rows(openface).unwrap(), vec![[1.0, 2.0, 3.0]]);
        let bare = "1 2 3\n4\t5\t6\n";
        assert_eq!(
            rotation_rows(bare).unwrap(),
            vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
        );
        let with_index = "7;1;2;3\n";
        assert_eq!(rotation_rows(with_index).unwrap(), vec![[1.0, 2.0, 3.0]]);
        assert_eq!(rotation_rows("1,2,3,\n").unwrap(), vec![[1.0, 2.0, 3.0]]);
        let gap = rotation_rows("rx,ry,rz\n0.1,,0.3\n").unwrap();
        assert!(gap[0][1].is_nan());
        assert!(rotation_rows("rx,ry,rz\n").unwrap().is_empty());
    }

    #[test]
    fn malformed_rows_name_the_line() {
        let e = rotation_rows("1,2,3\noops,2,3\n").unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        let e = rotation_rows("1,2\n").unwrap_err().to_string();
        assert!(e.contains("line 1") && e.contains("needs 3"), "{e}");
        let e = numeric_rows("a,b\n1,2,3\n", 2).unwrap_err().to_string();
        assert_eq!(e, "line 2: 3 values, expected 2");
        assert_eq!(numeric_rows("a,b\n", 2), Err(TableError::NoRows));
        assert_eq!(
            numeric_rows("1 2\n3 x\n", 2),
            Err(TableError::NotANumber {
                line: 2,
                column: 2,
                field: "x".into()
            })
        );
    }
}
