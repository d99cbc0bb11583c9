//! Inputs as files: most of hava's readers take a path (and pick a parser by its extension),
//! so the targets write the bytes to a file and call the reader users reach.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// This process's scratch folder (one per process, so parallel fuzzing jobs never share).
pub fn scratch_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("hava-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir)
            .unwrap_or_else(|e| panic!("cannot make the scratch folder {}: {e}", dir.display()));
        dir
    })
}

/// Writes `bytes` to `name` in the scratch folder and returns its path.
pub fn as_file(name: &str, bytes: &[u8]) -> PathBuf {
    let path = scratch_dir().join(name);
    std::fs::write(&path, bytes)
        .unwrap_or_else(|e| panic!("cannot write the input {}: {e}", path.display()));
    path
}

/// Splits off a leading selector byte (which variant of a target an input drives, so that a
/// seed keeps its variant under mutation); `None` for an empty input.
pub fn selector<'a, T: Copy>(data: &'a [u8], choices: &[T]) -> Option<(T, &'a [u8])> {
    let (&first, rest) = data.split_first()?;
    Some((choices[usize::from(first) % choices.len()], rest))
}
