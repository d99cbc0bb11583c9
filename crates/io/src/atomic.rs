//! Atomic file writes: write to a temporary file in the target's directory, then rename,
//! so readers (and a crash) never leave a half-written file under the final name.
//!
//! This is the project's one implementation; every crate that writes files calls it.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

fn temp_path_for(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_string());
    let unique = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.tmp-{}-{unique}", std::process::id()))
}

/// Writes `path` atomically; `write` receives a buffered writer on the temporary file.
/// On any failure the temporary file is removed and the target is left untouched. The
/// error is the plain I/O error: callers wrap it in their own error type with the path.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    write_atomically_with(path, Durability::Synced, write)
}

/// Whether a file's data is flushed to the disk (fsync) before the rename: worth it for
/// one big file, costly for 36000 small ones (a mesh sequence).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Durability {
    Synced,
    Unsynced,
}

/// [`write_atomically`] with the choice of [`Durability`].
pub fn write_atomically_with(
    path: &Path,
    durability: Durability,
    write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let temp = temp_path_for(path);
    let result = (|| {
        let file = File::create(&temp)?;
        let mut writer = BufWriter::new(file);
        write(&mut writer)?;
        let file = writer.into_inner().map_err(|e| e.into_error())?;
        if durability == Durability::Synced {
            file.sync_all()?;
        }
        drop(file);
        std::fs::rename(&temp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    result
}

/// A file written over time under a temporary name (a streamed array): [`AtomicFile::commit`]
/// syncs and renames it into place; dropping it uncommitted removes it.
pub struct AtomicFile {
    path: PathBuf,
    temp: PathBuf,
    writer: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Creates the temporary file for `path`, buffered by `capacity` bytes.
    pub fn create(path: &Path, capacity: usize) -> std::io::Result<Self> {
        let temp = temp_path_for(path);
        let file = File::create(&temp)?;
        Ok(Self {
            path: path.to_path_buf(),
            temp,
            writer: Some(BufWriter::with_capacity(capacity, file)),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        match self.writer.as_mut() {
            Some(w) => w.write_all(bytes),
            None => Err(std::io::Error::other("file already committed")),
        }
    }

    /// Flushes, syncs and renames the file into place.
    pub fn commit(mut self) -> std::io::Result<()> {
        let writer = self
            .writer
            .take()
            .ok_or_else(|| std::io::Error::other("file already committed"))?;
        let file = writer.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&self.temp, &self.path)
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

/// The process that made `name`, when it is one of hava's hidden temporaries: a file being
/// written (`.NAME.tmp-PID-N`, `.NAME.tmp-PID-N.EXT`, `.NAME.tmp-PID`) or `hava animate`'s
/// staging folder (`.hava-animate-PID-STEM.partial`).
pub fn temporary_owner(name: &str) -> Option<u32> {
    let rest = name.strip_prefix('.')?;
    let after = if let Some(staging) = rest.strip_prefix("hava-animate-") {
        name.ends_with(".partial").then_some(staging)?
    } else {
        &rest[rest.rfind(".tmp-")? + ".tmp-".len()..]
    };
    let digits = after.bytes().take_while(u8::is_ascii_digit).count();
    let end = after.as_bytes().get(digits);
    if digits == 0 || !matches!(end, None | Some(b'-') | Some(b'.')) {
        return None;
    }
    after[..digits].parse().ok()
}

/// Whether process `pid` still runs (as far as this system can tell: where there is no
/// `/proc`, every process counts as running, so nothing is swept).
fn process_runs(pid: u32) -> bool {
    pid == std::process::id()
        || !Path::new("/proc/self").exists()
        || Path::new("/proc").join(pid.to_string()).exists()
}

/// Removes the hidden temporaries in `dir` (and, with `recursive`, its subfolders) that a
/// killed hava process left: those whose process no longer runs. A running writer's are
/// kept. Returns how many were removed; a folder that does not exist holds none. Processes
/// this system cannot see (another machine on a network folder, another PID namespace) count
/// as gone: a writer there would lose its temporary and fail to rename it, never mix files.
pub fn sweep_stale_temporaries(dir: &Path, recursive: bool) -> std::io::Result<usize> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(e),
    };
    let mut removed = 0;
    for entry in entries {
        let entry = entry?;
        let name = entry.file_name();
        let is_dir = entry.file_type()?.is_dir();
        match temporary_owner(&name.to_string_lossy()) {
            Some(pid) if !process_runs(pid) => {
                if is_dir {
                    std::fs::remove_dir_all(entry.path())?;
                } else {
                    std::fs::remove_file(entry.path())?;
                }
                removed += 1;
            }
            Some(_) => {}
            None if recursive && is_dir => {
                removed += sweep_stale_temporaries(&entry.path(), true)?;
            }
            None => {}
        }
    }
    Ok(removed)
}

/// [`write_atomically`] with the error naming the file, for this crate's writers.
pub(crate) fn write_file(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<()> {
    write_atomically(path, write).map_err(|source| Error::io(path, source))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn temporaries_are_known_by_name_with_their_process() {
        let path = Path::new("/x/out.npy");
        let made = temp_path_for(path);
        let name = made.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(temporary_owner(&name), Some(std::process::id()));
        for (name, owner) in [
            (".arkit.json.tmp-123-0", Some(123)),
            (".preview.tmp-77-3.mp4", Some(77)),
            (".templates.pkl.tmp-9", Some(9)),
            (".hava-animate-4242-speech.partial", Some(4242)),
            (".a.tmp-x.tmp-5-1", Some(5)),
            ("out.npy", None),
            ("arkit.json.tmp-123-0", None),
            (".hava-animate-4242-speech", None),
            (".notes.tmp-", None),
            (".notes.tmp-12x", None),
            (".cache", None),
        ] {
            assert_eq!(temporary_owner(name), owner, "{name}");
        }
    }

    #[test]
    fn a_sweep_removes_dead_processes_temporaries_and_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        // A process id that is not running: one past the system's largest.
        let max: u32 = std::fs::read_to_string("/proc/sys/kernel/pid_max")
            .ok()
            .and_then(|s| s.trim().parse().ok())
            .unwrap_or(4_194_304);
        let dead = max + 1;
        let live = std::process::id();
        let sub = dir.path().join("runs");
        std::fs::create_dir(&sub).unwrap();
        for (folder, name) in [
            (dir.path(), format!(".a.npy.tmp-{dead}-0")),
            (dir.path(), format!(".b.npy.tmp-{live}-0")),
            (dir.path(), "kept.npy".to_string()),
            (dir.path(), ".hidden-but-not-ours".to_string()),
            (sub.as_path(), format!(".c.json.tmp-{dead}")),
        ] {
            std::fs::write(folder.join(name), b"x").unwrap();
        }
        let staging = dir
            .path()
            .join(format!(".hava-animate-{dead}-speech.partial"));
        std::fs::create_dir(&staging).unwrap();
        std::fs::write(staging.join("frame.obj"), b"x").unwrap();

        assert_eq!(sweep_stale_temporaries(dir.path(), false).unwrap(), 2);
        let mut left = names(dir.path());
        left.sort();
        let mut want = vec![
            format!(".b.npy.tmp-{live}-0"),
            ".hidden-but-not-ours".to_string(),
            "kept.npy".to_string(),
            "runs".to_string(),
        ];
        want.sort();
        assert_eq!(left, want);
        assert_eq!(names(&sub).len(), 1, "not recursive");
        assert_eq!(sweep_stale_temporaries(dir.path(), true).unwrap(), 1);
        assert!(names(&sub).is_empty());
        assert_eq!(
            sweep_stale_temporaries(&dir.path().join("absent"), true).unwrap(),
            0
        );
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.bin");
        write_atomically(&path, |w| w.write_all(b"old")).unwrap();
        for durability in [Durability::Synced, Durability::Unsynced] {
            let err = write_atomically_with(&path, durability, |w| {
                w.write_all(b"half")?;
                Err(std::io::Error::other("disk on fire"))
            })
            .unwrap_err();
            assert_eq!(err.to_string(), "disk on fire");
            assert_eq!(std::fs::read(&path).unwrap(), b"old");
            assert_eq!(names(dir.path()), vec!["a.bin"]);
        }
    }

    #[test]
    fn a_streamed_file_appears_only_on_commit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.npy");
        let mut f = AtomicFile::create(&path, 4).unwrap();
        f.write_all(b"0123456789").unwrap();
        assert!(!path.exists());
        f.commit().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"0123456789");
        assert_eq!(names(dir.path()), vec!["s.npy"]);

        let other = dir.path().join("dropped.npy");
        let mut g = AtomicFile::create(&other, 4).unwrap();
        g.write_all(b"abc").unwrap();
        drop(g);
        assert_eq!(names(dir.path()), vec!["s.npy"]);
    }
}
