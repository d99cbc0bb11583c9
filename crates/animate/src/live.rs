//! Speech that is still arriving: a [`Live`] session takes 16 kHz samples in pieces of any
//! size and sends every frame to its sinks as soon as all the audio the frame depends on
//! has arrived: its speech-feature rows are final ([`hava_features::live`]), its stage-1
//! window lies inside the audio so far, and the head pose frames it is sampled between
//! are computed (PsM is an LSTM: it runs forward as the audio comes). Each frame equals
//! the one [`Take::play`](crate::Take::play) computes offline for the whole audio with the
//! same feature definition; `hava serve` is one user of it.

use std::path::{Path, PathBuf};

use hava_audio::SPEECH_SAMPLE_RATE;
use hava_engine::{PsmEngine, PsmStream};
use hava_model::ModelError;
use hava_pose::{PoseTrack, Rotation};

use crate::animator::{Animator, ChunkState};
use crate::error::{AnimateError, Result};
use crate::options::PoseSource;
use crate::sink::FrameSink;
use crate::stream::{LiveRows, Timeline, frame_rows, stage1_windows};

/// One live session of an [`Animator`]; see the module docs.
pub struct Live<'a> {
    animator: &'a Animator<'a>,
    /// Output frames per second.
    fps: f64,
    model_fps: f64,
    received: usize,
    finished: bool,
    features: LiveRows<'a>,
    pose: Option<LivePose<'a>>,
    chunks: ChunkState<'a>,
    poses: Vec<[f64; 3]>,
    /// Whether frames carry the shown mesh (the ICT head's 26,719 vertices).
    meshes: bool,
    sent: usize,
    max_lag_s: f64,
}

/// PsM run forward over the audio so far.
struct LivePose<'a> {
    psm: &'a PsmEngine,
    mels: LiveRows<'a>,
    state: PsmStream,
    /// Model-rate rotations computed so far.
    track: PoseTrack,
    rows: Vec<f32>,
    values: Vec<f32>,
    scale: f64,
    /// The first output frame's rotation, which scaling is relative to.
    first: Option<Rotation>,
}

/// What names a live session in errors (there is no audio file).
fn live_label() -> PathBuf {
    PathBuf::from("<live audio>")
}

impl<'o> Animator<'o> {
    /// The shown head as a GLB with the 52 ARKit-named morph targets at rest and no
    /// animation, for a live viewer to drive; `None` when the character is the bare
    /// template (no ARKit targets).
    pub fn head_glb(&self) -> Result<Option<Vec<u8>>> {
        let Some((head, _)) = self.arkit().filter(|_| self.ict().is_some()) else {
            return Ok(None);
        };
        let dir = tempfile::tempdir().map_err(|e| {
            AnimateError::io(
                std::env::temp_dir(),
                "cannot create a temporary folder in",
                e,
            )
        })?;
        let path = dir.path().join("head.glb");
        let rest = [[0.0f32; hava_arkit::ARKIT_COUNT]];
        // The head turns about the rig's pivot, as in `hava animate`'s GLB: a one-frame
        // track at rest carries the pivot into the file.
        let pose = match self.head() {
            Some(rig) => Some(hava_export::HeadPose {
                track: PoseTrack::new(vec![[0.0; 3]], self.options().fps)?,
                pivot: rig.pivot,
                weights: rig.weights.clone(),
            }),
            None => None,
        };
        crate::arkit::write_head_glb(
            head,
            self.lips(),
            &rest,
            self.options().fps,
            pose.as_ref(),
            None,
            &path,
        )?;
        let bytes = std::fs::read(&path)
            .map_err(|e| AnimateError::io(&path, "cannot read the head GLB back", e))?;
        Ok(Some(bytes))
    }

    /// Vertices of the template the network moves (a frame's `face` holds 3 values each).
    pub fn template_vertices(&self) -> usize {
        self.template().num_vertices()
    }

    /// Whether frames carry ARKit weights (the solver is loaded: the ICT head, or the
    /// ARKit format asked for on the default face's topology).
    pub fn solves_arkit(&self) -> bool {
        self.solver().is_some()
    }

    /// Whether frames carry a head pose.
    pub fn has_pose(&self) -> bool {
        self.head().is_some()
    }

