//! `hava animate SPEECH`: the main job — speech in, an animated talking head with head
//! motion out, as mesh sequences, numpy arrays, a GLB and a preview video.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use hava::animate::{AnimateOptions, Format, HeadChoice, PoseSource, Stage1Path};

use crate::progress;

#[derive(Args)]
pub struct AnimateArgs {
    /// Speech file (wav, flac, mp3, ogg; any rate, mono or stereo).
    pub speech: PathBuf,
    /// Template head mesh (OBJ/PLY); default: the project's face (assets/face).
    #[arg(long)]
    pub template: Option<PathBuf>,
    /// Rig file for the template (pivot, pose weights); default: found beside the template.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Stage-1 checkpoint; default: assets/models/default.safetensors.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Stage-2 (pose) checkpoint, when --model holds no pose network.
    #[arg(long)]
    pub pose_model: Option<PathBuf>,
    /// Head pose: auto (the pose network), none (still head), or a CSV/NPY track file.
    #[arg(long, default_value = "auto")]
    pub pose: PoseSource,
    /// Frame rate of a pose file (default: the track spans the audio).
    #[arg(long)]
    pub pose_fps: Option<f64>,
    /// A pose file holds Euler angles in degrees in this convention (e.g. xyz).
    #[arg(long)]
    pub pose_euler: Option<String>,
    /// Scale the head rotation (0 = still, 1 = as predicted).
    #[arg(long, default_value_t = 1.0)]
    pub pose_scale: f64,
    /// Gaussian smoothing of the pose track, sigma in frames.
    #[arg(long)]
    pub pose_smooth: Option<f64>,
    /// Output frame rate (60, 30 or 25).
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    /// Frame rate of the preview video: the output's divided by a whole number (default:
    /// 30, or the output's when lower; every second frame at 60 fps).
    #[arg(long)]
    pub preview_fps: Option<f64>,
    /// Output folder (default: <speech stem>_animation).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Formats to write: obj,ply,npy,glb,mp4,arkit, or all (default: glb,mp4,arkit; the
    /// full head's OBJ/PLY/NPY take ~100/50/40 MB per second of speech).
    #[arg(long)]
    pub formats: Option<String>,
    /// The character shown: ict (ICT-FaceKit's full head driven by ARKit-52 weights; the
    /// default with the default face), canonical (the template mesh itself: the bare
    /// 468-vertex mask, or the --template mesh), or auto.
    #[arg(long, default_value = "auto")]
    pub head: HeadChoice,
    /// Use the generic candle paths (stage 1 and the Whisper encoder) instead of the fast engine.
    #[arg(long)]
    pub reference: bool,
    /// Cache folder holding the speech model (see `hava setup`).
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    /// Whisper encoder windows of this many frames (50 per second, overlapping by half)
    /// instead of the model's own: the definition `hava serve --feature-window` uses live.
    #[arg(long)]
    pub feature_window: Option<usize>,
}

pub fn run(args: &AnimateArgs) -> Result<()> {
    let mut options = AnimateOptions::new(args.speech.clone());
    options.template = args.template.clone();
    options.rig = args.rig.clone();
    options.model = args.model.clone();
    options.pose_model = args.pose_model.clone();
    options.pose = args.pose.clone();
    options.pose_file.fps = args.pose_fps;
    options.pose_file.euler = args.pose_euler.clone();
    options.pose_scale = args.pose_scale;
    options.pose_smooth = args.pose_smooth;
    options.fps = args.fps;
    options.video.fps = args.preview_fps;
    if let Some(out) = &args.out {
        options.out = out.clone();
    }
    if let Some(list) = &args.formats {
        options.formats = Format::parse_list(list)?;
        // Only `all` lets a format the template cannot give be skipped.
        options.skip_unavailable = list
            .split(',')
            .any(|item| item.trim().eq_ignore_ascii_case("all"));
    }
    options.head = args.head;
    if args.reference {
        options.stage1 = Stage1Path::Reference;
    }
    options.cache_dir = args.cache_dir.clone();
    options.feature_window = args.feature_window;
    let terminal = progress::Terminal::new("animate");
    let report = hava::animate::run(&options, &terminal)?;
    terminal.finish();
    println!("{report}");
    Ok(())
}
