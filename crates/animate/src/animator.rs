//! The animation itself, apart from where its frames go: an [`Animator`] is built once from
//! the options (template, checkpoint, engines, character, rig), takes a clip's speech in
//! ([`Animator::decode`], [`Animator::start`]) and plays the clip's frames, chunk by chunk,
//! to any number of [`FrameSink`]s ([`Take::play`]).

mod pose;
mod setup;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hava_arkit::{ARKIT_COUNT, ArkitSolver, SolveStream};
use hava_engine::{PsmEngine, Workspace};
use hava_export::HeadPose;
use hava_features::SpeechFeatures;
use hava_features::backends::LogMel;
use hava_mesh::{BlendshapeHead, Mesh};
use hava_model::ModelConfig;
use hava_pose::{PoseRig, PoseTrack};
use hava_progress::Progress;

use crate::error::{AnimateError, Result};
use crate::head::{IctHead, in_metres, metres_per_unit};
use crate::options::{AnimateOptions, Format, PoseSource, PoseWeights};
use crate::sink::{Clip, Frame, FrameSink};
use crate::stream::{FeatureStream, SegmentPlan, Timeline, stage1_windows};
use crate::template::{HeadRig, find_rig, head_rig, lip_vertices};
use hava_audio::SPEECH_SAMPLE_RATE;
use setup::{
    Character, Stage1Runner, build_stage1, load_character, load_checkpoint, load_psm,
    load_template, open_features, provenance_fps,
};

/// Speech and everything built from the options that does not depend on it.
pub struct Animator<'o> {
    options: &'o AnimateOptions,
    /// The formats to write (the asked ones less those the template cannot give).
    formats: BTreeSet<Format>,
    warnings: Vec<String>,
    template_path: PathBuf,
    template: Mesh,
    template_flat: Vec<f32>,
    character: Character,
    /// Metres per template unit (the solver works in metres).
    metres: f32,
    model_path: PathBuf,
    config: ModelConfig,
    model_fps: f64,
    psm: Option<PsmEngine>,
    /// PsM's input features (log-mel), defined by PsM's mel count.
    pose_features: Option<LogMel>,
    pose_model_path: Option<PathBuf>,
    /// The default face's lip vertices, which the ICT head's preview and GLB tint.
    lips: Vec<usize>,
    /// How the head pose moves the shown mesh; `None` without a pose.
    head: Option<HeadRig>,
    pose_rig: Option<PoseRig>,
    runner: Stage1Runner,
    features: Box<dyn SpeechFeatures>,
    setup_time: Duration,
}

/// A clip's speech, decoded and resampled to 16 kHz.
pub struct Speech {
    pub path: PathBuf,
    pub samples: Vec<f32>,
    pub decode_time: Duration,
}

impl Speech {
    pub fn seconds(&self) -> f64 {
        self.samples.len() as f64 / f64::from(SPEECH_SAMPLE_RATE)
    }
}

