//! What `hava animate` is asked to do: [`AnimateOptions`] and the small types of its
//! fields. Every field has a documented default ([`AnimateOptions::new`]).

use std::collections::BTreeSet;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use crate::error::{AnimateError, Result};

/// An output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Format {
    /// `OUT/obj/00000.obj, ...`: the posed head (the ICT head's or the template's faces).
    Obj,
    /// `OUT/ply/00000.ply, ...`: binary little-endian PLY.
    Ply,
    /// `OUT/vertices.npy` (T x N x 3 float32, posed), `OUT/face_motion.npy` (without the
    /// pose), `OUT/pose.npy` (T x 3 axis-angle) and, with the ICT head, `OUT/landmarks.npy`
    /// (the network's 468-vertex motion).
    Npy,
    /// `OUT/<speech stem>.glb`: the ICT head with its 52 ARKit-named morph targets and
    /// their weights, or the template's face motion as morph targets; a rotating head node.
    Glb,
    /// `OUT/<speech stem>.mp4` with the speech as soundtrack (PNG frames without ffmpeg).
    Mp4,
    /// `OUT/arkit.json`, `OUT/arkit.csv` (Live Link Face layout) and `OUT/arkit.png`:
    /// ARKit-52 weights solved from the face motion (default-face topology only; `all`
    /// skips it for other meshes).
    Arkit,
}

impl Format {
    pub const ALL: [Format; 6] = [
        Format::Obj,
        Format::Ply,
        Format::Npy,
        Format::Glb,
        Format::Mp4,
        Format::Arkit,
    ];

    /// What `hava animate` writes when no format is named: the animated head as one GLB,
    /// the preview video and the ARKit weights. The full ICT head's mesh sequences and
    /// arrays (OBJ, PLY, NPY) take about 100, 50 and 40 MB per second of speech at 60 fps,
    /// so they are written when asked for.
    pub const DEFAULT: [Format; 3] = [Format::Glb, Format::Mp4, Format::Arkit];

    pub fn name(self) -> &'static str {
        match self {
            Format::Obj => "obj",
            Format::Ply => "ply",
            Format::Npy => "npy",
            Format::Glb => "glb",
            Format::Mp4 => "mp4",
            Format::Arkit => "arkit",
        }
    }

    /// The format names, comma-separated, for messages.
    pub fn choices() -> String {
        Format::ALL.map(Format::name).join(", ")
    }

    /// Parses a comma-separated list such as `obj,npy,glb` (`all` for every format).
    pub fn parse_list(list: &str) -> Result<BTreeSet<Format>> {
        let mut formats = BTreeSet::new();
        for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            if item.eq_ignore_ascii_case("all") {
                formats.extend(Format::ALL);
            } else {
                formats.insert(item.parse()?);
            }
        }
        if formats.is_empty() {
            return Err(AnimateError::Option(format!(
                "no output format in {list:?} (choose from {})",
                Format::choices()
            )));
        }
        Ok(formats)
    }
}

impl FromStr for Format {
    type Err = AnimateError;

    fn from_str(s: &str) -> Result<Self> {
        Format::ALL
            .into_iter()
            .find(|f| f.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| {
                AnimateError::Option(format!(
                    "unknown output format {s:?} (choose from {})",
                    Format::choices()
                ))
            })
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Where the head pose comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum PoseSource {
    /// The pose module (PsM, stage 2) predicts it from the speech.
    Auto,
    /// A still head: no rotation at all (the face motion is the same as with `Auto`).
    None,
    /// A pose file (see [`crate::posefile`]): CSV or NPY of axis-angle radians, of Euler
    /// angles in degrees ([`PoseFileOptions::euler`]), or (NPY) of 3x3 rotation matrices.
    File(PathBuf),
}

impl FromStr for PoseSource {
    type Err = AnimateError;

    /// `auto`, `none`, or anything else as a file path.
    fn from_str(s: &str) -> Result<Self> {
        Ok(match s {
            "auto" => PoseSource::Auto,
            "none" => PoseSource::None,
            "" => return Err(AnimateError::Option("empty --pose value".into())),
            path => PoseSource::File(PathBuf::from(path)),
        })
    }
}

/// How a pose file is read.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseFileOptions {
    /// Rows per second of the file; `None`: the track is taken to span the speech exactly
    /// (rows / audio duration).
    pub fps: Option<f64>,
    /// The values are Euler angles in degrees in this convention (`xyz` extrinsic, `XYZ`
    /// intrinsic, any order; hava-pose's `EulerConvention::parse`); `None`: rotation
    /// vectors (axis-angle, radians).
    pub euler: Option<String>,
}

/// How much each vertex follows the head rotation.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum PoseWeights {
    /// From the template's rig (see [`crate::template`]): a rig group named `pose` if it
    /// has one; a height falloff below the pivot (full on the head, down to 0.2 at the
    /// lowest vertex) when the template has a neck (a `neck` region) or no rig at all; all
    /// 1 otherwise (the default face is a mask without a neck).
    #[default]
    Auto,
    /// Every vertex rotates rigidly with the head.
    Rigid,
    /// One weight in `[0, 1]` per vertex from a `.npy` or text file.
    File(PathBuf),
}

