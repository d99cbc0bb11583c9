//! The evaluator behind `hava eval`: every sequence of a dataset split through a model (a
//! checkpoint, or a baseline), compared with the ground truth by the metrics of
//! [`crate::metrics`], streamed in chunks of frames.
//!
//! Per sequence, for a checkpoint: 16 kHz audio (plus seeded white noise at an SNR when
//! asked) -> the checkpoint's speech-feature backend (hava-features) -> linear interpolation
//! to the mesh frame rate and centred windows -> stage 1 on hava-model's generic candle path
//! -> predicted vertices against the dataset's. When the checkpoint holds PsM weights, stage
//! 2 runs on the log-mel of the same audio and its track is compared with the dataset's pose
//! track (both relative to their first frame) where one exists. Noise, when asked, is
//! added once per sequence (seeded by the run's seed and the sequence key, see
//! [`noise_seed`]) and reaches both stages; a precomputed feature backend cannot honour it
//! and the run fails with a message saying so. The features of a noisy clip are computed once
//! per run and shared by every checkpoint whose backend and settings are the same.
//!
//! Baselines go through the same loop: the static template (every frame is the subject's
//! template) and the mean training offset (the template plus the mean over the training
//! split's frames of `gt - template`).

use std::path::Path;

use candle_core::{Device, Tensor};
use hava_audio::FrameMatrix;
use hava_audio::align::WindowPlacement;
use hava_audio::noise::{NoiseScaling, add_white_noise};
use hava_data::{Dataset, SplitSpec};
use hava_features::SpeechFeatures;
use hava_features::backends::LogMel;
use hava_mesh::Mesh;
use hava_model::{Checkpoint, Expected, Psm, Stage1};
use hava_pose::PoseTrack;
use serde::Deserialize;

use crate::articulation::{Articulation, ArticulationAccumulator, Landmarks};
use crate::error::{EvalError, Result};
use crate::metrics::{
    MeshMetricsAccumulator, MetricRegions, PoseMetricsAccumulator, SequenceMeshMetrics,
};
use crate::options::{EvalOptions, ModelChoice};
use crate::regions::{DEFAULT_FACE_VERTICES, default_face_mesh, metric_regions};
use crate::results::{
    Artefacts, EvalReport, LandmarkSummary, ModelResult, NoiseSetting, REPORT_FORMAT,
    RegionSummary, SequenceResult,
};
use hava_progress::Progress;