impl<'o> Animator<'o> {
    /// Loads and checks everything the options name: the template, the character (the ICT
    /// head and the ARKit solver), the checkpoint and PsM, the rig, stage 1 and its speech
    /// features. Fails before any output is written.
    pub fn new(options: &'o AnimateOptions) -> Result<Self> {
        let (template_path, template) = load_template(options)?;
        let neighbours = template.neighbours()?;
        let mut formats = options.formats.clone();
        let mut warnings = Vec::new();
        // The character (the ICT head, inflated from its npz, and its ARKit solver) loads on
        // a second thread while the checkpoint and the speech model's weights load here:
        // each takes about a tenth of a second on one core. Errors come in the order the
        // steps are listed.
        let (character, loaded) = std::thread::scope(|scope| {
            let character =
                scope.spawn(|| load_character(options, &template, &mut formats, &mut warnings));
            let loaded = load_checkpoint(options, &template_path, &template).and_then(
                |(model_path, checkpoint)| {
                    let features = open_features(options, &checkpoint.meta.config)?;
                    Ok((model_path, checkpoint, features))
                },
            );
            let character = character
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            (character, loaded)
        });
        let character = character?;
        let (model_path, checkpoint, features) = loaded?;
        let metres = metres_per_unit(&template);
        let model_fps = options
            .model_fps
            .or_else(|| provenance_fps(&checkpoint))
            .unwrap_or(60.0);
        let (psm, pose_model_path) = match options.pose {
            PoseSource::Auto => {
                let (psm, path) = load_psm(options, &checkpoint, &model_path)?;
                (Some(psm), Some(path))
            }
            _ => (None, None),
        };
        let rig = find_rig(
            &template_path,
            template.num_vertices(),
            options.rig.as_deref(),
        )?;
        let lips = if character.ict_mesh.is_some() {
            lip_vertices(&template, rig.as_ref())?
        } else {
            Vec::new()
        };
        // A pose track comes with every source but `none`.
        let head = match (&options.pose, character.ict(), &character.solver) {
            (PoseSource::None, ..) => None,
            (_, Some(ict), Some(solver)) => {
                // Only the pivot is taken from the template; the weights are the ICT head's.
                let template_rig = head_rig(&template, rig.as_ref(), &PoseWeights::Rigid)?;
                Some(ict.head_rig(solver, &template_rig, metres, &options.pose_weights)?)
            }
            _ => Some(head_rig(&template, rig.as_ref(), &options.pose_weights)?),
        };
        let pose_rig = head.as_ref().map(HeadRig::pose_rig).transpose()?;
        let pose_features = psm
            .as_ref()
            .map(|psm| LogMel::pose_input(psm.mels()))
            .transpose()
            .map_err(|e| AnimateError::Features {
                audio: options.speech.clone(),
                backend: "log-mel (pose module input)".into(),
                message: e.to_string(),
            })?;
        let template_flat = template.vertices.as_flattened().to_vec();
        let t = Instant::now();
        let runner = build_stage1(
            options,
            &checkpoint,
            &model_path,
            &neighbours,
            &template_flat,
        )?;
        let setup_time = t.elapsed();
        Ok(Animator {
            options,
            formats,
            warnings,
            template_path,
            template,
            template_flat,
            character,
            metres,
            model_path,
            config: checkpoint.meta.config.clone(),
            model_fps,
            psm,
            pose_features,
            pose_model_path,
            lips,
            head,
            pose_rig,
            runner,
            features,
            setup_time,
        })
    }

    /// Decodes `path` to 16 kHz mono.
    pub fn decode(&self, path: &Path) -> Result<Speech> {
        let t = Instant::now();
        let samples = hava_audio::load_mono(path, Some(SPEECH_SAMPLE_RATE))?.samples;
        if samples.is_empty() {
            return Err(hava_audio::Error::NoSamples {
                path: path.to_path_buf(),
            }
            .into());
        }
        Ok(Speech {
            path: path.to_path_buf(),
            samples,
            decode_time: t.elapsed(),
        })
    }

    /// Prepares a clip: its head pose track (PsM over the speech, or the pose file) and its
    /// stage-1 speech features.
    pub fn start<'a>(&'a self, speech: &'a Speech, progress: &dyn Progress) -> Result<Take<'a>> {
        let out = Timeline::new(speech.samples.len(), self.options.fps);
        let model = Timeline::new(speech.samples.len(), self.model_fps);
        let t = Instant::now();
        let mut warnings = Vec::new();
        let pose = self.pose_track(speech, out, model, &mut warnings, progress)?;
        let pose_time = t.elapsed();
        let t = Instant::now();
        let stream = FeatureStream::new(
            self.features.as_ref(),
            &speech.samples,
            &speech.path,
            self.segment_plan(),
        )?;
        Ok(Take {
            animator: self,
            speech,
            out,
            model,
            track: pose.track,
            pose_source: pose.source,
            warnings,
            stream,
            pose_time,
            setup_time: self.setup_time + t.elapsed(),
            peak_bytes: pose.peak_bytes,
        })
    }