    /// A live session at `fps` output frames per second (`None`: the options' rate).
    /// Fails for what cannot be live: a pose file, pose smoothing (it looks ahead), a
    /// backend that reads precomputed features.
    pub fn live(&self, fps: Option<f64>) -> Result<Live<'_>> {
        let options = self.options();
        let fps = fps.unwrap_or(options.fps);
        if !(fps.is_finite() && fps > 0.0 && fps <= 240.0) {
            return Err(AnimateError::Option(format!(
                "fps must be in (0, 240], got {fps}"
            )));
        }
        if matches!(options.pose, PoseSource::File(_)) {
            return Err(AnimateError::Option(
                "a pose file cannot drive a live session (use pose auto or none)".into(),
            ));
        }
        if options.pose_smooth.is_some() {
            return Err(AnimateError::Option(
                "pose smoothing looks ahead of the audio and cannot be live".into(),
            ));
        }
        let label = live_label();
        let features = LiveRows::new(self.speech_features(), &label)?;
        let pose = match (&options.pose, self.pose_model()) {
            (PoseSource::Auto, Some((psm, mels))) => Some(LivePose {
                psm,
                mels: LiveRows::new(mels, &label)?,
                state: psm.new_stream(),
                track: PoseTrack::new(Vec::new(), self.model_fps())?,
                rows: Vec::new(),
                values: Vec::new(),
                scale: options.pose_scale,
                first: None,
            }),
            _ => None,
        };
        Ok(Live {
            animator: self,
            fps,
            model_fps: self.model_fps(),
            received: 0,
            finished: false,
            features,
            pose,
            chunks: self.chunk_state(),
            poses: Vec::new(),
            meshes: true,
            sent: 0,
            max_lag_s: 0.0,
        })
    }
}

