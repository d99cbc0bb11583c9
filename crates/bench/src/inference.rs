//! The side-by-side benchmark behind `hava bench`: in one run it measures the machine's
//! GEMM rate (the same gemm crate, a large f32 product), the fast stage-1 path, the
//! generic candle path it is tested against, the GFLOP/s reached inside the GraphConv
//! layers, time and memory from 1 s to 60 s of audio, and, when PyTorch is importable,
//! the identical network in PyTorch eager (scripts/bench/torch_stage1.py) on the same
//! weights and input. It then times every other stage of `hava animate` per second of
//! audio (the Whisper base encoder and stage 2, each fast and candle, PsM's log-mel, posing,
//! the NPY stream writers) and sums them into the end-to-end real-time factor. The machine
//! is shared and its speed drifts, so every comparison is reported as a ratio of figures
//! taken in this one run.

use std::fmt;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use candle_core::Device;
use hava_engine::kernels::{MatRef, cpu_features, matmul};
use hava_engine::whisper::WhisperEncoderEngine;
use hava_engine::{PsmEngine, Stage1Engine, Workspace};
use hava_model::ModelConfig;

use crate::error::{BenchError, Result};
use crate::mesh::{self, Template};
use crate::reference::{
    max_abs_diff, pseudo_random, random_features, random_mels, reference_forward, reference_psm,
    reference_psm_chunk, reference_stage1,
};
use crate::twin::{run_twin_script, torch_available, write_twin_inputs};

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Mesh frame rate (frames per second of audio).
    pub fps: usize,
    /// Audio lengths for the scaling table, seconds.
    pub seconds: Vec<f64>,
    /// Frames the (slow) candle reference runs; its time is scaled to one second.
    pub candle_frames: usize,
    /// Frames per chunk of the fast path.
    pub chunk_frames: usize,
    /// Run the PyTorch twin when `python -c "import torch"` works.
    pub torch: bool,
    /// The Python interpreter for the twin.
    pub python: String,
    /// The twin script; default `scripts/bench/torch_stage1.py` of this repository.
    pub torch_script: PathBuf,
    /// Meshes: `(label, template)`; default FLAME (the asset, or a generated grid of its
    /// size) and a 468-vertex face-sized grid.
    pub meshes: Vec<(String, Template)>,
    /// Time the Whisper base encoder when `hava setup` has put its weights in this cache
    /// folder (see `hava_features::setup::resolve_cache_dir`); `None`: skip it.
    pub whisper_cache_dir: Option<PathBuf>,
    /// Timed encoder windows (the best counts; the first one also warms up).
    pub whisper_runs: usize,
}

impl BenchOptions {
    /// The setup: 60 fps, 1/10/60 s, FLAME size and the default face size.
    pub fn standard() -> Result<Self> {
        Ok(Self {
            fps: 60,
            seconds: vec![1.0, 10.0, 60.0],
            candle_frames: 8,
            chunk_frames: hava_engine::face_engine::DEFAULT_CHUNK_FRAMES,
            torch: true,
            python: "python3".into(),
            torch_script: PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../../scripts/bench/torch_stage1.py"),
            meshes: vec![
                ("flame".into(), mesh::flame_or_grid()?),
                ("face".into(), Template::grid(mesh::FACE_VERTICES)?),
            ],
            whisper_cache_dir: hava_features::setup::resolve_cache_dir(None).ok(),
            whisper_runs: 2,
        })
    }
}

/// Encoder frames per second of Whisper (one frame per 320 samples at 16 kHz).
const WHISPER_FPS: f64 = 50.0;
/// Encoder frames of one Whisper window (30 s).
const WHISPER_WINDOW_FRAMES: usize = 1500;
/// Context `hava animate` keeps on each side of the frames it uses from one window
/// (crates/animate/src/stream.rs: 2 s for Whisper), so each 30 s window yields 26 s.
const WHISPER_CONTEXT_S: f64 = 2.0;
/// Width of Whisper base's encoder states (stage 1's input with that backend).
const WHISPER_DIM: usize = 512;