    fn segment_plan(&self) -> SegmentPlan {
        SegmentPlan {
            segment_s: self.options.feature_segment_s,
            context_s: self.options.feature_context_s,
        }
    }

    pub(crate) fn options(&self) -> &'o AnimateOptions {
        self.options
    }

    /// The formats to write: those asked for, less any the template cannot give.
    pub(crate) fn formats(&self) -> &BTreeSet<Format> {
        &self.formats
    }

    pub(crate) fn template(&self) -> &Mesh {
        &self.template
    }

    /// The ICT head, when it is the character.
    pub(crate) fn ict(&self) -> Option<IctHead<'_>> {
        self.character.ict()
    }

    /// The ICT head as the ARKit basis and its solver, when loaded.
    pub(crate) fn arkit(&self) -> Option<(&BlendshapeHead, &ArkitSolver)> {
        self.character
            .arkit_head
            .as_ref()
            .zip(self.character.solver.as_ref())
    }

    /// The mesh the outputs show: the ICT head, or the template itself.
    pub(crate) fn shown_mesh(&self) -> &Mesh {
        self.character.ict_mesh.as_ref().unwrap_or(&self.template)
    }

    pub(crate) fn lips(&self) -> &[usize] {
        &self.lips
    }

    pub(crate) fn template_path(&self) -> &Path {
        &self.template_path
    }

    pub(crate) fn model_path(&self) -> &Path {
        &self.model_path
    }

    pub(crate) fn pose_model_path(&self) -> Option<&Path> {
        self.pose_model_path.as_deref()
    }

    /// PsM and its input features, when the pose is predicted.
    pub(crate) fn pose_model(&self) -> Option<(&PsmEngine, &LogMel)> {
        self.psm.as_ref().zip(self.pose_features.as_ref())
    }

    pub(crate) fn speech_features(&self) -> &dyn SpeechFeatures {
        self.features.as_ref()
    }

    pub(crate) fn config(&self) -> &ModelConfig {
        &self.config
    }

    pub(crate) fn solver(&self) -> Option<&ArkitSolver> {
        self.character.solver.as_ref()
    }

    pub(crate) fn model_fps(&self) -> f64 {
        self.model_fps
    }

    pub(crate) fn head(&self) -> Option<&HeadRig> {
        self.head.as_ref()
    }

    /// Warnings from loading (formats skipped).
    pub(crate) fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

/// One clip on its way through stage 1: [`Take::play`] sends its frames to the sinks.
pub struct Take<'a> {
    animator: &'a Animator<'a>,
    speech: &'a Speech,
    out: Timeline,
    model: Timeline,
    track: Option<PoseTrack>,
    pose_source: String,
    warnings: Vec<String>,
    stream: FeatureStream<'a>,
    pose_time: Duration,
    /// Building stage 1, its features and this clip's feature stream.
    setup_time: Duration,
    peak_bytes: usize,
}

/// What playing a clip took.
#[derive(Debug, Clone, Copy)]
pub struct Played {
    pub chunks: usize,
    /// Stage-1 network time.
    pub model_time: Duration,
    /// ARKit solving, the character, the head pose and the sinks' frames.
    pub dress_and_sink_time: Duration,
    pub total_time: Duration,
}

/// What the chunk loop carries from chunk to chunk: stage 1's scratch, the ARKit solver's
/// stream (each frame's weights start from the last's) and the buffers.
pub(crate) struct ChunkState<'s> {
    pub(crate) buffers: ChunkBuffers,
    pub(crate) workspace: Workspace,
    pub(crate) solve: Option<SolveStream<'s>>,
}