impl Live<'_> {
    /// Frames without the shown mesh (`shown` and `posed` empty): for a client that takes
    /// the ARKit weights, the pose and the face's vertices, the head's mesh is most of the
    /// work per frame.
    pub fn without_meshes(mut self) -> Self {
        self.meshes = false;
        self
    }

    /// Output frames per second.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// The algorithmic look-ahead: the most audio after a frame's time (seconds) that the
    /// frame can wait for before it is final (the speech features' windows, then the
    /// stage-1 window's rows ahead of its frame and one interpolation step).
    pub fn lookahead_s(&self) -> f64 {
        let ahead = self.animator.config().features.placement().ahead() as f64;
        let stage1 = self.features.lookahead_s() + (ahead + 1.0) / self.model_fps;
        let pose = self
            .pose
            .as_ref()
            .map_or(0.0, |p| p.mels.lookahead_s() + 2.0 / self.model_fps);
        stage1.max(pose) + 1.0 / self.fps
    }

    /// Appends `samples` (16 kHz mono) and sends every frame that became final to each of
    /// `sinks` (their `frame`; `begin`/`finish` are the caller's). Returns the frames sent.
    pub fn push(&mut self, samples: &[f32], sinks: &mut [&mut dyn FrameSink]) -> Result<usize> {
        if self.finished {
            return Err(AnimateError::Option(
                "audio pushed to a live session after its end".into(),
            ));
        }
        if samples.is_empty() {
            return Ok(0);
        }
        self.features.push(samples)?;
        if let Some(pose) = &mut self.pose {
            pose.mels.push(samples)?;
        }
        self.received += samples.len();
        self.advance(sinks)
    }

    /// Ends the audio and sends the remaining frames. Returns the frames sent by this call.
    pub fn finish(&mut self, sinks: &mut [&mut dyn FrameSink]) -> Result<usize> {
        if self.finished {
            return Ok(0);
        }
        if self.received == 0 {
            return Err(hava_audio::Error::NoSamples { path: live_label() }.into());
        }
        self.finished = true;
        self.features.finish()?;
        if let Some(pose) = &mut self.pose {
            pose.mels.finish()?;
        }
        self.advance(sinks)
    }

    /// Frames at `fps` whose audio has arrived (once finished, the clip's timeline: at
    /// least one).
    fn frames_at(&self, fps: f64) -> usize {
        if self.finished {
            Timeline::new(self.received, fps).frames
        } else {
            (self.received as f64 * fps / f64::from(SPEECH_SAMPLE_RATE)).floor() as usize
        }
    }

    /// Runs PsM over every model frame whose input is final.
    fn advance_pose(&mut self) -> Result<()> {
        let (model_frames, finished, r) = (
            self.frames_at(self.model_fps),
            self.finished,
            self.model_fps,
        );
        let chunk = self.animator.options().chunk_frames;
        let Some(pose) = &mut self.pose else {
            return Ok(());
        };
        let timeline = Timeline {
            fps: r,
            frames: model_frames,
        };
        loop {
            let start = pose.track.len();
            let mut end = start;
            while end < model_frames
                && end - start < chunk
                && (finished || pose.mels.covers(end as f64 / r, end as f64 / r))
            {
                end += 1;
            }
            if end == start {
                return Ok(());
            }
            frame_rows(&mut pose.mels, start..end, timeline, &mut pose.rows)?;
            pose.values.resize((end - start) * 3, 0.0);
            pose.psm
                .forward_chunk(&mut pose.state, &pose.rows, &mut pose.values)
                .map_err(|e| ModelError::Input(format!("pose module: {e}")))?;
            if let Some(i) = pose.values.iter().position(|v| !v.is_finite()) {
                return Err(AnimateError::NonFinite {
                    checkpoint: self
                        .animator
                        .pose_model_path()
                        .map(Path::to_path_buf)
                        .unwrap_or_default(),
                    what: "the pose module",
                    frame: start + i / 3,
                });
            }
            for r in pose.values.chunks_exact(3) {
                pose.track
                    .push([f64::from(r[0]), f64::from(r[1]), f64::from(r[2])])?;
            }
            pose.mels.drop_before((end.saturating_sub(1)) as f64 / r);
        }
    }

    /// Whether output frame `i` is final: its stage-1 window inside the audio so far, its
    /// feature rows final, the pose frames around it computed.
    fn ready(&self, i: usize, model_frames: usize) -> bool {
        if self.finished {
            return true;
        }
        let ahead = self.animator.config().features.placement().ahead() as f64;
        let c = i as f64 * self.model_fps / self.fps;
        let last = model_frames as f64 - 1.0;
        // Beyond the audio's last model frame the window is zero-padded: not yet known. Its
        // last row is `ahead - 1` rows after the frame.
        if model_frames == 0 || c + ahead - 1.0 > last {
            return false;
        }
        // The rows stage1_windows prepares reach to the window's clamped end.
        let hi = (c + ahead).clamp(0.0, last) / self.model_fps;
        if !self.features.covers(hi, hi) {
            return false;
        }
        match &self.pose {
            None => true,
            // The output rate samples PsM's track between two model frames.
            Some(pose) => pose.track.len() >= (i as f64 / self.fps * self.model_fps) as usize + 2,
        }
    }

    /// Sends every output frame that is final, a chunk at a time.
    fn advance(&mut self, sinks: &mut [&mut dyn FrameSink]) -> Result<usize> {
        self.advance_pose()?;
        let model_frames = self.frames_at(self.model_fps);
        let frames = self.frames_at(self.fps);
        let chunk = self.animator.options().chunk_frames;
        let placement = self.animator.config().features.placement();
        let model = Timeline {
            fps: self.model_fps,
            frames: model_frames.max(1),
        };
        let out = Timeline {
            fps: self.fps,
            frames,
        };
        let before = self.sent;
        loop {
            let start = self.sent;
            let mut end = start;
            while end < frames && end - start < chunk && self.ready(end, model_frames) {
                end += 1;
            }
            if end == start {
                break;
            }
            stage1_windows(
                &mut self.features,
                start..end,
                out,
                model,
                placement,
                &mut self.chunks.buffers.windows,
            )?;
            self.chunk_poses(start..end)?;
            let poses = self.pose.as_ref().map(|_| self.poses.as_slice());
            self.animator
                .animate_chunk(start, &mut self.chunks, poses, self.meshes, sinks)?;
            if !self.finished {
                let lag =
                    self.received as f64 / f64::from(SPEECH_SAMPLE_RATE) - start as f64 / self.fps;
                self.max_lag_s = self.max_lag_s.max(lag);
            }
            self.sent = end;
            // No later frame's window reaches back before this one's.
            let c = end as f64 * self.model_fps / self.fps;
            let back = placement.back as f64;
            self.features
                .drop_before(((c - back).max(0.0) - 1.0).max(0.0) / self.model_fps);
        }
        Ok(self.sent - before)
    }

    /// The output-rate head rotations of frames `range` (scaled as the options ask).
    fn chunk_poses(&mut self, range: std::ops::Range<usize>) -> Result<()> {
        self.poses.clear();
        let Some(pose) = &mut self.pose else {
            return Ok(());
        };
        for i in range {
            let rotvec = pose.track.sample_at(i as f64 / self.fps)?.to_rotvec();
            if pose.scale == 1.0 {
                self.poses.push(rotvec);
                continue;
            }
            let first = *pose
                .first
                .get_or_insert_with(|| Rotation::from_rotvec(rotvec));
            // PoseTrack::scaled, frame by frame.
            let scaled = first.slerp(&Rotation::from_rotvec(rotvec), pose.scale);
            self.poses.push(scaled.to_rotvec());
        }
        Ok(())
    }

    /// Samples received so far.
    pub fn samples_received(&self) -> usize {
        self.received
    }

    /// Frames sent so far.
    pub fn frames_sent(&self) -> usize {
        self.sent
    }

    /// The largest lag seen while the audio was arriving: audio received (seconds) minus
    /// the time of the earliest frame sent by that push.
    pub fn max_lag_s(&self) -> f64 {
        self.max_lag_s
    }
}

// One animator serves every session of a server, each on its own thread.
const _: () = {
    const fn shared_between_threads<T: Send + Sync>() {}
    shared_between_threads::<Animator<'static>>();
};
