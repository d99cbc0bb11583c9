//! Reading a pose track's text. Its CSV rules are hava-pose's ([`hava_pose::file`], shared
//! with `hava animate --pose-file`); this module reads the file and names it in errors.

use std::path::Path;

use hava_pose::file::{self, TableError};

use crate::error::{AugmentError, Result};

/// Reads the whole file as UTF-8 text (a pose CSV is small; the allocation is the file's
/// real length).
pub(crate) fn read_text(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| AugmentError::io(path, "read the file", e))?;
    String::from_utf8(bytes)
        .map_err(|e| AugmentError::track(path, format!("not a text file ({e})")))
}

/// A table error naming the file; `what` names the values ("rotation-vector components").
fn table_error(path: &Path, error: TableError, what: &str) -> AugmentError {
    let message = match error {
        TableError::Width {
            line,
            found,
            expected,
        } => format!("line {line}: {found} values, expected {expected} ({what})"),
        TableError::ShortRow { line, found } => {
            format!("line {line}: {found} values, expected 3 ({what})")
        }
        other => other.to_string(),
    };
    AugmentError::track(path, message)
}

/// Rows of exactly `width` numbers after the header lines.
pub(crate) fn numeric_rows(
    path: &Path,
    text: &str,
    width: usize,
    what: &str,
) -> Result<Vec<Vec<f64>>> {
    file::numeric_rows(text, width).map_err(|e| table_error(path, e, what))
}

/// The rotation of each data row ([`file::rotation_rows`]); none is an error.
pub(crate) fn rotation_rows(path: &Path, text: &str, what: &str) -> Result<Vec<[f64; 3]>> {
    let rows = file::rotation_rows(text).map_err(|e| table_error(path, e, what))?;
    if rows.is_empty() {
        return Err(table_error(path, TableError::NoRows, what));
    }
    Ok(rows)
}