/// The Whisper base encoder's speed: hava-features' candle model and the fast path
/// ([`WhisperEncoderEngine`]) on the same window.
#[derive(Debug, Clone, PartialEq)]
pub struct WhisperResult {
    /// candle: one full 30 s window (best of the runs).
    pub window: Duration,
    /// Audio seconds `hava animate` uses from each window.
    pub used_seconds: f64,
    /// candle: encoder seconds per second of audio in `hava animate`'s streaming.
    pub real_time_factor: f64,
    /// The fast path: one full window (best of the runs, after a warm-up).
    pub fast_window: Duration,
    /// Reading the weights into each (best of the runs).
    pub load: Duration,
    pub candle_load: Duration,
    /// A short clip as `hava animate` encodes it with the shipped model's windows; `Err`
    /// says why it was not measured.
    pub clip: std::result::Result<ClipEncoding, String>,
    pub fast_real_time_factor: f64,
    /// The fast path's FLOP rate over the whole window (mel front end included).
    pub fast_gflops: f64,
    /// Max |fast - candle| over the window's states, and the largest |state|.
    pub max_abs_diff_vs_candle: f64,
    pub max_abs_state: f64,
}

/// The fast encoder on one short clip, in the window the shipped default model's config
/// gives it (`fit_frames`: the clip's length rounded up, not Whisper's padded 30 s).
#[derive(Debug, Clone, PartialEq)]
pub struct ClipEncoding {
    pub seconds: f64,
    /// Encoder frames of its window.
    pub window_frames: usize,
    /// Best of the runs.
    pub encode: Duration,
    /// Encoding, and encoding plus loading the weights, per second of the clip.
    pub rtf: f64,
    pub rtf_with_load: f64,
}

/// The short clip's length: a sentence or two of speech.
const CLIP_SECONDS: f64 = 5.0;

/// A [`CLIP_SECONDS`] clip through the fast encoder, windowed as
/// `assets/models/default.toml` says.
fn bench_fitted_clip(
    fast: &WhisperEncoderEngine,
    runs: usize,
    load: Duration,
) -> std::result::Result<ClipEncoding, String> {
    let config = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/default.toml");
    let shipped = ModelConfig::load(&config).map_err(|e| format!("skipped: {e}"))?;
    let stitch = hava_features::backends::whisper_stitch(&shipped.features.settings)
        .map_err(|e| format!("skipped: {e}"))?;
    let seconds = CLIP_SECONDS;
    let audio = test_audio(seconds);
    let window_frames = stitch.window_len(0, (seconds * WHISPER_FPS).ceil() as usize);
    let (encode, _) = best_of(runs, || Ok(fast.encode_window(&audio, window_frames)?))
        .map_err(|e| format!("failed: {e}"))?;
    Ok(ClipEncoding {
        seconds,
        window_frames,
        encode,
        rtf: encode.as_secs_f64() / seconds,
        rtf_with_load: (encode + load).as_secs_f64() / seconds,
    })
}

/// Stage 2: the fast pose module beside hava-model's candle `Psm`, streamed in chunks.
#[derive(Debug, Clone, PartialEq)]
pub struct Stage2Bench {
    pub chunk_frames: usize,
    /// Seconds per second of audio (best of 3 runs over one second).
    pub fast_rtf: f64,
    pub candle_rtf: f64,
    pub max_abs_diff_vs_candle: f64,
    pub gflops: f64,
}

/// The figures that do not depend on the mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeechBench {
    /// `Ok`, or why it was skipped.
    pub whisper: std::result::Result<WhisperResult, String>,
    /// PsM's input: the librosa-exact 80-band log-mel, seconds per second of audio.
    pub log_mel_rtf: f64,
    pub stage2: Stage2Bench,
}

/// The stages of `hava animate` for one mesh, seconds per second of audio.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineBench {
    /// The Whisper encoder (when measured) plus PsM's log-mel.
    pub features_rtf: f64,
    /// Stage 1 (fast path) at the feature width the run's features have: Whisper base's
    /// 512-d states when the encoder was timed, else the default config's.
    pub stage1_rtf: f64,
    pub stage1_feature_dim: usize,
    pub stage2_rtf: f64,
    /// `PoseRig::apply_in_place` with a height-falloff weight per vertex (the costliest
    /// rig), on a copy of every frame as `hava animate` does.
    pub pose_rtf: f64,
    /// Two NPY stream writers (face motion and posed vertices), as `hava animate
    /// --format npy` writes.
    pub export_rtf: f64,
    /// The sum of the above.
    pub end_to_end_rtf: f64,
    pub frames_per_second: f64,
    /// Whether the sum includes the Whisper encoder.
    pub includes_whisper: bool,
}

