//! What a dataset hands out: the index entry of a sequence, a loaded sequence, region
//! masks.

use std::path::PathBuf;

use hava_audio::Audio;
use hava_pose::PoseTrack;
use serde::Serialize;

/// The index entry of one sequence: everything known without reading vertices or audio.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SequenceInfo {
    pub subject: String,
    pub sentence: String,
    /// Frames after downsampling ([`OpenOptions::frame_stride`]).
    pub frames: usize,
    /// Frames as stored.
    pub source_frames: usize,
    /// Frames per second after downsampling.
    pub fps: f64,
    /// Vertices per frame.
    pub vertices: usize,
    pub audio_duration_s: f64,
    pub audio_sample_rate: u32,
    /// Whether a head pose track is available ([`Dataset::pose`]).
    pub has_pose: bool,
}

impl SequenceInfo {
    /// `<subject>_<sentence>`, the file stem FaceFormer uses and the key in problem reports.
    pub fn key(&self) -> String {
        sequence_key(&self.subject, &self.sentence)
    }

    /// Duration of the mesh frames in seconds.
    pub fn mesh_duration_s(&self) -> f64 {
        self.frames as f64 / self.fps
    }
}

pub(crate) fn sequence_key(subject: &str, sentence: &str) -> String {
    format!("{subject}_{sentence}")
}

/// One fully loaded sequence.
#[derive(Debug, Clone)]
pub struct Sequence {
    pub info: SequenceInfo,
    /// Mono audio at its stored rate.
    pub audio: Audio,
    /// `frames x vertices x 3` values, frame after frame, in dataset units.
    pub vertices: Vec<f32>,
    /// The subject's neutral template.
    pub template: Vec<[f32; 3]>,
    /// Head pose (rotation vectors, radians) per frame, at the sequence's fps.
    pub pose: Option<PoseTrack>,
}

impl Sequence {
    /// The vertices of frame `i` (`vertices x 3` values).
    pub fn frame(&self, i: usize) -> &[f32] {
        let len = self.info.vertices * 3;
        &self.vertices[i * len..(i + 1) * len]
    }
}

/// A per-vertex weight mask of a face region (MeshTalk's `weighted_mouth_mask.txt`, ...).
#[derive(Debug, Clone, PartialEq)]
pub struct RegionMask {
    /// Region name from the file name (`mouth`, `eye`, `forehead`, ...).
    pub name: String,
    pub path: PathBuf,
    /// One weight per template vertex.
    pub weights: Vec<f32>,
}

impl RegionMask {
    /// Indices of the vertices whose weight is at least `threshold`.
    pub fn vertices_above(&self, threshold: f32) -> Vec<usize> {
        (0..self.weights.len())
            .filter(|&i| self.weights[i] >= threshold)
            .collect()
    }
}
