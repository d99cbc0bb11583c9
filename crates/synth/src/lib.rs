//! hava's synthetic talking-head corpus: how the project trains and tests without VOCASET.
//!
//! Speech comes from espeak-ng (loaded at run time, [`espeak`]) in many voices and
//! languages reading the project's own sentence corpora ([`corpus`]). Its phoneme timings
//! become mouth targets by articulatory class, blended with coarticulation ([`viseme`]),
//! and move a template through a rig described in TOML (hava-rig's [`rig`], [`motion`]); blinks, brows
//! and a prosody-driven head pose are added ([`prosody`]); every subject gets its own
//! template shape ([`identity`]); or the subjects are a blendshape head's identities moved
//! by its ARKit shapes ([`ict`]). [`generate()`] writes the result in the FaceFormer layout
//! (wav, vertices_npy, templates.pkl) plus poses, phoneme timings and a manifest.
//!
//! Everything is seeded and reproducible. This crate knows nothing of models or terminals:
//! progress goes to the [`hava_progress::Progress`] it is handed; its random streams are
//! [`hava_rng::SplitMix64`]'s.

pub mod corpus;
pub mod error;
pub mod espeak;
pub mod generate;
pub mod ict;
pub mod identity;
pub mod motion;
pub mod prosody;
pub mod viseme;

pub use error::{Result, SynthError};
pub use generate::{
    Animation, DEFAULT_VOICES, Face, SequenceInfo, Setup, SubjectInfo, SubjectPlan, SynthOptions,
    SynthSummary, animate, generate, generate_plan, plan_subjects, subject_voice,
};
/// Rigs live in hava-rig; re-exported so `hava_synth::rig` paths keep working.
pub use hava_rig as rig;
pub use hava_rig::{ResolvedRig, Rig};
pub use viseme::{PhonemeClass, Viseme};
