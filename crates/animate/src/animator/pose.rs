//! A clip's head pose track: PsM over the speech in chunks, or a pose file; resampled to
//! the output rate, then scaled and smoothed.

use std::path::{Path, PathBuf};

use hava_engine::PsmEngine;
use hava_features::backends::LogMel;
use hava_model::ModelError;
use hava_pose::{Boundary, GaussianSmoothing, PoseTrack};
use hava_progress::Progress;

use super::{Animator, Speech};
use crate::error::{AnimateError, Result};
use crate::options::PoseSource;
use crate::stream::{FeatureStream, SegmentPlan, Timeline, frame_rows};

/// A clip's head pose, and where it came from.
pub(super) struct PoseOutcome {
    pub(super) track: Option<PoseTrack>,
    /// For the report: `auto (PsM)`, `none (still head)` or `file ... at F fps`.
    pub(super) source: String,
    /// Peak bytes of PsM's buffers.
    pub(super) peak_bytes: usize,
}

impl Animator<'_> {
    /// The head pose at the output rate, scaled and smoothed as asked.
    pub(super) fn pose_track(
        &self,
        speech: &Speech,
        out: Timeline,
        model: Timeline,
        warnings: &mut Vec<String>,
        progress: &dyn Progress,
    ) -> Result<PoseOutcome> {
        let options = self.options;
        let mut pose = match &options.pose {
            PoseSource::None => PoseOutcome {
                track: None,
                source: "none (still head)".to_string(),
                peak_bytes: 0,
            },
            PoseSource::Auto => self.predicted_pose(speech, out, model, progress)?,
            PoseSource::File(path) => self.file_pose(path, speech.seconds(), out, warnings)?,
        };
        if let Some(mut track) = pose.track.take() {
            if options.pose_scale != 1.0 {
                track = track.scaled(options.pose_scale)?;
            }
            if let Some(sigma) = options.pose_smooth {
                track = track.smoothed(&smoothing(sigma)?);
            }
            pose.track = Some(track);
        }
        Ok(pose)
    }

    /// PsM over the speech, resampled to the output rate.
    fn predicted_pose(
        &self,
        speech: &Speech,
        out: Timeline,
        model: Timeline,
        progress: &dyn Progress,
    ) -> Result<PoseOutcome> {
        let (psm, backend) = self.pose_model().expect("loaded for pose auto");
        progress.phase("head pose");
        let (rotvecs, peak_bytes) = run_psm(
            (psm, backend),
            &speech.samples,
            &speech.path,
            model,
            self.options.chunk_frames,
            self.segment_plan(),
            progress,
        )
        .map_err(|e| match e {
            AnimateError::NonFinite { what, frame, .. } => AnimateError::NonFinite {
                checkpoint: self.pose_model_path.clone().unwrap_or_default(),
                what,
                frame,
            },
            other => other,
        })?;
        let track =
            PoseTrack::new(rotvecs, self.model_fps)?.resample_to(self.options.fps, out.frames)?;
        Ok(PoseOutcome {
            track: Some(track),
            source: "auto (PsM)".to_string(),
            peak_bytes,
        })
    }

    /// The pose file's track, resampled to the output rate (its last pose held when it is
    /// shorter than the speech, with a warning).
    fn file_pose(
        &self,
        path: &Path,
        audio_seconds: f64,
        out: Timeline,
        warnings: &mut Vec<String>,
    ) -> Result<PoseOutcome> {
        let options = self.options;
        let read = crate::posefile::read_pose_file(path, 1.0, options.pose_file.euler.as_deref())?;
        let file_fps = options
            .pose_file
            .fps
            .unwrap_or(read.len() as f64 / audio_seconds);
        let track = PoseTrack::new(read.rotvecs().to_vec(), file_fps).map_err(|e| {
            AnimateError::PoseFile {
                path: path.to_path_buf(),
                message: e.to_string(),
            }
        })?;
        if track.duration_s() + 1.0 / file_fps < audio_seconds - 1e-6 {
            warnings.push(format!(
                "{}: the pose track lasts {:.2} s, the speech {:.2} s: its last pose is held",
                path.display(),
                track.duration_s() + 1.0 / file_fps,
                audio_seconds
            ));
        }
        Ok(PoseOutcome {
            track: Some(track.resample_to(options.fps, out.frames)?),
            source: format!("file {} at {file_fps:.3} fps", path.display()),
            peak_bytes: 0,
        })
    }
}

/// A Gaussian filter of `sigma` frames with taps out to 4 sigma (at least the paper's 29).
fn smoothing(sigma: f64) -> Result<GaussianSmoothing> {
    let half = ((4.0 * sigma).ceil() as usize).max(14);
    Ok(GaussianSmoothing::new(
        sigma,
        2 * half + 1,
        Boundary::Reflect,
    )?)
}

/// PsM over the whole clip, `chunk` model frames at a time, its state carried across.
/// Returns the rotation vectors and the peak bytes of its buffers.
fn run_psm(
    (psm, backend): (&PsmEngine, &LogMel),
    samples: &[f32],
    speech: &Path,
    model: Timeline,
    chunk: usize,
    plan: SegmentPlan,
    progress: &dyn Progress,
) -> Result<(Vec<[f64; 3]>, usize)> {
    // PsM's input as training defines it, interpolated to one row per model frame.
    let mut stream = FeatureStream::new(backend, samples, speech, plan)?;
    let mut state = psm.new_stream();
    let mut rows = Vec::new();
    let mut values = Vec::new();
    let mut rotvecs = Vec::with_capacity(model.frames);
    let mut peak = 0;
    for start in (0..model.frames).step_by(chunk) {
        let range = start..(start + chunk).min(model.frames);
        let len = range.len();
        frame_rows(&mut stream, range.clone(), model, &mut rows)?;
        values.resize(len * 3, 0.0);
        psm.forward_chunk(&mut state, &rows, &mut values)
            .map_err(|e| ModelError::Input(format!("pose module: {e}")))?;
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(AnimateError::NonFinite {
                checkpoint: PathBuf::new(),
                what: "the pose module",
                frame: start + i / 3,
            });
        }
        rotvecs.extend(
            values
                .chunks_exact(3)
                .map(|r| [f64::from(r[0]), f64::from(r[1]), f64::from(r[2])]),
        );
        peak = peak.max(
            4 * (rows.capacity() + values.capacity())
                + state.allocated_bytes()
                + stream.peak_bytes(),
        );
        progress.step(range.end as u64, model.frames as u64, "");
    }
    Ok((rotvecs, peak))
}