/// One audio length of the scaling table.
#[derive(Debug, Clone, PartialEq)]
pub struct ScalePoint {
    pub audio_seconds: f64,
    pub wall: Duration,
    /// Seconds of compute per second of audio.
    pub real_time_factor: f64,
    /// Bytes the engine's buffers hold after the run (streamed chunk by chunk).
    pub workspace_bytes: usize,
    /// The process's peak resident memory after the run (VmHWM), when readable.
    pub peak_rss_bytes: Option<u64>,
}

/// The PyTorch twin's result.
#[derive(Debug, Clone, PartialEq)]
pub struct TorchResult {
    pub version: String,
    /// Max |torch - fast path| on the same input.
    pub max_abs_diff: f64,
    /// Stage 1 seconds per second of audio with 2 threads.
    pub rtf_2_threads: f64,
    /// The best over the thread settings tried, and which it was.
    pub rtf_best: f64,
    pub best_threads: usize,
}

/// Results for one mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshBench {
    pub label: String,
    pub source: String,
    pub vertices: usize,
    /// Fast path, stage 1 seconds per second of audio (best of 3 runs over one second).
    pub fast_rtf: f64,
    pub fast_fps: f64,
    /// candle reference, seconds per second of audio (scaled from `candle_frames`).
    pub candle_rtf: f64,
    pub max_abs_diff_vs_candle: f64,
    /// FLOP rate of the products inside GraphConv layers k >= 1 (their whole time:
    /// product, epilogue, neighbour sum).
    pub graph_conv_gflops: f64,
    /// Share of all stage-1 time spent in GraphConv layers k >= 1.
    pub graph_conv_time_share: f64,
    pub scaling: Vec<ScalePoint>,
    /// `Ok` with the twin's result, or `Err` with why it was skipped or failed.
    pub torch: std::result::Result<TorchResult, String>,
    pub pipeline: PipelineBench,
}

/// Everything one benchmark run measured.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchReport {
    pub cpu_features: &'static str,
    pub threads: usize,
    pub fps: usize,
    /// The same gemm crate on a large square f32 product, all threads, best of 3.
    pub gemm_gflops: f64,
    pub gemm_size: usize,
    pub speech: SpeechBench,
    pub meshes: Vec<MeshBench>,
}

/// The machine's f32 GEMM rate: best of 3 products of two `size x size` matrices.
pub fn gemm_rate(size: usize, threads: usize) -> f64 {
    let a = pseudo_random(size * size, 1);
    let b = pseudo_random(size * size, 2);
    let mut c = vec![0f32; size * size];
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        matmul(
            &mut c,
            size,
            MatRef::dense(&a, size, size),
            MatRef::dense(&b, size, size),
            false,
            threads,
        );
        best = best.min(t.elapsed().as_secs_f64());
    }
    2.0 * (size as f64).powi(3) / best / 1e9
}

/// Peak resident memory of this process (Linux VmHWM), if readable.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Runs the whole benchmark.
pub fn run(opts: &BenchOptions) -> Result<BenchReport> {
    let threads = rayon::current_num_threads();
    let gemm_size = 1536;
    let gemm_gflops = gemm_rate(gemm_size, threads);
    let speech = bench_speech(opts)?;
    let meshes = opts
        .meshes
        .iter()
        .map(|(label, t)| bench_mesh(opts, &speech, label, t))
        .collect::<Result<Vec<_>>>()?;
    Ok(BenchReport {
        cpu_features: cpu_features(),
        threads,
        fps: opts.fps,
        gemm_gflops,
        gemm_size,
        speech,
        meshes,
    })
}

/// Speech-like test audio: amplitude-modulated harmonics (content does not change cost).
fn test_audio(seconds: f64) -> Vec<f32> {
    let rate = 16_000.0;
    (0..(seconds * rate) as usize)
        .map(|i| {
            let t = i as f32 / rate as f32;
            let envelope = 0.5 + 0.5 * (std::f32::consts::TAU * 3.0 * t).sin();
            let voice: f32 = (1..=5)
                .map(|h| (std::f32::consts::TAU * 150.0 * h as f32 * t).sin() / h as f32)
                .sum();
            0.1 * envelope * voice
        })
        .collect()
}

