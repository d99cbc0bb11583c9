//! Where an animation's per-frame vertices come from: [`FrameSource`], in memory or a
//! memory-mapped npy file.

use std::path::Path;

use crate::error::{ExportError, Result};

/// Per-frame vertex positions of one mesh topology, readable in any order and more than once
/// (the GLB's PCA makes several passes). `Sync` because exporters read frames on several
/// threads.
pub trait FrameSource: Sync {
    fn frame_count(&self) -> usize;
    fn vertex_count(&self) -> usize;
    /// Copies frame `index` (< `frame_count()`) into `out` (`vertex_count()` entries).
    fn read_frame(&self, index: usize, out: &mut [[f32; 3]]) -> Result<()>;
}

/// Frames held in memory, frame after frame (the layout of a (T, N, 3) array).
#[derive(Debug, Clone, PartialEq)]
pub struct InMemoryFrames {
    vertices: Vec<[f32; 3]>,
    vertex_count: usize,
}

impl InMemoryFrames {
    /// `vertices` holds whole frames of `vertex_count` vertices each.
    pub fn new(vertices: Vec<[f32; 3]>, vertex_count: usize) -> Result<Self> {
        if vertex_count == 0 || !vertices.len().is_multiple_of(vertex_count) {
            return Err(ExportError::InvalidAnimation(format!(
                "{} vertices are not whole frames of {vertex_count} vertices",
                vertices.len()
            )));
        }
        Ok(Self {
            vertices,
            vertex_count,
        })
    }

    /// One `Vec` per frame; every frame must have the same number of vertices.
    pub fn from_frames(frames: &[Vec<[f32; 3]>]) -> Result<Self> {
        let vertex_count = frames.first().map_or(0, Vec::len);
        if let Some(bad) = frames.iter().position(|f| f.len() != vertex_count) {
            return Err(ExportError::InvalidAnimation(format!(
                "frame {bad} has {} vertices, frame 0 has {vertex_count}",
                frames[bad].len()
            )));
        }
        Self::new(frames.concat(), vertex_count)
    }

    /// All frames, frame after frame.
    pub fn vertices(&self) -> &[[f32; 3]] {
        &self.vertices
    }
}

impl FrameSource for InMemoryFrames {
    fn frame_count(&self) -> usize {
        self.vertices.len() / self.vertex_count
    }

    fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    fn read_frame(&self, index: usize, out: &mut [[f32; 3]]) -> Result<()> {
        let n = self.vertex_count;
        out.copy_from_slice(&self.vertices[index * n..(index + 1) * n]);
        Ok(())
    }
}

/// Frames read from a memory-mapped (T, N, 3) `.npy` file (float32 or float64, any byte
/// order), for animations too long to keep in memory: write them with
/// [`npy::NpyStreamWriter`], then export the other formats from here.
pub struct NpyFrames {
    mmap: hava_io::NpyMmap,
}

impl NpyFrames {
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let mmap = hava_io::NpyMmap::open(path)?;
        match mmap.shape() {
            [t, n, 3] if *t > 0 && *n > 0 => Ok(Self { mmap }),
            shape => Err(ExportError::output(
                path,
                format!(
                    "expected a (frames, vertices, 3) array with frames and vertices > 0, got shape {shape:?}"
                ),
            )),
        }
    }
}

impl FrameSource for NpyFrames {
    fn frame_count(&self) -> usize {
        self.mmap.shape()[0]
    }

    fn vertex_count(&self) -> usize {
        self.mmap.shape()[1]
    }

    fn read_frame(&self, index: usize, out: &mut [[f32; 3]]) -> Result<()> {
        Ok(self.mmap.row_f32(index, out.as_flattened_mut())?)
    }
}

/// Index of the first non-finite vertex, if any.
pub(crate) fn first_non_finite(vertices: &[[f32; 3]]) -> Option<usize> {
    vertices
        .iter()
        .position(|v| v.iter().any(|c| !c.is_finite()))
}

/// Errors, naming the output `path` and frame `index`, when a vertex is not finite.
pub(crate) fn check_finite(vertices: &[[f32; 3]], index: usize, path: &Path) -> Result<()> {
    match first_non_finite(vertices) {
        Some(v) => Err(ExportError::output(
            path,
            format!("frame {index}: vertex {v} is not finite {:?}", vertices[v]),
        )),
        None => Ok(()),
    }
}
