//! Where an animation's frames go: a [`FrameSink`] is told about the clip, receives every
//! frame as it is computed, and is finished once the last one has gone out. The file
//! outputs ([`crate::outputs`]) are sinks; a live viewer would be one more.

use std::path::{Path, PathBuf};

use hava_arkit::ARKIT_COUNT;
use hava_export::HeadPose;
use hava_mesh::Mesh;
use hava_pose::PoseTrack;
use hava_progress::Progress;

use crate::error::Result;
use crate::report::Output;

/// What a sink is told before the first frame.
#[derive(Clone, Copy)]
pub struct Clip<'c> {
    /// Output frames.
    pub frames: usize,
    pub fps: f64,
    pub speech: &'c Path,
    /// The mesh the frames show (the ICT head's drawn mesh, or the template).
    pub mesh: &'c Mesh,
    /// Vertices of the template the network moves.
    pub template_vertices: usize,
}

/// One output frame (vertices flattened `x, y, z, ...`).
#[derive(Clone, Copy)]
pub struct Frame<'f> {
    pub index: usize,
    /// The network's motion of the template, without head pose.
    pub face: &'f [f32],
    /// The ARKit-52 weights solved from `face`, when the ICT head or ARKit output needs them.
    pub arkit: Option<&'f [f32; ARKIT_COUNT]>,
    /// The shown mesh without head pose (empty from a live session without meshes,
    /// [`crate::Live::without_meshes`]).
    pub shown: &'f [f32],
    /// The shown mesh turned by the head pose (equal to `shown` without a pose; empty with
    /// `shown`).
    pub posed: &'f [f32],
    /// The head rotation applied to `posed` (rotation vector, radians); `None` without a pose.
    pub pose: Option<[f64; 3]>,
}

/// What the sinks are told after the last frame, passed to each in turn.
pub struct Finished<'a> {
    /// The applied head pose track (after scale and smoothing).
    pub track: Option<&'a PoseTrack>,
    /// The track about the rig's pivot, as the exporters take it.
    pub head_pose: Option<&'a HeadPose>,
    /// The streamed face motion file, once the sink writing it has finished: the formats
    /// that make several passes read it back.
    pub face_motion: Option<PathBuf>,
    /// Warnings for the report.
    pub warnings: Vec<String>,
    pub progress: &'a dyn Progress,
}

/// A consumer of an animation's frames.
pub trait FrameSink {
    /// Called once before the first frame (files are created here).
    fn begin(&mut self, _clip: &Clip) -> Result<()> {
        Ok(())
    }

    /// Called for every frame, in order.
    fn frame(&mut self, frame: &Frame) -> Result<()>;

    /// Called once after the last frame; returns what was written.
    fn finish(self: Box<Self>, finished: &mut Finished) -> Result<Vec<Output>>;
}