/// Evaluates every model of `options` on the split and, if `options.out` is set, writes
/// `results.json`, `results.csv`, `results.md`, heatmaps and pose curves there.
pub fn run(options: &EvalOptions, progress: &dyn Progress) -> Result<EvalReport> {
    if options.models.is_empty() {
        return Err(EvalError::Options("no model to evaluate".into()));
    }
    if options.frame_chunk == 0 {
        return Err(EvalError::Options("frame chunk must be at least 1".into()));
    }
    if let Some(snr) = options.noise_snr_db
        && !snr.is_finite()
    {
        return Err(EvalError::Options(format!(
            "noise SNR must be finite, got {snr} dB"
        )));
    }
    let dataset = Dataset::open_with(&options.data, &options.open)?;
    let spec = match &options.split_file {
        Some(path) => SplitSpec::from_file(path)?,
        None => SplitSpec::vocaset_standard(),
    };
    let seqs = dataset.split(&spec, &options.split)?;
    if seqs.is_empty() {
        return Err(EvalError::Options(format!(
            "{}: split {:?} selects no sequence",
            options.data.display(),
            options.split
        )));
    }
    let vertices = common_vertex_count(&dataset, &seqs)?;
    let regions = metric_regions(options.regions.as_deref(), vertices)?;
    let faces = faces_for(options, &dataset, vertices)?;
    let landmarks = articulation_landmarks(options, &dataset, &seqs, vertices)?;

    let mut results = Vec::new();
    let mut artefacts = Vec::new();
    let noisy = NoisyFeatures::default();
    for model in &options.models {
        let (result, art) = evaluate_model(
            options,
            &dataset,
            &spec,
            &seqs,
            vertices,
            &regions,
            landmarks.as_ref().map(|(l, _)| *l),
            faces.as_deref(),
            model,
            &noisy,
            progress,
        )?;
        results.push(result);
        artefacts.push(art);
    }
    let mut report = EvalReport {
        format: REPORT_FORMAT.into(),
        dataset: options.data.display().to_string(),
        layout: dataset.layout().name().into(),
        split: options.split.clone(),
        fps: dataset.fps(),
        mm_per_unit: dataset.mm_per_unit(),
        vertices,
        sequences: seqs
            .iter()
            .map(|&s| dataset.info(s).map(|i| i.key()))
            .collect::<std::result::Result<_, _>>()?,
        frames: results.first().map_or(0, |r| r.mesh.frames),
        noise: options.noise_snr_db.map(|snr_db| NoiseSetting {
            snr_db,
            seed: options.noise_seed,
        }),
        regions: RegionSummary {
            source: regions.source.clone(),
            lips: regions.lips.len(),
            eyes: regions.eyes.len(),
            upper_face: regions.upper_face.len(),
        },
        landmarks: landmarks.map(|(vertices, source)| LandmarkSummary { source, vertices }),
        results,
    };
    if let Some(out) = &options.out {
        let mesh = faces
            .as_ref()
            .map(|f| heatmap_mesh(&dataset, &seqs, f))
            .transpose()?;
        crate::report::write_outputs(&mut report, &artefacts, mesh.as_ref(), options, out)?;
    }
    Ok(report)
}

fn common_vertex_count(dataset: &Dataset, seqs: &[usize]) -> Result<usize> {
    let mut count = None;
    for &s in seqs {
        let info = dataset.info(s)?;
        match count {
            None => count = Some(info.vertices),
            Some(n) if n != info.vertices => {
                return Err(EvalError::Input(format!(
                    "{}: {} has {} vertices per frame, other sequences {n}",
                    dataset.root().display(),
                    info.key(),
                    info.vertices
                )));
            }
            Some(_) => {}
        }
    }
    count.ok_or_else(|| EvalError::Input("no sequences".into()))
}

/// The faces of the evaluated topology, if any source has them.
fn faces_for(
    options: &EvalOptions,
    dataset: &Dataset,
    vertices: usize,
) -> Result<Option<Vec<[u32; 3]>>> {
    if let Some(path) = &options.topology {
        let mesh = Mesh::load(path)?;
        if mesh.vertices.len() != vertices {
            return Err(EvalError::format(
                path,
                format!(
                    "topology mesh has {} vertices, the dataset's meshes {vertices}",
                    mesh.vertices.len()
                ),
            ));
        }
        return Ok(Some(mesh.faces));
    }
    if let Some(faces) = dataset.faces() {
        return Ok(Some(faces.to_vec()));
    }
    if vertices == DEFAULT_FACE_VERTICES {
        return Ok(Some(default_face_mesh()?.faces));
    }
    Ok(None)
}

/// The articulation landmarks: the rig's (`options.rig`, else the default face's for its
/// topology), resolved on the first evaluated subject's template; `None` when no rig
/// applies. With the source for reports.
fn articulation_landmarks(
    options: &EvalOptions,
    dataset: &Dataset,
    seqs: &[usize],
    vertices: usize,
) -> Result<Option<(Landmarks, String)>> {
    let Some(rig) = hava_rig::Rig::load_or_default(options.rig.as_deref(), vertices)? else {
        return Ok(None);
    };
    let info = dataset.info(seqs[0])?;
    let template = subject_template(dataset, &info.subject, &info.key())?;
    let resolved = rig.resolve_with_regions(template, options.regions.as_deref())?;
    let source = rig.path.display().to_string();
    Ok(Some((Landmarks::from_rig(&resolved, &source)?, source)))
}