/// Best wall time of `runs` calls.
fn best_of<T>(runs: usize, mut f: impl FnMut() -> Result<T>) -> Result<(Duration, T)> {
    let mut best = Duration::MAX;
    let mut last = None;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        let v = f()?;
        best = best.min(t.elapsed());
        last = Some(v);
    }
    Ok((best, last.expect("at least one run")))
}

/// The Whisper encoder, when its weights are installed; `Err` says why not.
fn bench_whisper(opts: &BenchOptions) -> std::result::Result<WhisperResult, String> {
    let Some(cache) = &opts.whisper_cache_dir else {
        return Err("skipped: switched off".into());
    };
    let dir = hava_features::setup::whisper_base_dir(cache);
    if hava_features::setup::installed(&dir).is_none() {
        return Err(format!(
            "skipped: run hava setup (no Whisper base weights in {})",
            dir.display()
        ));
    }
    // Loading is part of every `hava animate`: timed too (best of the runs, so the file is
    // in the page cache for both).
    let (candle_load, model) = best_of(opts.whisper_runs, || {
        Ok(hava_features::whisper::WhisperModel::load(
            &dir,
            &Device::Cpu,
        )?)
    })
    .map_err(|e| format!("failed: {e}"))?;
    let (load, fast) = best_of(opts.whisper_runs, || Ok(WhisperEncoderEngine::load(&dir)?))
        .map_err(|e| format!("failed: {e}"))?;
    let window_s = WHISPER_WINDOW_FRAMES as f64 / WHISPER_FPS;
    let audio = test_audio(window_s);
    let (window, expected) = best_of(opts.whisper_runs, || {
        Ok(model.encode_window(&audio, WHISPER_WINDOW_FRAMES)?)
    })
    .map_err(|e| format!("failed: {e}"))?;
    // One more run than candle: the first also allocates the reused buffers.
    let (fast_window, got) = best_of(opts.whisper_runs + 1, || {
        Ok(fast.encode_window(&audio, WHISPER_WINDOW_FRAMES)?)
    })
    .map_err(|e| format!("failed: {e}"))?;
    let clip = bench_fitted_clip(&fast, opts.whisper_runs + 1, load);
    let used_seconds = window_s - 2.0 * WHISPER_CONTEXT_S;
    let states = expected.as_slice();
    Ok(WhisperResult {
        window,
        used_seconds,
        real_time_factor: window.as_secs_f64() / used_seconds,
        fast_window,
        load,
        candle_load,
        clip,
        fast_real_time_factor: fast_window.as_secs_f64() / used_seconds,
        fast_gflops: fast.flops_per_window(WHISPER_WINDOW_FRAMES) / fast_window.as_secs_f64() / 1e9,
        max_abs_diff_vs_candle: max_abs_diff(got.as_slice(), states) as f64,
        max_abs_state: states.iter().fold(0f32, |a, v| a.max(v.abs())) as f64,
    })
}

/// Features, and stage 2 fast beside candle: the parts that do not depend on the mesh.
fn bench_speech(opts: &BenchOptions) -> Result<SpeechBench> {
    let whisper = bench_whisper(opts);

    let cfg = ModelConfig::default();
    let mel = hava_features::backends::LogMel::pose_input(cfg.psm.mels)?;
    let seconds = CLIP_SECONDS;
    let audio = test_audio(seconds);
    let (t, _) = best_of(3, || {
        Ok(hava_features::SpeechFeatures::extract(&mel, &audio)?)
    })?;
    let log_mel_rtf = t.as_secs_f64() / seconds;

    // Stage 2 over one second, chunk by chunk, both paths with their streaming state.
    let fps = opts.fps.max(1);
    let chunk = opts.chunk_frames.max(1);
    let (psm, varmap) = reference_psm(&cfg, 13)?;
    let engine = PsmEngine::from_varmap(&cfg, &varmap)?;
    let m = engine.mels();
    let mels = random_mels(m, fps, 6);
    let (candle, expected) = best_of(3, || {
        let mut state = psm.zero_state(1)?;
        let mut y = Vec::with_capacity(fps * 3);
        for piece in mels.chunks(chunk * m) {
            y.extend(reference_psm_chunk(&psm, &mut state, piece, m)?);
        }
        Ok(y)
    })?;
    let mut stream = engine.new_stream();
    let mut out = vec![0f32; chunk * 3];
    let mut got = vec![0f32; fps * 3];
    let (fast, ()) = best_of(3, || {
        stream = engine.new_stream();
        for (piece, o) in mels.chunks(chunk * m).zip(got.chunks_mut(chunk * 3)) {
            let o_len = o.len();
            engine.forward_chunk(&mut stream, piece, &mut out[..o_len])?;
            o.copy_from_slice(&out[..o_len]);
        }
        Ok(())
    })?;
    let fast_rtf = fast.as_secs_f64();
    Ok(SpeechBench {
        whisper,
        log_mel_rtf,
        stage2: Stage2Bench {
            chunk_frames: chunk,
            fast_rtf,
            candle_rtf: candle.as_secs_f64(),
            max_abs_diff_vs_candle: max_abs_diff(&got, &expected) as f64,
            gflops: engine.flops_per_frame() * fps as f64 / fast_rtf / 1e9,
        },
    })
}