impl Animator<'_> {
    /// A chunk loop's state for chunks of up to the options' `chunk_frames`.
    pub(crate) fn chunk_state(&self) -> ChunkState<'_> {
        ChunkState {
            buffers: ChunkBuffers::default(),
            workspace: Workspace::new(self.options.chunk_frames),
            solve: self.character.solver.as_ref().map(ArkitSolver::stream),
        }
    }
}

/// The per-chunk buffers, reused from chunk to chunk.
#[derive(Default)]
pub(crate) struct ChunkBuffers {
    pub(crate) windows: Vec<f32>,
    /// The network's motion of the template.
    face: Vec<f32>,
    /// One frame's shown mesh, without and with head pose.
    shown: Vec<f32>,
    posed: Vec<f32>,
}

impl ChunkBuffers {
    pub(crate) fn bytes(&self) -> usize {
        4 * (self.windows.capacity()
            + self.face.capacity()
            + self.shown.capacity()
            + self.posed.capacity())
    }
}

impl<'a> Take<'a> {
    /// What the sinks are told before the first frame.
    pub fn clip(&self) -> Clip<'_> {
        Clip {
            frames: self.out.frames,
            fps: self.animator.options.fps,
            speech: &self.speech.path,
            mesh: self.animator.shown_mesh(),
            template_vertices: self.animator.template.num_vertices(),
        }
    }

    /// Runs stage 1 chunk by chunk and sends every frame, dressed as the character with its
    /// head pose, to each of `sinks` in turn (after their `begin`).
    pub fn play(
        &mut self,
        sinks: &mut [&mut dyn FrameSink],
        progress: &dyn Progress,
    ) -> Result<Played> {
        let animator = self.animator;
        let clip = self.clip();
        for sink in sinks.iter_mut() {
            sink.begin(&clip)?;
        }
        progress.phase("animating");
        let frames = self.out.frames;
        let chunk = animator.options.chunk_frames;
        let mut state = animator.chunk_state();
        let (mut model_time, mut dress_time) = (Duration::ZERO, Duration::ZERO);
        let mut chunks = 0usize;
        let started = Instant::now();
        for start in (0..frames).step_by(chunk) {
            let range = start..(start + chunk).min(frames);
            stage1_windows(
                &mut self.stream,
                range.clone(),
                self.out,
                self.model,
                animator.config.features.placement(),
                &mut state.buffers.windows,
            )?;
            let poses = self.track.as_ref().map(|t| &t.rotvecs()[range.clone()]);
            let (tm, tw) = animator.animate_chunk(start, &mut state, poses, true, sinks)?;
            model_time += tm;
            dress_time += tw;
            chunks += 1;
            self.peak_bytes = self.peak_bytes.max(
                state.buffers.bytes()
                    + self.stream.peak_bytes()
                    + animator.runner.buffer_bytes(&state.workspace),
            );
            progress.step(range.end as u64, frames as u64, "");
        }
        Ok(Played {
            chunks,
            model_time,
            dress_and_sink_time: dress_time,
            total_time: started.elapsed(),
        })
    }
}

