//! The run: an [`Animator`] from the options, the clip's frames played to the file sinks
//! inside a hidden staging folder, and an all-or-nothing move of the results into place.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hava_pose::PoseTrack;
use hava_progress::Progress;

use crate::animator::{Animator, Played, Speech, Take};
use crate::error::{AnimateError, Result};
use crate::options::{AnimateOptions, Format, speech_stem};
use crate::outputs::{Sink, file_sinks};
use crate::report::{AnimateReport, Output, PoseSummary, Timings};
use crate::sink::{Finished, FrameSink};

/// Runs the whole pipeline, telling `progress` its phases (`loading`, `head pose`,
/// `animating`, `writing FORMAT`) and the frames done.
pub fn run(options: &AnimateOptions, progress: &dyn Progress) -> Result<AnimateReport> {
    options.validate()?;
    let started = Instant::now();
    progress.phase("loading");
    let animator = Animator::new(options)?;
    let speech = animator.decode(&options.speech)?;
    let mut take = animator.start(&speech, progress)?;
    let mut staging = Staging::create(options)?;
    let (mut streams, mut exports) = file_sinks(&animator, &staging.dir)?;
    let played = {
        let mut sinks: Vec<&mut dyn FrameSink> = streams
            .iter_mut()
            .chain(exports.iter_mut())
            .map(|sink| sink.as_mut() as &mut dyn FrameSink)
            .collect();
        take.play(&mut sinks, progress)?
    };
    let head_pose = take.head_pose();
    let mut finished = Finished {
        track: take.track(),
        head_pose: head_pose.as_ref(),
        face_motion: None,
        warnings: Vec::new(),
        progress,
    };
    let tw = Instant::now();
    let mut outputs = finish_all(streams, &mut finished)?;
    let streamed_finish = tw.elapsed();
    let te = Instant::now();
    outputs.extend(finish_all(exports, &mut finished)?);
    // Without NPY the face motion was only there for the exports to read back.
    if let Some(face_path) = finished.face_motion.take()
        && !animator.formats().contains(&Format::Npy)
    {
        std::fs::remove_file(&face_path)
            .map_err(|e| AnimateError::io(&face_path, "cannot remove temporary file", e))?;
    }
    let exports_time = te.elapsed();
    staging.commit(&mut outputs, &options.out)?;
    let mut timings = timings(&speech, &take, &played, streamed_finish, exports_time);
    timings.total = started.elapsed();
    let warnings = [animator.warnings(), take.warnings(), &finished.warnings].concat();
    Ok(report(
        &animator, &speech, &take, &played, outputs, warnings, timings,
    ))
}

/// Finishes `sinks` in order, collecting their outputs.
fn finish_all(sinks: Vec<Sink>, finished: &mut Finished) -> Result<Vec<Output>> {
    let mut outputs = Vec::new();
    for sink in sinks {
        outputs.extend(sink.finish(finished)?);
    }
    Ok(outputs)
}

fn timings(
    speech: &Speech,
    take: &Take,
    played: &Played,
    streamed_finish: Duration,
    exports: Duration,
) -> Timings {
    let streamed_writes = played.dress_and_sink_time + streamed_finish;
    Timings {
        decode: speech.decode_time,
        pose: take.pose_time(),
        stage1: played.model_time + take.setup_time(),
        features_and_windows: played.total_time - played.model_time - played.dress_and_sink_time,
        streamed_writes,
        exports,
        total: Duration::ZERO,
    }
}

fn report(
    animator: &Animator,
    speech: &Speech,
    take: &Take,
    played: &Played,
    outputs: Vec<Output>,
    warnings: Vec<String>,
    timings: Timings,
) -> AnimateReport {
    let options = animator.options();
    let head = animator.head();
    AnimateReport {
        speech: options.speech.clone(),
        template: animator.template_path().to_path_buf(),
        model: animator.model_path().to_path_buf(),
        pose_model: animator.pose_model_path().map(Path::to_path_buf),
        audio_seconds: speech.seconds(),
        frames: take.frames(),
        fps: options.fps,
        model_fps: animator.model_fps(),
        vertices: animator.shown_mesh().num_vertices(),
        head: animator.ict().map(|ict| {
            format!(
                "{}, driven by ARKit-52 weights solved from the template's motion",
                ict.head.name
            )
        }),
        stage1: options.stage1,
        pose: PoseSummary {
            source: take.pose_source().to_string(),
            stats: take.track().map(PoseTrack::stats),
            rig: head.map(|h| h.description.clone()),
            pivot: head.map(|h| h.pivot),
            rigid: head.is_some_and(|h| h.weights.is_none()),
        },
        outputs,
        warnings,
        timings,
        chunks: played.chunks,
        feature_segments: take.feature_segments(),
        peak_chunk_bytes: take.peak_bytes(),
    }
}

/// The hidden folder inside OUT the outputs are written in; removed unless the run got to
/// the end.
struct Staging {
    dir: PathBuf,
    committed: bool,
}

impl Staging {
    fn create(options: &AnimateOptions) -> Result<Self> {
        std::fs::create_dir_all(&options.out)
            .map_err(|e| AnimateError::io(&options.out, "cannot create output folder", e))?;
        // Killed runs' staging folders and temporaries (best effort; a live run's are kept).
        let _ = hava_io::atomic::sweep_stale_temporaries(&options.out, false);
        let stem = speech_stem(&options.speech);
        let staging = Staging {
            dir: options.out.join(format!(
                ".hava-animate-{}-{stem}.partial",
                std::process::id()
            )),
            committed: false,
        };
        let _ = std::fs::remove_dir_all(&staging.dir);
        std::fs::create_dir_all(&staging.dir)
            .map_err(|e| AnimateError::io(&staging.dir, "cannot create staging folder", e))?;
        Ok(staging)
    }

    /// Everything is complete: moves each output into `out` (updating its path) and
    /// removes the staging folder.
    fn commit(&mut self, outputs: &mut [Output], out: &Path) -> Result<()> {
        for output in outputs {
            let name = output
                .path
                .file_name()
                .expect("staged outputs have names")
                .to_owned();
            let target = out.join(&name);
            commit(&output.path, &target)?;
            output.path = target;
        }
        self.committed = true;
        std::fs::remove_dir_all(&self.dir)
            .map_err(|e| AnimateError::io(&self.dir, "cannot remove staging folder", e))
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Replaces `target` (file or folder) with `staged`.
fn commit(staged: &Path, target: &Path) -> Result<()> {
    if let Ok(meta) = std::fs::symlink_metadata(target) {
        let removed = if meta.is_dir() {
            std::fs::remove_dir_all(target)
        } else {
            std::fs::remove_file(target)
        };
        removed.map_err(|e| AnimateError::io(target, "cannot replace the previous output", e))?;
    }
    std::fs::rename(staged, target)
        .map_err(|e| AnimateError::io(target, "cannot move output into place", e))
}
