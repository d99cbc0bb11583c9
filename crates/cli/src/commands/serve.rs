//! `hava serve`: the live server (docs/serve.md). Loads the model once, makes the shown
//! head's GLB, prints the URL and serves until Ctrl-C.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;
use hava::animate::{HeadChoice, PoseSource, Stage1Path};
use hava_serve::{AnimatorEngine, Limits, ServeOptions, Server};

#[derive(Args)]
pub struct ServeArgs {
    /// Address to listen on (loopback by default; another address exposes the server).
    #[arg(long, default_value = "127.0.0.1:8737")]
    pub bind: SocketAddr,
    /// Checkpoint (stage 1, and PsM when it holds one); default: assets/models/default.safetensors.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Stage-2 (pose) checkpoint, when --model holds no pose network.
    #[arg(long)]
    pub pose_model: Option<PathBuf>,
    /// Template head mesh (OBJ/PLY); default: the project's face.
    #[arg(long)]
    pub template: Option<PathBuf>,
    /// Rig file for the template (pivot, pose weights); default: found beside the template.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// The character: ict, canonical or auto (as `hava animate --head`).
    #[arg(long, default_value = "auto")]
    pub head: HeadChoice,
    /// Head pose: auto (the pose network) or none (still head); pose files cannot be live.
    #[arg(long, default_value = "auto")]
    pub pose: PoseSource,
    /// Scale the head rotation (0 = still, 1 = as predicted).
    #[arg(long, default_value_t = 1.0)]
    pub pose_scale: f64,
    /// Default output frame rate (a session's header may ask for another).
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    /// Whisper encoder windows of this many frames (50 per second, overlapping by half):
    /// frames leave sooner; `hava animate --feature-window` computes the same offline.
    /// 0: the model's own windows (30 s: exact offline features, but frames wait up to 30 s).
    #[arg(long, default_value_t = 100)]
    pub feature_window: usize,
    /// Sessions must give this token (?token=T or Authorization: Bearer T) for /ws and /info.
    #[arg(long)]
    pub token: Option<String>,
    /// The three.js npm package folder (node_modules/three); default:
    /// $HAVA_BROWSER_TOOLS/node_modules/three, else <cache dir>/viewer/node_modules/three.
    #[arg(long)]
    pub three: Option<PathBuf>,
    /// Sessions at once; more are refused with an error message.
    #[arg(long, default_value_t = 16)]
    pub max_sessions: usize,
    /// Seconds a session may go without a message before it is closed.
    #[arg(long, default_value_t = 30.0)]
    pub idle_timeout_s: f64,
    /// Seconds of audio one session may send.
    #[arg(long, default_value_t = 600.0)]
    pub max_audio_s: f64,
    /// Use the generic candle paths instead of the fast engine.
    #[arg(long)]
    pub reference: bool,
    /// Cache folder holding the speech model (see `hava setup`).
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
}

pub fn run(args: &ServeArgs) -> Result<()> {
    // A pose file is refused by the animator's first live session, at start.
    if args.max_sessions == 0 || args.max_sessions > 4096 {
        bail!("--max-sessions {}: must be in 1..=4096", args.max_sessions);
    }
    if !(args.idle_timeout_s.is_finite()
        && args.idle_timeout_s > 0.0
        && args.idle_timeout_s <= 86_400.0)
    {
        bail!(
            "--idle-timeout-s {}: must be in (0, 86400]",
            args.idle_timeout_s
        );
    }
    if !(args.max_audio_s.is_finite() && args.max_audio_s > 0.0) {
        bail!("--max-audio-s {}: must be > 0", args.max_audio_s);
    }
    let mut options = hava_serve::serve_options();
    options.model = args.model.clone();
    options.pose_model = args.pose_model.clone();
    options.template = args.template.clone();
    options.rig = args.rig.clone();
    options.head = args.head;
    options.pose = args.pose.clone();
    options.pose_scale = args.pose_scale;
    options.fps = args.fps;
    options.feature_window = (args.feature_window > 0).then_some(args.feature_window);
    if args.reference {
        options.stage1 = Stage1Path::Reference;
    }
    options.cache_dir = args.cache_dir.clone();
    let engine = AnimatorEngine::new(options).context("cannot start the live animation")?;
    let head = engine.head_glb().context("cannot make the shown head")?;
    let serve = ServeOptions {
        token: args.token.clone(),
        three_dir: args.three.clone(),
        limits: Limits {
            max_sessions: args.max_sessions,
            idle_timeout: Duration::from_secs_f64(args.idle_timeout_s),
            max_audio_s: args.max_audio_s,
            ..Limits::default()
        },
    };
    let server = Server::new(Arc::new(engine), head, serve);
    hava_serve::run(server, args.bind, |addr| {
        println!("listening on http://{addr}/");
    })?;
    Ok(())
}
