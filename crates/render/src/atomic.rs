//! Atomic file writes: write to a temporary name in the target's directory, then rename,
//! so a reader (or a crash) never sees a half-written picture under the final name.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{RenderError, Result};

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A fresh temporary sibling of `path`. The final extension is kept (as the last
/// component) because ffmpeg picks its container from it.
pub(crate) fn temp_path_for(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".to_string());
    let unique = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = match path.extension() {
        Some(ext) => format!(
            ".{stem}.tmp-{}-{unique}.{}",
            std::process::id(),
            ext.to_string_lossy()
        ),
        None => format!(".{stem}.tmp-{}-{unique}", std::process::id()),
    };
    path.with_file_name(name)
}

/// Writes `path` atomically; `write` receives a buffered writer on the temporary file.
pub(crate) fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<()> {
    let temp = temp_path_for(path);
    let result = (|| {
        let mut writer = BufWriter::new(File::create(&temp)?);
        write(&mut writer)?;
        writer.flush()?;
        writer.get_ref().sync_all()?;
        std::fs::rename(&temp, path)
    })();
    if let Err(source) = result {
        let _ = std::fs::remove_file(&temp);
        return Err(RenderError::io(path, source));
    }
    Ok(())
}