/// The first evaluated subject's template with the faces: where heatmaps are drawn.
fn heatmap_mesh(dataset: &Dataset, seqs: &[usize], faces: &[[u32; 3]]) -> Result<Mesh> {
    let info = dataset.info(seqs[0])?;
    let template = subject_template(dataset, &info.subject, &info.key())?;
    Ok(Mesh::new(template.to_vec(), faces.to_vec())?)
}

fn subject_template<'a>(dataset: &'a Dataset, subject: &str, key: &str) -> Result<&'a [[f32; 3]]> {
    dataset.template(subject).ok_or_else(|| {
        EvalError::Input(format!(
            "{}: {key}: no template for subject {subject}",
            dataset.root().display()
        ))
    })
}

/// Features of noisy audio, shared by the models of one run: every checkpoint with the same
/// feature backend and settings would otherwise re-run the (Whisper) encoder on the same
/// noisy clip. Keyed by the backend's identity and the sequence key; holds the test
/// split's features for the run's duration (noiseless runs read them from disk instead).
#[derive(Default)]
struct NoisyFeatures(std::cell::RefCell<std::collections::HashMap<(String, String), FrameMatrix>>);

/// What makes two backends' features the same: name, width, rate and settings.
fn backend_identity(backend: &dyn SpeechFeatures) -> String {
    serde_json::json!([
        backend.backend(),
        backend.dim(),
        backend.fps(),
        backend.settings()
    ])
    .to_string()
}

/// How the predicted meshes of a model are produced.
enum Predictor {
    Template,
    /// Per-vertex offset added to the template (`N x 3` values).
    Offset(Vec<f32>),
    Network(Box<Network>),
}

struct Network {
    stage1: Stage1,
    psm: Option<Psm>,
    mel: Option<LogMel>,
    features: Box<dyn SpeechFeatures>,
    placement: WindowPlacement,
    device: Device,
}