/// The character the outputs show.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HeadChoice {
    /// The ICT head with the default face; the template itself when `--template` names one.
    #[default]
    Auto,
    /// ICT-FaceKit's full head (eyes, teeth, tongue), driven by ARKit-52 weights solved
    /// from the template's motion (templates of the default face's 468-vertex topology).
    Ict,
    /// The template mesh itself, as the network moves it (the default face's bare mask
    /// unless `--template` names another mesh): for research comparisons.
    Canonical,
}

impl FromStr for HeadChoice {
    type Err = AnimateError;

    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Ok(HeadChoice::Auto),
            "ict" => Ok(HeadChoice::Ict),
            "canonical" => Ok(HeadChoice::Canonical),
            _ => Err(AnimateError::Option(format!(
                "unknown head {s:?} (choose from auto, ict, canonical)"
            ))),
        }
    }
}

/// Which implementation runs stage 1 (and the Whisper encoder feeding it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Stage1Path {
    /// hava-engine's dedicated CPU kernels (fast), Whisper's encoder included.
    #[default]
    Engine,
    /// hava-model's generic candle graph and hava-features' candle Whisper (the references
    /// the engine is tested against).
    Reference,
}

/// Preview video settings.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoOptions {
    /// Frame width and height in pixels.
    pub size: u32,
    /// Anti-aliasing samples per pixel along each axis (1..=4).
    pub supersample: u32,
    /// Write PNG frames even when ffmpeg is installed.
    pub force_png_frames: bool,
    /// The ffmpeg program (name on PATH or path).
    pub ffmpeg: PathBuf,
    /// Frame rate of the preview video: the output rate divided by a whole number (the
    /// video shows every `k`-th frame); `None`: [`DEFAULT_PREVIEW_FPS`] or the output rate
    /// halved until it is no higher.
    pub fps: Option<f64>,
}

/// The preview video's frame rate unless asked otherwise: what players, screen captures
/// and talking-head papers show. At 60 fps output the video shows every second frame,
/// which halves the main job's largest cost (drawing the head) for a preview.
pub const DEFAULT_PREVIEW_FPS: f64 = 30.0;

impl Default for VideoOptions {
    fn default() -> Self {
        Self {
            size: 512,
            supersample: 2,
            force_png_frames: false,
            ffmpeg: PathBuf::from("ffmpeg"),
            fps: None,
        }
    }
}

impl VideoOptions {
    /// Every how many output frames (at `output_fps`) the preview video shows one.
    pub fn frame_step(&self, output_fps: f64) -> Result<usize> {
        let Some(fps) = self.fps else {
            let mut step = 1;
            while output_fps / step as f64 > DEFAULT_PREVIEW_FPS + 1e-9 {
                step += 1;
            }
            return Ok(step);
        };
        let ratio = output_fps / fps;
        let step = ratio.round();
        if !(fps.is_finite() && fps > 0.0) || step < 1.0 || (ratio - step).abs() > 1e-6 * ratio {
            return Err(AnimateError::Option(format!(
                "--preview-fps {fps}: must be the output's {output_fps} fps divided by a whole number \
                 (e.g. {output_fps} or {})",
                output_fps / 2.0
            )));
        }
        Ok(step as usize)
    }
}