/// Stage 1's fast path over one second (after a warm-up second) with `cfg`'s input.
fn stage1_rtf(cfg: &ModelConfig, template: &Template, opts: &BenchOptions) -> Result<f64> {
    let (_, varmap) = reference_stage1(cfg, template, 17)?;
    let engine = Stage1Engine::from_varmap(cfg, &template.offsets, &template.indices, &varmap)?;
    let fps = opts.fps.max(1);
    let features = random_features(cfg, fps, 4);
    let mut ws = Workspace::new(opts.chunk_frames);
    let mut out = vec![0f32; fps * template.vertex_count() * 3];
    let (t, ()) = best_of(3, || {
        Ok(engine.forward_into(&mut ws, &features, Some(&template.vertices), &mut out)?)
    })?;
    Ok(t.as_secs_f64())
}

/// Posing one second of frames and writing them as `hava animate` does.
fn bench_pose_and_export(opts: &BenchOptions, template: &Template) -> Result<(f64, f64)> {
    let fps = opts.fps.max(1);
    let n = template.vertex_count();
    let (verts, rest) = template.vertices.as_chunks::<3>();
    debug_assert!(rest.is_empty());
    let pivot = hava_pose::default_pivot(verts)?;
    let weights = hava_pose::HeightFalloff::for_mesh(verts, pivot)?.weights(verts)?;
    let rig = hava_pose::PoseRig::new(pivot, Some(&weights))?;
    let face: Vec<f32> = template.vertices.repeat(fps);
    let mut posed = Vec::with_capacity(face.len());
    let (pose, ()) = best_of(3, || {
        posed.clear();
        posed.extend_from_slice(&face);
        for (k, frame) in posed.chunks_exact_mut(n * 3).enumerate() {
            let yaw = 0.2 * (k as f64 * 0.1).sin();
            rig.apply_in_place(frame.as_chunks_mut::<3>().0, [0.05, yaw, 0.0])?;
        }
        Ok(())
    })?;

    let dir = tempfile::tempdir().map_err(|err| BenchError::Io {
        path: std::env::temp_dir(),
        what: "cannot make a temporary folder",
        err,
    })?;
    let (export, ()) = best_of(3, || {
        let shape = [fps, n, 3];
        let mut face_writer =
            hava_export::NpyStreamWriter::create(dir.path().join("face_motion.npy"), &shape)?;
        let mut vertices_writer =
            hava_export::NpyStreamWriter::create(dir.path().join("vertices.npy"), &shape)?;
        for (f, p) in face.chunks_exact(n * 3).zip(posed.chunks_exact(n * 3)) {
            face_writer.write_frame(f)?;
            vertices_writer.write_frame(p)?;
        }
        face_writer.finish()?;
        vertices_writer.finish()?;
        Ok(())
    })?;
    Ok((pose.as_secs_f64(), export.as_secs_f64()))
}

/// Timed runs of the fast path's one second, of which the best counts (the PyTorch twin's
/// `best_time` repeats 3 times too).
const FAST_PATH_REPEATS: usize = 3;

