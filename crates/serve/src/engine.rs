//! What a session computes with: an [`Engine`] (built once, shared by every session) and
//! its per-session [`EngineSession`]. [`AnimatorEngine`] is the real one, an
//! [`hava_animate::Animator`] and its [`hava_animate::Live`] sessions; the trait lets the
//! server's protocol and limits be tested with a stand-in that makes frames without a model.

use std::path::PathBuf;

use hava_animate::{AnimateOptions, Animator, Format, FrameSink, Live};

use crate::error::Result;

pub type EngineError = Box<dyn std::error::Error + Send + Sync>;

/// What `/info` and the `ready` message say about the engine.
#[derive(Debug, Clone)]
pub struct EngineInfo {
    /// The default output rate.
    pub fps: f64,
    /// A session's look-ahead at that rate (seconds).
    pub lookahead_s: f64,
    /// Vertices per frame of the `vertices` output.
    pub vertex_count: usize,
    /// Whether frames carry ARKit weights.
    pub arkit: bool,
    /// Whether frames carry a head pose.
    pub pose: bool,
    /// The checkpoint, for `/info`.
    pub model: String,
}

/// The shared part: built once, used by every session's thread.
pub trait Engine: Send + Sync + 'static {
    fn info(&self) -> &EngineInfo;
    /// A session at `fps` frames per second.
    fn session(&self, fps: f64) -> Result<Box<dyn EngineSession + '_>, EngineError>;
}

/// One session's state; it runs on the session's own thread.
pub trait EngineSession {
    /// The most audio after a frame's time (seconds) that the frame waits for.
    fn lookahead_s(&self) -> f64;
    /// Appends 16 kHz samples; sends the frames that became final. Returns their count.
    fn push(&mut self, samples: &[f32], sink: &mut dyn FrameSink) -> Result<usize, EngineError>;
    /// Ends the audio and sends the remaining frames.
    fn finish(&mut self, sink: &mut dyn FrameSink) -> Result<usize, EngineError>;
    /// The largest lag seen: audio received minus a sent frame's time (seconds).
    fn max_lag_s(&self) -> f64;
}

/// The options a server starts from: `hava animate`'s defaults (model, template, ICT head,
/// pose `auto`, 60 fps), with the ARKit solver asked for (the `arkit` format, skipped for a
/// template it cannot solve). A server writes no files; the speech path is never read.
pub fn serve_options() -> AnimateOptions {
    let mut options = AnimateOptions::new("<live audio>");
    options.formats = [Format::Arkit].into();
    options.skip_unavailable = true;
    options
}

/// The animator every session shares.
pub struct AnimatorEngine {
    animator: Animator<'static>,
    info: EngineInfo,
}

impl AnimatorEngine {
    /// Loads everything `options` names (see [`Animator::new`]). The options live as long
    /// as the process: an animator borrows them and every session borrows the animator.
    pub fn new(options: AnimateOptions) -> Result<Self> {
        options.validate()?;
        let options: &'static AnimateOptions = Box::leak(Box::new(options));
        let animator = Animator::new(options)?;
        let model = match &options.model {
            Some(p) => p.clone(),
            None => hava_animate::template::default_model_path().unwrap_or_else(|_| PathBuf::new()),
        };
        // A first session now, so what only a session loads (the speech model's weights)
        // fails the start, not every client.
        let lookahead_s = animator.live(None)?.lookahead_s();
        let info = EngineInfo {
            fps: options.fps,
            lookahead_s,
            vertex_count: animator.template_vertices(),
            // The server asks for the ARKit format ([`serve_options`]): the solver is
            // there for the ICT head and the default face's topology.
            arkit: animator.solves_arkit(),
            pose: animator.has_pose(),
            model: model.display().to_string(),
        };
        Ok(AnimatorEngine { animator, info })
    }

    pub fn animator(&self) -> &Animator<'static> {
        &self.animator
    }

    /// `/head.glb`: the shown head with its 52 ARKit morph targets at rest; `None` for the
    /// bare template (no ARKit targets).
    pub fn head_glb(&self) -> Result<Option<Vec<u8>>> {
        Ok(self.animator.head_glb()?)
    }
}

impl Engine for AnimatorEngine {
    fn info(&self) -> &EngineInfo {
        &self.info
    }

    fn session(&self, fps: f64) -> Result<Box<dyn EngineSession + '_>, EngineError> {
        // The server sends weights, pose and the face's vertices, never the head's mesh.
        Ok(Box::new(LiveSession(
            self.animator.live(Some(fps))?.without_meshes(),
        )))
    }
}

struct LiveSession<'a>(Live<'a>);

impl EngineSession for LiveSession<'_> {
    fn lookahead_s(&self) -> f64 {
        self.0.lookahead_s()
    }

    fn push(&mut self, samples: &[f32], sink: &mut dyn FrameSink) -> Result<usize, EngineError> {
        Ok(self.0.push(samples, &mut [sink])?)
    }

    fn finish(&mut self, sink: &mut dyn FrameSink) -> Result<usize, EngineError> {
        Ok(self.0.finish(&mut [sink])?)
    }

    fn max_lag_s(&self) -> f64 {
        self.0.max_lag_s()
    }
}
