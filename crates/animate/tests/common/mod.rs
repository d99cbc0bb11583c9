//! Shared test helpers: synthetic speech as a wav, tiny seeded checkpoints made through
//! hava-model's own API, the default face, and the one-pass reference pipeline built from
//! hava-features / hava-model directly (not from this crate's chunked code).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use hava_mesh::Mesh;
use hava_model::{Device, ModelConfig, Tensor};

pub const SR: u32 = hava_audio::SPEECH_SAMPLE_RATE;

pub fn default_face() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/face/canonical_face.obj")
}

pub fn flame_sample() -> PathBuf {
    hava_testkit::shared_asset("flame/FLAME_sample.ply")
}

/// A 16-bit PCM mono wav.
pub use hava_testkit::write_wav;

/// Speech-like audio at 16 kHz ([`hava_testkit::synthetic_speech`]).
pub fn synthetic_speech(seconds: f64, seed: u64) -> Vec<f32> {
    hava_testkit::synthetic_speech(seconds, SR, seed)
}

/// A wav of synthetic speech in `dir`.
pub fn speech_file(dir: &Path, name: &str, seconds: f64, seed: u64) -> PathBuf {
    let path = dir.join(name);
    write_wav(&path, &synthetic_speech(seconds, seed), SR);
    path
}

/// Tiny widths, log-mel features (16 bands) for stage 1, 16 mels for PsM.
pub fn tiny_config() -> ModelConfig {
    hava_testkit::tiny_config("")
}

/// The documented default widths with an 80-band log-mel front end.
pub fn default_width_config() -> ModelConfig {
    ModelConfig::from_toml_str(
        "[features]\nbackend = \"log-mel\"\ndim = 80\nwindow = 16\n[features.settings]\nn_mels = 80\n",
        "default-width test config",
    )
    .unwrap()
}

/// A checkpoint with seeded random weights (every weight redrawn at a scale where it
/// matters, so PsM's zero-initialised output layer moves the head) for `template`.
pub fn make_checkpoint(path: &Path, template: &Mesh, cfg: &ModelConfig, seed: u64, with_psm: bool) {
    let provenance = serde_json::json!({"tool": "hava-animate tests", "mesh_fps": 60.0});
    hava_bench::reference::save_seeded_checkpoint(path, template, cfg, seed, with_psm, provenance)
        .unwrap();
}

/// One-pass reference: stage-1 vertices `(T, N, 3)` and PsM rotation vectors `(T, 3)` of the
/// whole clip at 60 fps, with hava-features' `mesh_windows` and hava-model's networks.
pub fn one_pass(checkpoint: &Path, template: &Mesh, speech: &Path) -> (Vec<f32>, Vec<f32>) {
    let ck = hava_model::Checkpoint::load(checkpoint, &Default::default(), &Device::Cpu).unwrap();
    let cfg = &ck.meta.config;
    let samples = hava_audio::load_mono(speech, Some(SR)).unwrap().samples;
    let frames = (samples.len() as f64 * 60.0 / f64::from(SR)).floor() as usize;
    let backend = hava_features::open_from_config(&cfg.features, None).unwrap();
    let features = backend.extract(&samples).unwrap();
    let windows = hava_features::mesh_windows(
        &features,
        backend.fps(),
        60.0,
        Some(frames),
        cfg.features.placement(),
    )
    .unwrap();
    let csr = template.neighbours().unwrap();
    let stage1 = ck.stage1(&csr.offsets, &csr.indices).unwrap();
    let t = Tensor::from_slice(
        template.vertices.as_flattened(),
        (template.num_vertices(), 3),
        &Device::Cpu,
    )
    .unwrap();
    let face = stage1
        .forward(&windows.to_tensor(&Device::Cpu).unwrap(), &t)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    let mel = hava_features::backends::LogMel::new(hava_audio::mel::MelConfig {
        n_mels: cfg.psm.mels,
        ..Default::default()
    })
    .unwrap();
    use hava_features::SpeechFeatures;
    let mels = mel.extract(&samples).unwrap();
    let aligned =
        hava_audio::align::interpolate_features(&mels, mel.fps(), 60.0, Some(frames)).unwrap();
    let x =
        Tensor::from_slice(aligned.as_slice(), (1, frames, cfg.psm.mels), &Device::Cpu).unwrap();
    let pose = ck
        .psm()
        .unwrap()
        .forward(&x)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    (face, pose)
}

pub fn read_npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let a = hava_io::NpyArray::read(path).unwrap();
    (a.shape().to_vec(), a.to_f32_vec().unwrap())
}

pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    hava_testkit::max_abs_diff(a, b)
}

/// Options for a quick run in `out`: npy only, tiny chunks.
pub fn quick_options(speech: &Path, model: &Path, out: &Path) -> hava_animate::AnimateOptions {
    let mut o = hava_animate::AnimateOptions::new(speech);
    o.template = Some(default_face());
    o.model = Some(model.to_path_buf());
    o.out = out.to_path_buf();
    o.formats = hava_animate::Format::parse_list("npy").unwrap();
    o.skip_unavailable = false;
    o.chunk_frames = 16;
    o
}
