//! hava's ARKit-52 output: blendshape weights that drive any avatar rigged with Apple's
//! ARKit face shapes (Unreal Live Link, VRM "perfect sync", three.js and Blender shape keys).
//!
//! hava's networks move the default face's 468 vertices. [`ArkitSolver`] turns that motion
//! into the 52 weights by bounded least squares on a blendshape head's expression basis
//! sampled at those vertices (ICT-FaceKit's head, [`hava_mesh::BlendshapeHead`], whose
//! shapes carry the ARKit names); [`head_weights`] maps the weights back onto the head's
//! own shapes to drive its full mesh; [`ArkitTrack`] writes them as `arkit.json` and as
//! the CSV Live Link Face records.
//!
//! This crate knows nothing of audio, models or terminals.

pub mod error;
pub mod files;
pub mod names;
pub mod solve;

pub use error::{ArkitError, Result};
pub use files::ArkitTrack;
pub use names::{ARKIT_COUNT, ARKIT_NAMES, arkit_index, head_shapes_for, pascal_case};
pub use solve::{ArkitSolver, SolveStream, SolverOptions, arkit_deltas, head_weights};