#[allow(clippy::too_many_arguments)]
fn evaluate_model(
    options: &EvalOptions,
    dataset: &Dataset,
    spec: &SplitSpec,
    seqs: &[usize],
    vertices: usize,
    regions: &MetricRegions,
    landmarks: Option<Landmarks>,
    faces: Option<&[[u32; 3]]>,
    model: &ModelChoice,
    noisy: &NoisyFeatures,
    progress: &dyn Progress,
) -> Result<(ModelResult, Artefacts)> {
    let label = model.label();
    let mut notes = Vec::new();
    let mut result_meta = (None, None, None);
    let predictor = match model {
        ModelChoice::StaticTemplate => Predictor::Template,
        ModelChoice::MeanOffset => {
            Predictor::Offset(mean_training_offset(options, dataset, spec, vertices)?)
        }
        ModelChoice::Checkpoint(path) => {
            let network = load_network(options, path, vertices, faces, &mut notes)?;
            result_meta = (
                Some(path.display().to_string()),
                Some(network.stage1.config().variant.name().to_string()),
                Some(network.features.backend().to_string()),
            );
            Predictor::Network(Box::new(network))
        }
    };
    if options.noise_snr_db.is_some() && !matches!(predictor, Predictor::Network(_)) {
        notes.push("baseline: audio (and so the noise) is not used".into());
    }

    progress.phase(&label);
    let mut mesh_acc = MeshMetricsAccumulator::new(regions, vertices, dataset.mm_per_unit())?;
    let mut articulation_acc = landmarks
        .map(|l| ArticulationAccumulator::new(l, vertices, dataset.mm_per_unit()))
        .transpose()?;
    let mut pose_acc = PoseMetricsAccumulator::new();
    let mut truth_acc = PoseMetricsAccumulator::new();
    let mut sequences = Vec::with_capacity(seqs.len());
    let mut pose_tracks = Vec::new();
    for &seq in seqs {
        let info = dataset.info(seq)?.clone();
        let key = info.key();
        let template = subject_template(dataset, &info.subject, &key)?;
        let mut audio_cache: Option<Vec<f32>> = None;
        let (mesh, articulation) = run_stage1(
            options,
            dataset,
            seq,
            &key,
            template,
            &predictor,
            &mut audio_cache,
            noisy,
            &mut mesh_acc,
            articulation_acc.as_mut(),
        )?;
        let mut pose = None;
        if let Predictor::Network(net) = &predictor
            && let (Some(psm), Some(mel), true) = (&net.psm, &net.mel, options.pose)
        {
            let samples = sequence_audio(options, dataset, seq, &key, &mut audio_cache)?;
            let predicted = run_stage2(
                psm,
                mel,
                samples,
                info.fps,
                info.frames,
                options.frame_chunk,
                &net.device,
            )
            .map_err(|e| context(e, &key))?;
            let truth = dataset.pose(seq)?.map(|t| t.relative_to_first());
            if let Some(t) = &truth {
                truth_acc.add_sequence(&key, t, None)?;
            }
            pose = Some(pose_acc.add_sequence(&key, &predicted, truth.as_ref())?);
            if pose_tracks.len() < options.pose_plots {
                pose_tracks.push((key.clone(), predicted, truth));
            }
        }
        sequences.push(SequenceResult {
            mesh,
            pose,
            articulation,
        });
        progress.step(sequences.len() as u64, seqs.len() as u64, &key);
    }
    if let Predictor::Network(net) = &predictor
        && net.psm.is_some()
        && truth_acc.finish().is_none()
    {
        notes.push(
            "the dataset has no pose tracks for these sequences: pose error not measured".into(),
        );
    }
    let result = ModelResult {
        model: label,
        kind: model.kind().into(),
        checkpoint: result_meta.0,
        variant: result_meta.1,
        feature_backend: result_meta.2,
        mesh: mesh_acc.finish()?,
        articulation: articulation_acc
            .as_ref()
            .and_then(ArticulationAccumulator::finish),
        pose: pose_acc.finish(),
        ground_truth_pose: truth_acc.finish(),
        sequences,
        heatmap: None,
        pose_plots: Vec::new(),
        notes,
    };
    Ok((
        result,
        Artefacts {
            per_vertex_mm: mesh_acc.per_vertex_mean_error_mm(),
            pose_tracks,
        },
    ))
}

fn context(e: EvalError, key: &str) -> EvalError {
    match e {
        EvalError::Input(m) => EvalError::Input(format!("{key}: {m}")),
        other => other,
    }
}

/// Loads the checkpoint for meshes of `vertices` vertices with `faces`, its feature backend
/// and, when it holds PsM weights, stage 2.
fn load_network(
    options: &EvalOptions,
    path: &Path,
    vertices: usize,
    faces: Option<&[[u32; 3]]>,
    notes: &mut Vec<String>,
) -> Result<Network> {
    let faces = faces.ok_or_else(|| {
        EvalError::Options(format!(
            "{}: stage 1 needs the mesh's faces for its graph; the dataset stores none: pass the template mesh as the topology (e.g. FLAME's template PLY)",
            path.display()
        ))
    })?;
    let device = Device::Cpu;
    let expected = Expected {
        vertex_count: Some(vertices),
        topology_hash: Some(hava_mesh::topology::topology_hash(vertices, faces)),
        ..Expected::default()
    };
    let checkpoint = Checkpoint::load(path, &expected, &device)?;
    let csr = hava_mesh::Csr::from_faces(vertices, faces)?;
    let stage1 = checkpoint.stage1(&csr.offsets, &csr.indices)?;
    let cfg = &checkpoint.meta.config;
    let has_psm = checkpoint.has_psm();
    let (psm, mel) = if has_psm && options.pose {
        let mel = LogMel::pose_input(cfg.psm.mels).map_err(|e| EvalError::Features {
            backend: "log-mel (stage 2 input)".into(),
            message: e.to_string(),
        })?;
        (Some(checkpoint.psm()?), Some(mel))
    } else {
        if !has_psm {
            notes.push("the checkpoint holds no PsM weights: stage 2 not evaluated".into());
        }
        (None, None)
    };
    let features = stage1_features(options, cfg)?;
    Ok(Network {
        stage1,
        psm,
        mel,
        features,
        placement: cfg.features.placement(),
        device,
    })
}