fn bench_mesh(
    opts: &BenchOptions,
    speech: &SpeechBench,
    label: &str,
    template: &Template,
) -> Result<MeshBench> {
    let cfg = ModelConfig::default();
    let (model, varmap) = reference_stage1(&cfg, template, 7)?;
    let engine = Stage1Engine::from_varmap(&cfg, &template.offsets, &template.indices, &varmap)?;
    let n = template.vertex_count();
    let fps = opts.fps.max(1);
    let frame_values = n * 3;

    // Reference: a few frames, checked against the fast path, time scaled to 1 s.
    let candle_frames = opts.candle_frames.max(1);
    let features = random_features(&cfg, candle_frames, 3);
    let t = Instant::now();
    let expected = reference_forward(&model, &cfg, template, &features)?;
    let candle_rtf = t.elapsed().as_secs_f64() * fps as f64 / candle_frames as f64;
    let mut ws = Workspace::new(opts.chunk_frames);
    let got = engine.forward(&mut ws, &features, Some(&template.vertices))?;
    let max_abs_diff_vs_candle = max_abs_diff(&got, &expected) as f64;

    // Fast path: one second, best of 3 after a warm-up second (as the PyTorch twin times
    // itself, so load on a shared machine biases neither side), then the scaling table.
    let one_second = random_features(&cfg, fps, 4);
    let mut out = vec![0f32; fps * frame_values];
    engine.forward_into(&mut ws, &one_second, Some(&template.vertices), &mut out)?;
    let (mut fast, mut timings) = (f64::INFINITY, ws.timings());
    for _ in 0..FAST_PATH_REPEATS {
        ws.reset_timings();
        let t = Instant::now();
        engine.forward_into(&mut ws, &one_second, Some(&template.vertices), &mut out)?;
        let elapsed = t.elapsed().as_secs_f64();
        if elapsed < fast {
            (fast, timings) = (elapsed, ws.timings());
        }
    }
    let gc_wall = timings.graph_conv_thread.as_secs_f64() / timings.threads.max(1) as f64;
    let graph_conv_gflops = engine.graph_conv_flops_per_frame() * fps as f64 / gc_wall / 1e9;

    let scaling = scaling_table(opts, &cfg, &engine, &mut ws, template)?;

    let torch = if opts.torch {
        run_torch_twin(opts, &cfg, template, &varmap, &one_second, &out)
    } else {
        Err("switched off".into())
    };

    let pipeline = pipeline_bench(opts, speech, &cfg, template, fast)?;
    Ok(MeshBench {
        label: label.to_string(),
        source: template.source.clone(),
        vertices: n,
        fast_rtf: fast,
        fast_fps: fps as f64 / fast,
        candle_rtf,
        max_abs_diff_vs_candle,
        graph_conv_gflops,
        graph_conv_time_share: gc_wall / fast,
        scaling,
        torch,
        pipeline,
    })
}

/// The fast path over each of `opts.seconds` of audio, chunk by chunk into one reused chunk
/// buffer as a consumer writing frames out would.
fn scaling_table(
    opts: &BenchOptions,
    cfg: &ModelConfig,
    engine: &Stage1Engine,
    ws: &mut Workspace,
    template: &Template,
) -> Result<Vec<ScalePoint>> {
    let fps = opts.fps.max(1);
    let frame_values = template.vertex_count() * 3;
    let chunk = opts.chunk_frames.max(1);
    let fl = engine.feature_len();
    let chunk_features = random_features(cfg, chunk, 9);
    let mut chunk_out = vec![0f32; chunk * frame_values];
    let mut scaling = Vec::with_capacity(opts.seconds.len());
    for &secs in &opts.seconds {
        let frames = (secs * fps as f64).round() as usize;
        let t = Instant::now();
        let mut done = 0;
        while done < frames {
            let len = chunk.min(frames - done);
            engine.forward_into(
                ws,
                &chunk_features[..len * fl],
                Some(&template.vertices),
                &mut chunk_out[..len * frame_values],
            )?;
            done += len;
        }
        let wall = t.elapsed();
        scaling.push(ScalePoint {
            audio_seconds: secs,
            wall,
            real_time_factor: wall.as_secs_f64() / secs,
            workspace_bytes: ws.allocated_bytes(),
            peak_rss_bytes: peak_rss_bytes(),
        });
    }
    Ok(scaling)
}

