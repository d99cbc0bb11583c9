//! hava's exporters: an animated talking head ([`Animation`]: a template mesh, per-frame
//! face-motion vertices, an optional head pose, the frame rate and the source audio's name)
//! written in the formats people open:
//!
//! - [`sequence`]: OBJ and PLY mesh sequences (`00000.obj`, `00001.obj`, ...), the final
//!   posed vertices of each frame, one atomically written file per frame;
//! - [`npy`]: `vertices.npy` (T x N x 3 float32) and `pose.npy` (T x 3 axis-angle radians),
//!   streamed to disk frame by frame ([`npy::NpyStreamWriter`]);
//! - [`glb`]: a glTF 2.0 binary that Blender and three.js play: face motion as morph targets
//!   (a PCA basis, [`pca`]) with animated weights, head pose as rotation keyframes on a
//!   pivot node.
//!
//! Frames are read on demand from a [`FrameSource`] (in memory, or a memory-mapped npy
//! file), so exporting a ten-minute animation never holds more than a few frames at once.
//! This crate knows nothing of models, audio decoding or terminals; every error that
//! concerns a file names it ([`ExportError`]).
//!
//! ```no_run
//! use hava_export::{Animation, GlbOptions, HeadPose, InMemoryFrames, SequenceOptions};
//! # fn demo(template: hava_mesh::Mesh, face: Vec<[f32; 3]>, pose: HeadPose) -> hava_export::Result<()> {
//! let frames = InMemoryFrames::new(face, template.num_vertices())?; // T x N face motion
//! let animation = Animation::new(&template, &frames, 60.0)?
//!     .with_pose(&pose)?
//!     .with_audio("speech.wav");
//! let out = std::path::Path::new("out");
//! hava_export::write_obj_sequence(&animation, &out.join("obj"), &SequenceOptions::default())?;
//! hava_export::write_npy_arrays(&animation, out)?;
//! let report = hava_export::write_glb(&animation, out.join("speech.glb"), &GlbOptions::default())?;
//! if let Some(warning) = &report.warning {
//!     eprintln!("warning: {warning}");
//! }
//! # Ok(()) }
//! ```

mod atomic;
pub mod blendshape_glb;
mod error;
pub mod glb;
pub mod npy;
pub mod pca;
pub mod sequence;

use std::path::Path;

use hava_mesh::Mesh;
use hava_pose::{PoseRig, PoseTrack, Rotation};

pub use blendshape_glb::{BlendshapeGlb, write_blendshape_glb};
pub use error::{ExportError, Result};
pub use glb::{GlbOptions, GlbReport, write_glb};
pub use npy::{NpyReport, NpyStreamWriter, write_npy_arrays, write_pose_npy, write_vertices_npy};
pub use sequence::{
    SequenceOptions, SequenceReport, frame_file_name, write_obj_sequence, write_ply_sequence,
};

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

/// A head-pose track and how it moves the mesh: vertex `v` of frame `i` is rotated by
/// `R(w_v p_i)` about `pivot` (see `hava_pose::apply`). `weights` (one per vertex, in
/// `[0, 1]`) give the neck falloff; `None` rotates every vertex rigidly.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadPose {
    pub track: PoseTrack,
    pub pivot: [f32; 3],
    pub weights: Option<Vec<f32>>,
}

/// An animation ready to export: the template mesh (topology, UVs, rest positions), face
/// motion per frame (vertices in the template's units, before head pose), an optional head
/// pose applied on top, the frame rate and the audio file it was made from.
///
/// Without a pose the frames are taken as final. With a pose, mesh sequences and
/// `vertices.npy` get the posed vertices, and the GLB gets the pose as node rotation
/// keyframes (see [`glb`] for how per-vertex weights are kept).
pub struct Animation<'a> {
    template: &'a Mesh,
    frames: &'a dyn FrameSource,
    pose: Option<(&'a HeadPose, PoseRig)>,
    fps: f64,
    audio: Option<String>,
}

impl<'a> Animation<'a> {
    pub fn new(template: &'a Mesh, frames: &'a dyn FrameSource, fps: f64) -> Result<Self> {
        template.validate()?;
        if template.faces.is_empty() {
            return Err(ExportError::InvalidAnimation(
                "the template mesh has no faces".to_string(),
            ));
        }
        if frames.vertex_count() != template.num_vertices() {
            return Err(ExportError::InvalidAnimation(format!(
                "frames have {} vertices, the template has {}",
                frames.vertex_count(),
                template.num_vertices()
            )));
        }
        if frames.frame_count() == 0 {
            return Err(ExportError::InvalidAnimation(
                "the animation has no frames".to_string(),
            ));
        }
        if !(fps.is_finite() && fps > 0.0) {
            return Err(ExportError::InvalidAnimation(format!(
                "frame rate {fps} must be finite and > 0"
            )));
        }
        Ok(Self {
            template,
            frames,
            pose: None,
            fps,
            audio: None,
        })
    }