/// The checkpoint's speech-feature backend, opened for the dataset as training opens it.
fn stage1_features(
    options: &EvalOptions,
    cfg: &hava_model::ModelConfig,
) -> Result<Box<dyn SpeechFeatures>> {
    hava_features::open_for_dataset(
        &cfg.features,
        &options.data,
        options.feature_cache_dir.as_deref(),
    )
    .map_err(|e| EvalError::Features {
        backend: cfg.features.backend.clone(),
        message: e.to_string(),
    })
}

/// A sequence's 16 kHz audio, with the run's noise added; computed once per sequence.
fn sequence_audio<'a>(
    options: &EvalOptions,
    dataset: &Dataset,
    seq: usize,
    key: &str,
    cache: &'a mut Option<Vec<f32>>,
) -> Result<&'a [f32]> {
    if cache.is_none() {
        let samples = dataset.audio_16k(seq)?.samples;
        let samples = match options.noise_snr_db {
            Some(snr) => add_white_noise(
                &samples,
                snr,
                noise_seed(options.noise_seed, key),
                NoiseScaling::Expected,
            )
            .map_err(|e| EvalError::Input(format!("{key}: cannot add noise: {e}")))?,
            None => samples,
        };
        *cache = Some(samples);
    }
    Ok(cache.as_deref().unwrap_or_default())
}

