//! hava: speech in, an animated 3D talking head with controllable head pose out.
//! [`animate`] is the whole pipeline in one call (`hava animate`).
//!
//! The modules follow the pipeline: [`audio`] (decode, resample, features) -> [`model`]
//! (stage 1 face motion, stage 2 head pose) -> [`pose`] (applied to the mesh) -> export.
//! [`mesh`] holds the face mesh and its topology; [`io`] reads and writes the Python data
//! files (npy, npz, pickle) that datasets ship in; [`data`] opens whole datasets and
//! [`synth`] makes synthetic ones through a [`rig`] (how a topology's mouth, eyes and
//! brows move); [`features`] turns speech into what stage 1 reads;
//! [`engine`] is the fast CPU inference path; [`export`] and [`render`] write what
//! people open; [`train`] fits the networks and [`eval`] measures them; [`augment`]
//! attaches head pose tracks from 2D trackers to a dataset; [`experiment`] runs the
//! paper's protocol end to end on a synthetic corpus. [`progress`] is how all of them
//! report long work (the CLI draws it) and [`rng`] the one seeded generator.
//!
//! Each module is its own crate so that it can be built, tested and read on its own.

pub use hava_animate as animate;
pub use hava_arkit as arkit;
pub use hava_audio as audio;
pub use hava_augment as augment;
pub use hava_data as data;
pub use hava_engine as engine;
pub use hava_eval as eval;
pub use hava_experiment as experiment;
pub use hava_export as export;
pub use hava_features as features;
pub use hava_io as io;
pub use hava_mesh as mesh;
pub use hava_model as model;
pub use hava_pose as pose;
pub use hava_progress as progress;
pub use hava_render as render;
pub use hava_rig as rig;
pub use hava_rng as rng;
pub use hava_synth as synth;
#[cfg(feature = "track")]
pub use hava_track as track;
pub use hava_train as train;