    /// Adds a head pose; its track must have one rotation per frame at this frame rate.
    pub fn with_pose(mut self, pose: &'a HeadPose) -> Result<Self> {
        if pose.track.len() != self.frame_count() {
            return Err(ExportError::InvalidAnimation(format!(
                "the pose track has {} frames, the animation {}",
                pose.track.len(),
                self.frame_count()
            )));
        }
        if (pose.track.fps() - self.fps).abs() > 1e-6 * self.fps {
            return Err(ExportError::InvalidAnimation(format!(
                "the pose track runs at {} fps, the animation at {} fps",
                pose.track.fps(),
                self.fps
            )));
        }
        if let Some(w) = &pose.weights
            && w.len() != self.vertex_count()
        {
            return Err(ExportError::InvalidAnimation(format!(
                "{} pose weights for {} vertices",
                w.len(),
                self.vertex_count()
            )));
        }
        let rig = PoseRig::new(pose.pivot, pose.weights.as_deref())?;
        self.pose = Some((pose, rig));
        Ok(self)
    }

    /// Names the audio the animation belongs to (recorded in the GLB's extras; a file name
    /// such as `speech.wav`, relative to the exported files).
    pub fn with_audio(mut self, name: impl Into<String>) -> Self {
        self.audio = Some(name.into());
        self
    }

    pub fn template(&self) -> &Mesh {
        self.template
    }

    pub fn frame_count(&self) -> usize {
        self.frames.frame_count()
    }

    pub fn vertex_count(&self) -> usize {
        self.template.num_vertices()
    }

    pub fn fps(&self) -> f64 {
        self.fps
    }

    pub fn pose(&self) -> Option<&HeadPose> {
        self.pose.as_ref().map(|(p, _)| *p)
    }

    pub fn audio(&self) -> Option<&str> {
        self.audio.as_deref()
    }

    /// The final vertices of frame `index`: face motion, then head pose.
    pub fn posed_frame(&self, index: usize, out: &mut [[f32; 3]]) -> Result<()> {
        self.check_frame_args(index, out.len())?;
        self.frames.read_frame(index, out)?;
        if let Some((pose, rig)) = &self.pose {
            rig.apply_in_place(out, pose.track.rotvecs()[index])?;
        }
        Ok(())
    }

    /// Frame `index` in the GLB head node's frame: the posed vertices with the rigid head
    /// rotation about the pivot undone, `c + R(p)^T (posed - c)`, so that the node rotation
    /// puts them back exactly. Equal to the face motion when the pose has no weights;
    /// otherwise it also holds the neck's counter-rotation.
    pub fn head_frame(&self, index: usize, out: &mut [[f32; 3]]) -> Result<()> {
        match &self.pose {
            Some((pose, _)) if pose.weights.is_some() => {
                self.posed_frame(index, out)?;
                let inverse = Rotation::from_rotvec(pose.track.rotvecs()[index])
                    .inverse()
                    .to_matrix();
                let c = pose.pivot.map(f64::from);
                for v in out.iter_mut() {
                    let d = [0, 1, 2].map(|a| f64::from(v[a]) - c[a]);
                    *v = [0, 1, 2].map(|r| {
                        (c[r] + inverse[r][0] * d[0] + inverse[r][1] * d[1] + inverse[r][2] * d[2])
                            as f32
                    });
                }
                Ok(())
            }
            _ => {
                self.check_frame_args(index, out.len())?;
                self.frames.read_frame(index, out)
            }
        }
    }

    fn check_frame_args(&self, index: usize, len: usize) -> Result<()> {
        if index >= self.frame_count() || len != self.vertex_count() {
            return Err(ExportError::InvalidAnimation(format!(
                "frame {index} of {} with a buffer of {len} vertices (expected {})",
                self.frame_count(),
                self.vertex_count()
            )));
        }
        Ok(())
    }
}

/// Index of the first non-finite vertex, if any.
pub(crate) fn first_non_finite(vertices: &[[f32; 3]]) -> Option<usize> {
    vertices
        .iter()
        .position(|v| v.iter().any(|c| !c.is_finite()))
}

/// Worker threads to use: `requested`, or the machine's parallelism when 0, never more than
/// `work` items.
pub(crate) fn thread_count(requested: usize, work: usize) -> usize {
    let available = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = if requested == 0 { available } else { requested };
    threads.clamp(1, work.max(1))
}
