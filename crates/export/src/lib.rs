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

mod animation;
mod atomic;
pub mod blendshape_glb;
mod error;
mod frames;
pub mod glb;
pub mod npy;
pub mod pca;
pub mod sequence;
mod threads;

pub use animation::{Animation, HeadPose};
pub use blendshape_glb::{BlendshapeGlb, write_blendshape_glb};
pub use error::{ExportError, Result};
pub use frames::{FrameSource, InMemoryFrames, NpyFrames};
pub use glb::{GlbOptions, GlbReport, write_glb};
pub use npy::{NpyReport, NpyStreamWriter, write_npy_arrays, write_pose_npy, write_vertices_npy};
pub use sequence::{
    SequenceOptions, SequenceReport, frame_file_name, write_obj_sequence, write_ply_sequence,
};
