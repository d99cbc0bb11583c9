//! Video in: MediaPipe's Face Landmarker run in-process (the TFLite models converted to
//! ONNX by `scripts/assets/convert_mediapipe.py`, run with tract), so a talking-head video
//! becomes per-frame landmarks on the default face's own topology (MediaPipe's canonical
//! face: landmarks 0..467 are its vertices), ARKit-named blendshape scores and the head
//! pose.
//!
//! | module | MediaPipe's part |
//! |---|---|
//! | [`video`] | frames decoded by ffmpeg (RGB24) |
//! | [`detect`] | Face Detector: BlazeFace short range, SSD anchors, weighted NMS |
//! | [`rect`] | regions of interest (`NormalizedRect`), crops (`ImageToTensor`) |
//! | [`landmarks`] | face landmarks (478), the next frame's region |
//! | [`blendshapes`] | 52 blendshape scores from 146 landmarks |
//! | [`geometry`] | face geometry pipeline: metric landmarks, facial transformation matrix |
//! | [`smoothing`] | video mode's One Euro landmark filter |
//! | [`tracker`] | the video-mode loop |
//! | [`dataset`] | training datasets from videos (`hava data from-video`) |

pub mod blendshapes;
pub mod dataset;
pub mod detect;
pub mod error;
pub mod geometry;
pub mod landmarks;
pub mod models;
pub mod output;
pub mod rect;
pub mod smoothing;
pub mod tracker;
pub mod video;

pub use error::{Result, TrackError};
pub use models::FaceModels;
pub use output::{Track, track_video};
pub use tracker::{FaceFrame, Tracker, TrackerOptions};
pub use video::{Decoder, RgbFrame, VideoInfo};
