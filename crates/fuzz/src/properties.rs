//! The checks a target makes on what a reader returned.

use std::fmt::Display;
use std::path::Path;

/// An error message that is not empty and is one line.
pub fn one_line_error(message: &str) {
    assert!(!message.trim().is_empty(), "an empty error message");
    assert!(
        !message.contains('\n'),
        "the error is not one line: {message:?}"
    );
}

/// A reader's error: one line, naming the file it read (`origin`'s file name).
pub fn clean_error(err: &dyn Display, origin: &Path) {
    let message = err.to_string();
    one_line_error(&message);
    let name = origin
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    assert!(
        message.contains(&name),
        "the error does not name the file {name}: {message:?}"
    );
}

/// `Ok` values pass to `check`; errors must be clean (see [`clean_error`]).
pub fn checked<T, E: Display>(result: Result<T, E>, origin: &Path, check: impl FnOnce(T)) {
    match result {
        Ok(value) => check(value),
        Err(err) => clean_error(&err, origin),
    }
}

/// Every value finite.
pub fn all_finite<'a, T>(what: &str, values: impl IntoIterator<Item = &'a T>)
where
    T: Copy + Into<f64> + std::fmt::Display + 'a,
{
    if let Some((i, v)) = values
        .into_iter()
        .enumerate()
        .find(|(_, v)| !(**v).into().is_finite())
    {
        panic!("{what}: value {i} is {v}, loaded without an error");
    }
}
