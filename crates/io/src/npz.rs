//! `.npz` archives (a zip of `.npy` members, as `numpy.savez` and `savez_compressed`
//! write them): lazy reading by name, reading everything, and atomic writing.

use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, ZipArchive, ZipWriter};

use crate::atomic::write_file;
use crate::error::{Error, Result};
use crate::npy::{Header, NpyArray};

/// How [`write`] stores members.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NpzCompression {
    /// Uncompressed, as `numpy.savez`.
    Stored,
    /// Deflate, as `numpy.savez_compressed`.
    Deflated,
}

/// An open `.npz` archive; members are decoded on request.
pub struct NpzReader {
    path: PathBuf,
    archive: ZipArchive<File>,
    /// Array names (member names without `.npy`), in archive order.
    names: Vec<String>,
}

impl std::fmt::Debug for NpzReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NpzReader")
            .field("path", &self.path)
            .field("names", &self.names)
            .finish()
    }
}

fn npz_error(path: &Path, message: impl Into<String>) -> Error {
    Error::Npz {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// The array name numpy gives a member: its file name without the `.npy` suffix.
fn array_name(member: &str) -> &str {
    member.strip_suffix(".npy").unwrap_or(member)
}

impl NpzReader {
    /// Opens the archive and lists its members.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let archive = ZipArchive::new(file).map_err(|e| npz_error(path, e.to_string()))?;
        let names = archive
            .file_names()
            .map(|n| n.map(|n| array_name(&n).to_string()))
            .collect::<zip::result::ZipResult<Vec<_>>>()
            .map_err(|e| npz_error(path, e.to_string()))?;
        Ok(NpzReader {
            path: path.to_path_buf(),
            archive,
            names,
        })
    }

    /// The archive's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Array names in archive order (`"arr_0"`, or the keywords given to `savez`).
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Reads the array called `name` (with or without the `.npy` suffix).
    pub fn read(&mut self, name: &str) -> Result<NpyArray> {
        let wanted = array_name(name);
        let index = self.names.iter().position(|n| n == wanted).ok_or_else(|| {
            npz_error(
                &self.path,
                format!("no array named {wanted:?} (it holds {:?})", self.names),
            )
        })?;
        self.read_index(index)
    }

    fn read_index(&mut self, index: usize) -> Result<NpyArray> {
        let path = self.path.clone();
        let mut member = self
            .archive
            .by_index(index)
            .map_err(|e| npz_error(&path, e.to_string()))?;
        let member_name = member
            .name()
            .map_err(|e| npz_error(&path, e.to_string()))?
            .into_owned();
        let origin = path.join(&member_name);
        let claimed = member.size();
        // Read the npy header first and check that the member's size agrees with it, so
        // that neither a lying zip directory nor a lying npy header decides how much
        // memory is allocated: the buffer grows only as real data arrives.
        let mut bytes = Vec::new();
        (&mut member)
            .take(claimed.min(1 << 20))
            .read_to_end(&mut bytes)
            .map_err(|e| npz_error(&origin, format!("cannot decompress: {e}")))?;
        let header = Header::parse(&bytes, &origin)?;
        let expected = header.data_offset as u64 + header.data_len(&origin)? as u64;
        if expected != claimed {
            return Err(npz_error(
                &origin,
                format!(
                    "member holds {claimed} bytes but its npy header implies {expected} (shape {:?}, {})",
                    header.shape, header.dtype
                ),
            ));
        }
        member
            .take(claimed - bytes.len() as u64)
            .read_to_end(&mut bytes)
            .map_err(|e| npz_error(&origin, format!("cannot decompress: {e}")))?;
        NpyArray::from_bytes(&bytes, &origin)
    }

    /// Reads every array, in archive order.
    pub fn read_all(&mut self) -> Result<Vec<(String, NpyArray)>> {
        (0..self.names.len())
            .map(|i| Ok((self.names[i].clone(), self.read_index(i)?)))
            .collect()
    }
}

/// Reads every array of an `.npz` file, in archive order.
pub fn read(path: impl AsRef<Path>) -> Result<Vec<(String, NpyArray)>> {
    NpzReader::open(path)?.read_all()
}

/// Writes arrays as an `.npz` archive (atomically); each name gets numpy's `.npy` suffix.
pub fn write<'a>(
    path: impl AsRef<Path>,
    arrays: impl IntoIterator<Item = (&'a str, &'a NpyArray)>,
    compression: NpzCompression,
) -> Result<()> {
    let path = path.as_ref();
    let arrays: Vec<_> = arrays.into_iter().collect();
    let mut seen = std::collections::HashSet::new();
    for (name, _) in &arrays {
        if !seen.insert(array_name(name)) {
            return Err(Error::InvalidInput {
                path: path.to_path_buf(),
                message: format!("array name {name:?} appears twice"),
            });
        }
    }
    let method = match compression {
        NpzCompression::Stored => CompressionMethod::Stored,
        NpzCompression::Deflated => CompressionMethod::Deflated,
    };
    write_file(path, |w| {
        let mut zip = ZipWriter::new(w);
        for (name, array) in &arrays {
            let bytes = array.to_npy_bytes();
            let options = SimpleFileOptions::default()
                .compression_method(method)
                .large_file(bytes.len() as u64 >= u32::MAX as u64);
            zip.start_file(format!("{}.npy", array_name(name)), options)
                .map_err(std::io::Error::other)?;
            zip.write_all(&bytes)?;
        }
        zip.finish().map_err(std::io::Error::other)?;
        Ok(())
    })
}