/// The noise seed of one sequence: the run's seed mixed with the key (FNV-1a), so every
/// sentence gets its own noise and a run is reproducible.
pub fn noise_seed(seed: u64, key: &str) -> u64 {
    key.bytes().fold(0xcbf2_9ce4_8422_2325u64 ^ seed, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Stage-1 features of one sequence: one window per mesh frame.
fn sequence_windows(
    options: &EvalOptions,
    dataset: &Dataset,
    seq: usize,
    key: &str,
    net: &Network,
    audio_cache: &mut Option<Vec<f32>>,
    noisy: &NoisyFeatures,
) -> Result<hava_features::FeatureWindows> {
    let info = dataset.info(seq)?;
    let backend = net.features.as_ref();
    let features_error = |message: String| EvalError::Features {
        backend: backend.backend().to_string(),
        message: format!("{key}: {message}"),
    };
    let features: FrameMatrix = if options.noise_snr_db.is_some() {
        let id = (backend_identity(backend), key.to_string());
        let known = noisy.0.borrow().get(&id).cloned();
        match known {
            Some(m) => m,
            None => {
                let samples = sequence_audio(options, dataset, seq, key, audio_cache)?;
                let m = backend.extract(samples).map_err(|e| {
                    features_error(format!(
                        "noisy audio needs a backend that computes features from audio: {e}"
                    ))
                })?;
                noisy.0.borrow_mut().insert(id, m.clone());
                m
            }
        }
    } else {
        let mut load = || -> hava_features::Result<Vec<f32>> {
            dataset
                .audio_16k(seq)
                .map(|a| a.samples)
                .map_err(|e| hava_features::Error::Input(e.to_string()))
        };
        backend
            .sequence(key, &mut load)
            .map_err(|e| features_error(e.to_string()))?
    };
    hava_features::mesh_windows(
        &features,
        backend.fps(),
        info.fps,
        Some(info.frames),
        net.placement,
    )
    .map_err(|e| features_error(e.to_string()))
}

#[allow(clippy::too_many_arguments)]
fn run_stage1(
    options: &EvalOptions,
    dataset: &Dataset,
    seq: usize,
    key: &str,
    template: &[[f32; 3]],
    predictor: &Predictor,
    audio_cache: &mut Option<Vec<f32>>,
    noisy: &NoisyFeatures,
    acc: &mut MeshMetricsAccumulator,
    mut articulation: Option<&mut ArticulationAccumulator>,
) -> Result<(SequenceMeshMetrics, Option<Articulation>)> {
    let info = dataset.info(seq)?;
    let n = info.vertices;
    let flat_template: Vec<f32> = template.iter().flatten().copied().collect();
    let windows = match predictor {
        Predictor::Network(net) => Some(sequence_windows(
            options,
            dataset,
            seq,
            key,
            net,
            audio_cache,
            noisy,
        )?),
        _ => None,
    };
    let template_tensor = match predictor {
        Predictor::Network(net) => Some(Tensor::from_slice(&flat_template, (n, 3), &net.device)?),
        _ => None,
    };
    acc.begin_sequence(key, template)?;
    if let Some(a) = articulation.as_deref_mut() {
        a.begin_sequence(template).map_err(|e| context(e, key))?;
        if let Some(classes) = phoneme_classes(dataset, key, info.frames, info.fps)? {
            a.set_frame_classes(classes);
        }
    }
    let chunk = options.frame_chunk;
    let mut truth = Vec::new();
    let mut predicted = Vec::new();
    let mut start = 0;
    while start < info.frames {
        let end = (start + chunk).min(info.frames);
        let len = end - start;
        truth.resize(len * n * 3, 0.0);
        dataset.read_frames(seq, start..end, &mut truth)?;
        predicted.clear();
        match predictor {
            Predictor::Template => {
                for _ in 0..len {
                    predicted.extend_from_slice(&flat_template);
                }
            }
            Predictor::Offset(offset) => {
                for _ in 0..len {
                    predicted.extend(flat_template.iter().zip(offset).map(|(t, o)| t + o));
                }
            }
            Predictor::Network(net) => {
                let windows = windows
                    .as_ref()
                    .ok_or_else(|| EvalError::Input("no windows".into()))?;
                let template_tensor = template_tensor
                    .as_ref()
                    .ok_or_else(|| EvalError::Input("no template tensor".into()))?;
                let batch = windows.batch_tensor(start..end, &net.device).map_err(|e| {
                    EvalError::Features {
                        backend: net.features.backend().to_string(),
                        message: format!("{key}: {e}"),
                    }
                })?;
                let out = net.stage1.forward(&batch, template_tensor)?;
                predicted.extend(out.flatten_all()?.to_vec1::<f32>()?);
            }
        }
        acc.add_frames(&truth, &predicted)?;
        if let Some(a) = articulation.as_deref_mut() {
            a.add_frames(&truth, &predicted)?;
        }
        start = end;
    }
    let mesh = acc.end_sequence()?;
    let articulation = articulation.map(|a| a.end_sequence()).transpose()?;
    Ok((mesh, articulation))
}

/// The phoneme class of every frame of a synthetic corpus's sequence, from
/// `DATA/phonemes/KEY.json` (hava-synth writes it); `None` for datasets without one. A
/// frame takes the class of the phoneme its time falls in (`silence` outside them).
fn phoneme_classes(
    dataset: &Dataset,
    key: &str,
    frames: usize,
    fps: f64,
) -> Result<Option<Vec<String>>> {
    #[derive(Deserialize)]
    struct Phoneme {
        start_s: f64,
        end_s: f64,
        class: String,
    }
    #[derive(Deserialize)]
    struct Timings {
        phonemes: Vec<Phoneme>,
    }
    let path = dataset.root().join("phonemes").join(format!("{key}.json"));
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(None);
    };
    let timings: Timings = serde_json::from_str(&text)
        .map_err(|e| EvalError::format(&path, format!("not a phoneme timing file: {e}")))?;
    let mut next = 0;
    let classes = (0..frames)
        .map(|i| {
            let t = i as f64 / fps;
            while next < timings.phonemes.len() && timings.phonemes[next].end_s <= t {
                next += 1;
            }
            match timings.phonemes.get(next) {
                Some(p) if p.start_s <= t => p.class.clone(),
                _ => "silence".to_string(),
            }
        })
        .collect();
    Ok(Some(classes))
}

/// PsM's track for one sequence: log-mel of the (noisy) audio, interpolated to the mesh
/// frame rate (as training aligns it), through PsM in chunks that carry its state.
fn run_stage2(
    psm: &Psm,
    mel: &LogMel,
    samples: &[f32],
    fps: f64,
    frames: usize,
    chunk: usize,
    device: &Device,
) -> Result<PoseTrack> {
    let features_error = |e: String| EvalError::Features {
        backend: "log-mel (stage 2 input)".into(),
        message: e,
    };
    let mels = mel
        .extract(samples)
        .map_err(|e| features_error(e.to_string()))?;
    let rows = hava_audio::align::interpolate_features(&mels, mel.fps(), fps, Some(frames))?;
    let dim = rows.dim();
    let mut state = psm.zero_state(1)?;
    let mut rotvecs = Vec::with_capacity(frames);
    let mut start = 0;
    while start < frames {
        let end = (start + chunk.max(1)).min(frames);
        let input = Tensor::from_slice(
            &rows.as_slice()[start * dim..end * dim],
            (1, end - start, dim),
            device,
        )?;
        let out = psm.forward_chunk(&input, &mut state)?;
        for r in out.squeeze(0)?.to_vec2::<f32>()? {
            rotvecs.push([r[0], r[1], r[2]]);
        }
        start = end;
    }
    PoseTrack::new(rotvecs.iter().map(|r| r.map(f64::from)).collect(), fps)
        .map_err(|e| EvalError::pose("stage 2 output", e))
}

/// The mean over the training split's frames of `gt - template` (each frame minus its
/// subject's template), `N x 3` values.
fn mean_training_offset(
    options: &EvalOptions,
    dataset: &Dataset,
    spec: &SplitSpec,
    vertices: usize,
) -> Result<Vec<f32>> {
    let train = dataset.split(spec, &options.train_split)?;
    let mut sum = vec![0.0f64; vertices * 3];
    let mut frames = 0usize;
    let mut buffer = Vec::new();
    for &seq in &train {
        let info = dataset.info(seq)?;
        if info.vertices != vertices {
            return Err(EvalError::Input(format!(
                "{}: training sequence {} has {} vertices, the evaluated ones {vertices}",
                dataset.root().display(),
                info.key(),
                info.vertices
            )));
        }
        let template: Vec<f32> = subject_template(dataset, &info.subject, &info.key())?
            .iter()
            .flatten()
            .copied()
            .collect();
        let mut start = 0;
        while start < info.frames {
            let end = (start + options.frame_chunk).min(info.frames);
            buffer.resize((end - start) * vertices * 3, 0.0);
            dataset.read_frames(seq, start..end, &mut buffer)?;
            for frame in buffer.chunks_exact(vertices * 3) {
                for ((s, v), t) in sum.iter_mut().zip(frame).zip(&template) {
                    *s += f64::from(*v) - f64::from(*t);
                }
            }
            start = end;
        }
        frames += info.frames;
    }
    if frames == 0 {
        return Err(EvalError::Options(format!(
            "{}: the mean-offset baseline needs training frames, but split {:?} selects none",
            options.data.display(),
            options.train_split
        )));
    }
    Ok(sum.iter().map(|s| (s / frames as f64) as f32).collect())
}
