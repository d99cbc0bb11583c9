//! One module per subcommand.

pub mod animate;
pub mod arkit;
pub mod augment;
pub mod bench;
pub mod data;
pub mod eval;
#[cfg(feature = "track")]
pub mod eval_video;
pub mod experiment;
pub mod features;
pub mod info;
pub mod model;
pub mod serve;
pub mod setup;
pub mod synth;
#[cfg(feature = "track")]
pub mod track;
pub mod train;
pub mod transcribe;