/// Everything `hava animate` takes.
#[derive(Debug, Clone, PartialEq)]
pub struct AnimateOptions {
    /// The speech file (wav, flac, mp3, ogg; any rate; mono or stereo).
    pub speech: PathBuf,
    /// Template mesh (OBJ or PLY); `None`: the project's default face,
    /// `assets/face/canonical_face.obj` (see [`crate::template::default_template_path`]).
    pub template: Option<PathBuf>,
    /// Rig TOML of the template (hava-synth's format); `None`: `rig.toml` or
    /// `<template stem>.rig.toml` next to the template, if there is one.
    pub rig: Option<PathBuf>,
    /// Stage-1 checkpoint (may also hold the PsM weights); `None`:
    /// [`crate::template::DEFAULT_MODEL`] in the assets.
    pub model: Option<PathBuf>,
    /// Checkpoint with the PsM weights, when they are not in `model`.
    pub pose_model: Option<PathBuf>,
    pub pose: PoseSource,
    pub pose_file: PoseFileOptions,
    /// Multiplies every rotation angle (0 = still head, 1 = as predicted).
    pub pose_scale: f64,
    /// Gaussian smoothing of the pose track over time, sigma in output frames; `None`: none.
    pub pose_smooth: Option<f64>,
    pub pose_weights: PoseWeights,
    /// Output frames per second (60, 30, 25 or any rate in (0, 240]).
    pub fps: f64,
    /// Frame rate the checkpoint was trained at (its feature windows and PsM steps are at
    /// this rate); `None`: the checkpoint's provenance `mesh_fps`, else 60 (VOCASET).
    pub model_fps: Option<f64>,
    /// Output folder (created).
    pub out: PathBuf,
    pub formats: BTreeSet<Format>,
    /// Formats the template cannot give (ARKit for meshes without the default face's
    /// topology) are skipped with a warning instead of failing the run: for `all` and the
    /// default selection, not for formats named one by one.
    pub skip_unavailable: bool,
    /// Which character the mesh outputs (OBJ, PLY, NPY, GLB, mp4) show.
    pub head: HeadChoice,
    pub stage1: Stage1Path,
    /// Mesh frames per chunk: bounds the working memory (default 128).
    pub chunk_frames: usize,
    /// Audio seconds per feature-extraction segment (default 30; Whisper: one window).
    pub feature_segment_s: f64,
    /// Extra audio context each side of a feature segment, in seconds; `None`: exact for
    /// log-mel (from its FFT size), 2 s for Whisper.
    pub feature_context_s: Option<f64>,
    /// Whisper encoder windows of this many frames (50 per second), overlapping by half,
    /// instead of the model's own definition: short windows let a live session send its
    /// frames sooner (`hava serve`); offline the same option gives the same frames.
    pub feature_window: Option<usize>,
    /// Where `hava setup` put feature-model weights (Whisper); `None`: its default.
    pub cache_dir: Option<PathBuf>,
    pub video: VideoOptions,
}

impl AnimateOptions {
    /// Defaults for `speech`: default template and model, the ICT head, pose `auto` at
    /// scale 1 without smoothing, 60 fps, the [`Format::DEFAULT`] formats, into
    /// `<speech stem>_animation/`.
    pub fn new(speech: impl Into<PathBuf>) -> Self {
        let speech = speech.into();
        let out = PathBuf::from(format!("{}_animation", speech_stem(&speech)));
        Self {
            speech,
            template: None,
            rig: None,
            model: None,
            pose_model: None,
            pose: PoseSource::Auto,
            pose_file: PoseFileOptions::default(),
            pose_scale: 1.0,
            pose_smooth: None,
            pose_weights: PoseWeights::Auto,
            fps: 60.0,
            model_fps: None,
            out,
            formats: Format::DEFAULT.into_iter().collect(),
            skip_unavailable: true,
            head: HeadChoice::Auto,
            stage1: Stage1Path::Engine,
            chunk_frames: 128,
            feature_segment_s: 30.0,
            feature_context_s: None,
            feature_window: None,
            cache_dir: None,
            video: VideoOptions::default(),
        }
    }

    /// Checks ranges; the message names the option.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(AnimateError::Option(m));
        let rate_ok = |r: f64| r.is_finite() && r > 0.0 && r <= 240.0;
        if !rate_ok(self.fps) {
            return bad(format!(
                "--fps {}: must be in (0, 240] (usually 60, 30 or 25)",
                self.fps
            ));
        }
        if let Some(r) = self.model_fps
            && !rate_ok(r)
        {
            return bad(format!("model fps {r}: must be in (0, 240]"));
        }
        if let Some(r) = self.pose_file.fps
            && !(r.is_finite() && r > 0.0 && r <= 10_000.0)
        {
            return bad(format!("--pose-fps {r}: must be in (0, 10000]"));
        }
        if !(self.pose_scale.is_finite() && self.pose_scale.abs() <= 100.0) {
            return bad(format!(
                "--pose-scale {}: must be finite and at most 100",
                self.pose_scale
            ));
        }
        if let Some(s) = self.pose_smooth
            && !(s.is_finite() && s > 0.0 && s <= 1000.0)
        {
            return bad(format!(
                "--pose-smooth {s}: sigma must be in (0, 1000] frames"
            ));
        }
        if self.formats.is_empty() {
            return bad("no output format selected".into());
        }
        if self.chunk_frames == 0 || self.chunk_frames > 100_000 {
            return bad(format!(
                "chunk frames {}: must be in 1..=100000",
                self.chunk_frames
            ));
        }
        if !(self.feature_segment_s.is_finite() && self.feature_segment_s > 0.0) {
            return bad(format!(
                "feature segment {} s: must be > 0",
                self.feature_segment_s
            ));
        }
        if let Some(c) = self.feature_context_s
            && !(c.is_finite() && (0.0..=60.0).contains(&c))
        {
            return bad(format!("feature context {c} s: must be in [0, 60]"));
        }
        self.video.frame_step(self.fps)?;
        if !(16..=4096).contains(&self.video.size) {
            return bad(format!(
                "video size {}: must be in 16..=4096",
                self.video.size
            ));
        }
        Ok(())
    }
}

/// The speech file's stem, used to name outputs (`speech` for an odd path).
pub fn speech_stem(speech: &Path) -> String {
    speech
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "speech".to_string())
}