/// The rest of the pipeline around stage 1 (whose fast path took `fast` per second of
/// audio), per second of audio, and the sum.
fn pipeline_bench(
    opts: &BenchOptions,
    speech: &SpeechBench,
    cfg: &ModelConfig,
    template: &Template,
    fast: f64,
) -> Result<PipelineBench> {
    // The fast encoder: the one `hava animate` runs (hava_engine::whisper::open_from_config).
    let whisper_rtf = speech
        .whisper
        .as_ref()
        .ok()
        .map(|w| w.fast_real_time_factor);
    let (stage1_e2e, stage1_feature_dim) = match whisper_rtf {
        Some(_) => {
            let mut wcfg = cfg.clone();
            wcfg.features.backend = "whisper-base".into();
            wcfg.features.dim = WHISPER_DIM;
            (stage1_rtf(&wcfg, template, opts)?, WHISPER_DIM)
        }
        None => (fast, cfg.features.dim),
    };
    let (pose_rtf, export_rtf) = bench_pose_and_export(opts, template)?;
    let features_rtf = whisper_rtf.unwrap_or(0.0) + speech.log_mel_rtf;
    let end_to_end_rtf = features_rtf + stage1_e2e + speech.stage2.fast_rtf + pose_rtf + export_rtf;
    Ok(PipelineBench {
        features_rtf,
        stage1_rtf: stage1_e2e,
        stage1_feature_dim,
        stage2_rtf: speech.stage2.fast_rtf,
        pose_rtf,
        export_rtf,
        end_to_end_rtf,
        frames_per_second: opts.fps.max(1) as f64 / end_to_end_rtf,
        includes_whisper: whisper_rtf.is_some(),
    })
}

/// Writes weights, graph, input and the fast path's output into a temporary folder, runs
/// the twin script on it, and reads its JSON verdict. `Err` says why there is no result.
fn run_torch_twin(
    opts: &BenchOptions,
    cfg: &ModelConfig,
    template: &Template,
    varmap: &candle_nn::VarMap,
    features: &[f32],
    fast_out: &[f32],
) -> std::result::Result<TorchResult, String> {
    torch_available(&opts.python, &opts.torch_script)?;
    let dir = tempfile::tempdir().map_err(|e| format!("cannot make a temporary folder: {e}"))?;
    let weights = hava_model::checkpoint::varmap_tensors(varmap);
    write_twin_inputs(dir.path(), cfg, template, &weights, features, fast_out)
        .map_err(|e| format!("cannot write the twin's inputs: {e}"))?;
    let v = run_twin_script(&opts.python, &opts.torch_script, dir.path())?;
    let num = |k: &str| {
        v[k].as_f64()
            .ok_or_else(|| format!("{}: JSON lacks '{k}'", opts.torch_script.display()))
    };
    let seconds_per_frame = |s: f64| {
        s * opts.fps as f64 / (features.len() / (cfg.features.window * cfg.features.dim)) as f64
    };
    Ok(TorchResult {
        version: v["torch_version"].as_str().unwrap_or("?").to_string(),
        max_abs_diff: num("max_abs_diff")?,
        rtf_2_threads: seconds_per_frame(num("seconds_2_threads")?),
        rtf_best: seconds_per_frame(num("seconds_best")?),
        best_threads: num("best_threads")? as usize,
    })
}

fn mib(b: u64) -> f64 {
    b as f64 / (1024.0 * 1024.0)
}

