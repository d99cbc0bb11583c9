//! Atomic file writes: write to a temporary file in the target's directory, then rename, so
//! a reader (or a crash) never sees a half-written file under the final name.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{ExportError, Result};

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A hidden, unique sibling of `path`: `.NAME.tmp-PID-N`.
pub(crate) fn temp_path_for(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "export".to_string());
    let unique = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.tmp-{}-{unique}", std::process::id()))
}

/// Writes `bytes` to `path` atomically. `durable` also flushes the data to disk before the
/// rename (an fsync per file: worth it for one big file, costly for 36000 small ones).
pub(crate) fn write_bytes_atomically(path: &Path, bytes: &[u8], durable: bool) -> Result<()> {
    let temp = temp_path_for(path);
    let result = (|| {
        let mut file = File::create(&temp)?;
        file.write_all(bytes)?;
        if durable {
            file.sync_all()?;
        }
        drop(file);
        std::fs::rename(&temp, path)
    })();
    if let Err(source) = result {
        let _ = std::fs::remove_file(&temp);
        return Err(ExportError::io(path, source));
    }
    Ok(())
}

/// A file being written under a temporary name; [`AtomicFile::commit`] renames it into
/// place, dropping it uncommitted removes it.
pub(crate) struct AtomicFile {
    path: PathBuf,
    temp: PathBuf,
    writer: Option<std::io::BufWriter<File>>,
}

impl AtomicFile {
    pub(crate) fn create(path: &Path) -> Result<Self> {
        let temp = temp_path_for(path);
        let file = File::create(&temp).map_err(|e| ExportError::io(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            temp,
            writer: Some(std::io::BufWriter::with_capacity(1 << 20, file)),
        })
    }

    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    pub(crate) fn write_all(&mut self, bytes: &[u8]) -> Result<()> {
        let writer = self.writer.as_mut().expect("writer present until commit");
        writer
            .write_all(bytes)
            .map_err(|e| ExportError::io(&self.path, e))
    }

    /// Flushes, syncs and renames the file into place.
    pub(crate) fn commit(mut self) -> Result<()> {
        let writer = self.writer.take().expect("writer present until commit");
        let result = (|| {
            let file = writer.into_inner().map_err(|e| e.into_error())?;
            file.sync_all()?;
            drop(file);
            std::fs::rename(&self.temp, &self.path)
        })();
        result.map_err(|e| ExportError::io(&self.path, e))
        // Drop runs next and removes the temporary file if the rename failed.
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        self.writer = None;
        // After a successful rename the temporary name no longer exists; the error is moot.
        let _ = std::fs::remove_file(&self.temp);
    }
}
