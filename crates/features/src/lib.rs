//! Speech-content features for stage 1, behind one trait ([`SpeechFeatures`]): the paper's
//! DeepSpeech logits (or any per-sequence `.npy` features) as [`backends::Precomputed`], a
//! built-in librosa-exact log-mel ([`backends::LogMel`]), and the encoder of OpenAI's
//! Whisper base ([`backends::WhisperBase`], 512-d at 50 fps), plus everything that real
//! model needs: the CTranslate2 reader ([`ct2`]), conversion and the network on candle
//! ([`whisper`]), `hava setup` ([`setup`]), the transcription check that proves the
//! weights real ([`transcribe`]), and dataset-wide precomputation ([`precompute`]).

pub mod backends;
mod config;
pub mod ct2;
mod error;
mod fsutil;
pub mod live;
mod manifest;
pub mod precompute;
pub mod setup;
mod speech;
pub mod transcribe;
pub mod whisper;
pub mod windows;

pub use backends::{
    SpeechFeatures, dataset_feature_dir, default_dim, open_backend, open_for_dataset,
    open_from_config,
};
pub use config::FeatureConfig;
pub use error::{Error, Result};
pub use live::LiveFeatures;
pub use windows::{FeatureWindows, mesh_windows};
