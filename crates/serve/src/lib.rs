//! `hava serve`: speech in while it is still arriving, the animated head out as each frame
//! becomes final. The protocol is `docs/serve.md`; this crate is its server.
//!
//! - [`Server`] holds one [`Engine`] (the model, loaded once; [`AnimatorEngine`] wraps
//!   hava-animate's `Animator`) and answers HTTP: the viewer page, three.js, the shown
//!   head (`/head.glb`, [`AnimatorEngine::head_glb`]), `/info` and the `/ws` sessions.
//! - Each session runs its compute on a thread of its own ([`session`] internals), so the
//!   async runtime only moves bytes; its queues are bounded both ways.
//! - [`protocol`] is the message layer (header, chunks, frames) without sockets;
//!   other input rates reach 16 kHz through `hava_audio::resample::StreamResampler`.
//! - [`bench`] is `hava bench --serve`'s loopback client; [`viewer_setup`] installs the
//!   viewer's three.js (`hava setup --viewer`).

pub mod bench;
mod engine;
mod error;
pub mod protocol;
mod server;
mod session;
pub mod viewer_setup;

pub use engine::{AnimatorEngine, Engine, EngineError, EngineInfo, EngineSession, serve_options};
pub use error::{Result, ServeError};
pub use server::{Limits, ServeOptions, Server, THREE_VERSION, default_three_dir, run};
