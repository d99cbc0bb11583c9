//! Temporary names for atomic writes of videos: ffmpeg picks its container from the file
//! extension, so the temporary name keeps it. (Plain file writes use `hava_io::atomic`.)

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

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