impl Animator<'_> {
    /// Stage 1 on the chunk's windows (`buffers.windows`, frames from `start`), dressed as
    /// the character with `poses` (one per frame) and sent to `sinks`. Returns the network's
    /// time and the rest's.
    pub(crate) fn animate_chunk(
        &self,
        start: usize,
        state: &mut ChunkState,
        poses: Option<&[[f64; 3]]>,
        meshes: bool,
        sinks: &mut [&mut dyn FrameSink],
    ) -> Result<(Duration, Duration)> {
        let ChunkState {
            buffers,
            workspace,
            solve,
        } = state;
        let n = self.template.num_vertices();
        let window = self.config.features.window * self.config.features.dim;
        let frames = buffers.windows.len() / window.max(1);
        let tm = Instant::now();
        buffers.face.resize(frames * n * 3, 0.0);
        self.runner.forward(
            workspace,
            &buffers.windows,
            &self.template_flat,
            &mut buffers.face,
        )?;
        let model_time = tm.elapsed();
        if let Some(i) = buffers.face.iter().position(|v| !v.is_finite()) {
            return Err(AnimateError::NonFinite {
                checkpoint: self.model_path.clone(),
                what: "stage 1",
                frame: start + i / (n * 3),
            });
        }
        let tw = Instant::now();
        // Each frame is dressed and sent before the next is: the sinks (the preview's
        // drawing thread) get the chunk's first frame at once, instead of after the whole
        // chunk has been solved and dressed (a tenth of a second for 128 ICT frames).
        let mut solve = solve.as_mut();
        for k in 0..frames {
            let face = &buffers.face[k * n * 3..(k + 1) * n * 3];
            let arkit = match solve.as_deref_mut() {
                Some(solve) => {
                    Some(solve.next_frame(&in_metres(face.as_chunks::<3>().0, self.metres))?)
                }
                None => None,
            };
            let pose = poses.map(|p| p[k]);
            self.dress(
                face,
                arkit.as_ref(),
                pose,
                meshes,
                &mut buffers.shown,
                &mut buffers.posed,
            )?;
            let frame = Frame {
                index: start + k,
                face,
                arkit: arkit.as_ref(),
                shown: &buffers.shown,
                posed: &buffers.posed,
                pose,
            };
            for sink in sinks.iter_mut() {
                sink.frame(&frame)?;
            }
        }
        Ok((model_time, tw.elapsed()))
    }

    /// With `meshes`, one frame's shown mesh (the ICT head wearing `arkit`, or the face
    /// itself) into `shown`, and into `posed` the same turned by the head pose.
    fn dress(
        &self,
        face: &[f32],
        arkit: Option<&[f32; ARKIT_COUNT]>,
        pose: Option<[f64; 3]>,
        meshes: bool,
        shown: &mut Vec<f32>,
        posed: &mut Vec<f32>,
    ) -> Result<()> {
        shown.clear();
        posed.clear();
        if !meshes {
            return Ok(());
        }
        match (self.ict(), arkit) {
            (Some(ict), Some(weights)) => ict.push_frame(weights, shown)?,
            _ => shown.extend_from_slice(face),
        }
        posed.extend_from_slice(shown);
        if let (Some(pose), Some(rig)) = (pose, &self.pose_rig) {
            rig.apply_in_place(as_vertices(posed), pose)?;
        }
        Ok(())
    }
}

impl<'a> Take<'a> {
    /// The applied head pose track (after scale and smoothing).
    pub fn track(&self) -> Option<&PoseTrack> {
        self.track.as_ref()
    }

    /// The head pose as the exporters take it: the track about the rig's pivot.
    pub fn head_pose(&self) -> Option<HeadPose> {
        match (&self.track, &self.animator.head) {
            (Some(track), Some(head)) => Some(HeadPose {
                track: track.clone(),
                pivot: head.pivot,
                weights: head.weights.clone(),
            }),
            _ => None,
        }
    }

    pub fn frames(&self) -> usize {
        self.out.frames
    }

    pub(crate) fn pose_source(&self) -> &str {
        &self.pose_source
    }

    /// Warnings about the clip (a pose file shorter than the speech).
    pub(crate) fn warnings(&self) -> &[String] {
        &self.warnings
    }

    pub(crate) fn pose_time(&self) -> Duration {
        self.pose_time
    }

    pub(crate) fn setup_time(&self) -> Duration {
        self.setup_time
    }

    /// Largest bytes the per-chunk buffers held at once (PsM's, stage 1's).
    pub(crate) fn peak_bytes(&self) -> usize {
        self.peak_bytes
    }

    pub(crate) fn feature_segments(&self) -> usize {
        self.stream.segments_computed()
    }
}

fn as_vertices(flat: &mut [f32]) -> &mut [[f32; 3]] {
    let (chunks, rest) = flat.as_chunks_mut::<3>();
    debug_assert!(rest.is_empty());
    chunks
}