impl fmt::Display for BenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "CPU: {} dispatch, {} threads; GEMM (gemm crate, {n}x{n}x{n} f32): {:.1} GFLOP/s",
            self.cpu_features,
            self.threads,
            self.gemm_gflops,
            n = self.gemm_size
        )?;
        let sp = &self.speech;
        writeln!(f, "\nSpeech (mesh-independent), per second of audio")?;
        match &sp.whisper {
            Ok(w) => writeln!(
                f,
                "  Whisper base encoder: fast path RTF {:.4} ({:.1} GFLOP/s), candle RTF {:.4} -> fast path is {:.1}x faster (max |diff| {:.2e}, states up to {:.1}); one 30 s window {:.2} s vs {:.2} s, animate uses {:.0} s of each; loading the weights {:.2} s vs {:.2} s",
                w.fast_real_time_factor,
                w.fast_gflops,
                w.real_time_factor,
                w.real_time_factor / w.fast_real_time_factor,
                w.max_abs_diff_vs_candle,
                w.max_abs_state,
                w.fast_window.as_secs_f64(),
                w.window.as_secs_f64(),
                w.used_seconds,
                w.load.as_secs_f64(),
                w.candle_load.as_secs_f64()
            )?,
            Err(why) => writeln!(f, "  Whisper base encoder: {why}")?,
        }
        match sp.whisper.as_ref().map(|w| &w.clip) {
            Ok(Ok(c)) => writeln!(
                f,
                "  a {:.0} s clip, shipped model's window ({} encoder frames): encoder {:.3} s, RTF {:.4}; with loading the weights RTF {:.4}",
                c.seconds,
                c.window_frames,
                c.encode.as_secs_f64(),
                c.rtf,
                c.rtf_with_load
            )?,
            Ok(Err(why)) => writeln!(
                f,
                "  a {CLIP_SECONDS:.0} s clip, shipped model's window: {why}"
            )?,
            Err(_) => {}
        }
        writeln!(f, "  log-mel (PsM input)   RTF {:.4}", sp.log_mel_rtf)?;
        let s2 = &sp.stage2;
        writeln!(
            f,
            "  stage 2 (PsM), {}-frame chunks: fast path RTF {:.4} ({:.1} GFLOP/s), candle RTF {:.4} -> fast path is {:.1}x faster (max |diff| {:.2e})",
            s2.chunk_frames,
            s2.fast_rtf,
            s2.gflops,
            s2.candle_rtf,
            s2.candle_rtf / s2.fast_rtf,
            s2.max_abs_diff_vs_candle
        )?;
        for m in &self.meshes {
            writeln!(
                f,
                "\n[{}] {} vertices ({}), {} fps, stage 1",
                m.label, m.vertices, m.source, self.fps
            )?;
            writeln!(
                f,
                "  fast path     RTF {:.4}  ({:.1} frames/s)",
                m.fast_rtf, m.fast_fps
            )?;
            writeln!(
                f,
                "  candle graph  RTF {:.4}  -> fast path is {:.1}x faster (max |diff| {:.2e})",
                m.candle_rtf,
                m.candle_rtf / m.fast_rtf,
                m.max_abs_diff_vs_candle
            )?;
            writeln!(
                f,
                "  GraphConv layers: {:.1} GFLOP/s = {:.0}% of the GEMM rate; {:.0}% of stage-1 time",
                m.graph_conv_gflops,
                100.0 * m.graph_conv_gflops / self.gemm_gflops,
                100.0 * m.graph_conv_time_share
            )?;
            match &m.torch {
                Ok(t) => writeln!(
                    f,
                    "  PyTorch {} eager: RTF {:.4} (2 threads), {:.4} (best: {} threads) -> fast path is {:.1}x / {:.1}x faster (max |diff| {:.2e})",
                    t.version,
                    t.rtf_2_threads,
                    t.rtf_best,
                    t.best_threads,
                    t.rtf_2_threads / m.fast_rtf,
                    t.rtf_best / m.fast_rtf,
                    t.max_abs_diff
                )?,
                Err(why) => writeln!(f, "  PyTorch twin: {why}")?,
            }
            for s in &m.scaling {
                writeln!(
                    f,
                    "  {:>5.0} s audio: {:>8.3} s (RTF {:.4}), engine buffers {:.1} MiB, process peak {}",
                    s.audio_seconds,
                    s.wall.as_secs_f64(),
                    s.real_time_factor,
                    mib(s.workspace_bytes as u64),
                    s.peak_rss_bytes
                        .map_or("?".to_string(), |b| format!("{:.0} MiB", mib(b)))
                )?;
            }
            let p = &m.pipeline;
            writeln!(
                f,
                "  pipeline per second of audio (RTF, share of the total):"
            )?;
            let share = |x: f64| 100.0 * x / p.end_to_end_rtf;
            let features_note = if p.includes_whisper {
                "Whisper encoder fast path + log-mel"
            } else {
                "log-mel only: Whisper skipped"
            };
            let rows = [
                ("speech features", p.features_rtf, features_note.to_string()),
                (
                    "stage 1",
                    p.stage1_rtf,
                    format!("fast path, {}-d input", p.stage1_feature_dim),
                ),
                ("stage 2", p.stage2_rtf, "fast path".to_string()),
                ("pose", p.pose_rtf, "PoseRig, height falloff".to_string()),
                ("export", p.export_rtf, "2 NPY stream writers".to_string()),
            ];
            for (name, rtf, note) in rows {
                writeln!(f, "    {name:<16} {rtf:.4}  {:>4.1}%  ({note})", share(rtf))?;
            }
            writeln!(
                f,
                "    {:<16} {:.4}  ({:.1} frames/s){}",
                "end to end",
                p.end_to_end_rtf,
                p.frames_per_second,
                if p.includes_whisper {
                    ""
                } else {
                    "; without the Whisper encoder (run hava setup)"
                }
            )?;
        }
        Ok(())
    }
}
