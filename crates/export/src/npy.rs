//! numpy arrays of an animation: `vertices.npy` (T x N x 3 float32, the final posed
//! vertices) and `pose.npy` (T x 3 float32, the head pose as axis-angle radians).
//!
//! [`NpyStreamWriter`] writes an array whose first dimension is known in advance frame by
//! frame: the header (with the final shape) goes first, frames are appended, and the file is
//! renamed into place when the last frame is in. Memory does not grow with the length; a
//! writer dropped before [`NpyStreamWriter::finish`] leaves nothing behind.

use std::path::{Path, PathBuf};

use hava_pose::PoseTrack;

use crate::animation::Animation;
use crate::atomic::AtomicFile;
use crate::error::{ExportError, Result};
use crate::frames::check_finite;

/// A little-endian float32 C-order `.npy` file written frame by frame.
pub struct NpyStreamWriter {
    file: AtomicFile,
    frame_len: usize,
    frames: usize,
    written: usize,
    bytes: Vec<u8>,
}

impl NpyStreamWriter {
    /// Starts `path` for an array of `shape`; `shape[0]` is the number of frames to come and
    /// each frame holds the product of the other dimensions.
    pub fn create(path: impl AsRef<Path>, shape: &[usize]) -> Result<Self> {
        let path = path.as_ref();
        let Some((&frames, frame_shape)) = shape.split_first() else {
            return Err(ExportError::output(
                path,
                "a streamed array needs at least one dimension",
            ));
        };
        let frame_len = frame_shape
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .filter(|len| {
                len.checked_mul(frames)
                    .and_then(|n| n.checked_mul(4))
                    .is_some()
            })
            .ok_or_else(|| ExportError::output(path, format!("shape {shape:?} overflows")))?;
        let mut file = AtomicFile::create(path)?;
        file.write_all(&header(shape))?;
        Ok(Self {
            file,
            frame_len,
            frames,
            written: 0,
            bytes: Vec::new(),
        })
    }

    /// Appends the next frame (`frame_len` values, C order).
    pub fn write_frame(&mut self, values: &[f32]) -> Result<()> {
        let path = self.file.path();
        if values.len() != self.frame_len {
            return Err(ExportError::output(
                path,
                format!(
                    "frame {} has {} values, expected {}",
                    self.written,
                    values.len(),
                    self.frame_len
                ),
            ));
        }
        if self.written == self.frames {
            return Err(ExportError::output(
                path,
                format!("more than the {} frames the header declares", self.frames),
            ));
        }
        self.bytes.clear();
        for v in values {
            self.bytes.extend_from_slice(&v.to_le_bytes());
        }
        self.file.write_all(&self.bytes)?;
        self.written += 1;
        Ok(())
    }

    /// Frames written so far.
    pub fn frames_written(&self) -> usize {
        self.written
    }

    /// Checks that every declared frame was written, then moves the file into place.
    pub fn finish(self) -> Result<PathBuf> {
        let path = self.file.path().to_path_buf();
        if self.written != self.frames {
            return Err(ExportError::output(
                &path,
                format!(
                    "only {} of the {} declared frames were written",
                    self.written, self.frames
                ),
            ));
        }
        self.file.commit()?;
        Ok(path)
    }
}

/// The npy header for a little-endian float32 C-order array of `shape`.
fn header(shape: &[usize]) -> Vec<u8> {
    hava_io::npy_header(hava_io::DType::Float32, false, shape)
}

/// Streams the animation's posed frames into `path` as a (T, N, 3) float32 array.
pub fn write_vertices_npy(animation: &Animation, path: impl AsRef<Path>) -> Result<PathBuf> {
    let path = path.as_ref();
    let (frames, n) = (animation.frame_count(), animation.vertex_count());
    let mut writer = NpyStreamWriter::create(path, &[frames, n, 3])?;
    let mut vertices = vec![[0f32; 3]; n];
    for i in 0..frames {
        animation
            .posed_frame(i, &mut vertices)
            .map_err(|e| e.in_file(path))?;
        check_finite(&vertices, i, path)?;
        writer.write_frame(vertices.as_flattened())?;
    }
    writer.finish()
}

/// Writes a pose track as a (T, 3) float32 array of rotation vectors (radians).
pub fn write_pose_npy(track: &PoseTrack, path: impl AsRef<Path>) -> Result<PathBuf> {
    let path = path.as_ref();
    let values: Vec<f32> = track.rotvecs_f32().into_iter().flatten().collect();
    hava_io::npy::write_f32(path, &[track.len(), 3], &values)?;
    Ok(path.to_path_buf())
}

/// The files [`write_npy_arrays`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NpyReport {
    pub vertices: PathBuf,
    /// `None` when the animation has no separate head pose.
    pub pose: Option<PathBuf>,
}

/// Writes `dir/vertices.npy` and, when the animation has a head pose, `dir/pose.npy`
/// (creating `dir`).
pub fn write_npy_arrays(animation: &Animation, dir: &Path) -> Result<NpyReport> {
    std::fs::create_dir_all(dir).map_err(|e| ExportError::io(dir, e))?;
    let vertices = write_vertices_npy(animation, dir.join("vertices.npy"))?;
    let pose = animation
        .pose()
        .map(|pose| write_pose_npy(&pose.track, dir.join("pose.npy")))
        .transpose()?;
    Ok(NpyReport { vertices, pose })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_aligned_and_names_the_shape() {
        for shape in [&[3usize][..], &[2, 5023, 3], &[36000, 23370, 3]] {
            let h = header(shape);
            assert_eq!(h.len() % 64, 0, "numpy aligns the data start to 64 bytes");
            assert_eq!(*h.last().unwrap(), b'\n');
            let text = String::from_utf8_lossy(&h[10..]);
            assert!(text.contains("'descr': '<f4'"), "{text}");
            let len = u16::from_le_bytes([h[8], h[9]]) as usize;
            assert_eq!(len + 10, h.len());
        }
        assert!(String::from_utf8_lossy(&header(&[3])).contains("'shape': (3,)"));
    }
}
