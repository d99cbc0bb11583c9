//! End to end: a tiny FaceFormer-layout dataset on the default face (written here), a tiny
//! random-weight checkpoint (saved through hava-model's checkpoint API), the evaluator with
//! both baselines, its files, the noise option and the paper tables.

use std::path::Path;

use candle_nn::VarMap;
use hava_eval::regions::{DEFAULT_FACE_VERTICES, default_face_mesh, metric_regions};
use hava_eval::{EvalOptions, EvalReport, MetricRegions, ModelChoice};
use hava_io::{ArrayData, NpyArray, PyValue};
use hava_model::checkpoint::{save, varmap_tensors};
use hava_model::init::seeded_var_builder;
use hava_model::{CheckpointMeta, Device, ModelConfig, Psm, Stage1};

const TEST_SUBJECT: &str = "FaceTalk_170809_00138_TA";
const TRAIN_SUBJECT: &str = "FaceTalk_170728_03272_TA";
const FPS: f64 = 60.0;
const SAMPLE_RATE: u32 = hava_audio::SPEECH_SAMPLE_RATE;

/// (subject, sentence, frames) of the dataset: two test sentences, two training ones.
const SEQUENCES: [(&str, &str, usize); 4] = [
    (TEST_SUBJECT, "sentence21", 14),
    (TEST_SUBJECT, "sentence22", 9),
    (TRAIN_SUBJECT, "sentence01", 10),
    (TRAIN_SUBJECT, "sentence02", 6),
];

fn template(subject: &str) -> Vec<[f32; 3]> {
    let scale = if subject == TEST_SUBJECT { 1.0 } else { 1.05 };
    default_face_mesh()
        .unwrap()
        .vertices
        .iter()
        .map(|v| v.map(|c| c * scale))
        .collect()
}

/// Ground-truth frames: the template with a per-vertex, per-frame wobble (metres).
fn frames(subject: &str, sentence: &str, count: usize) -> Vec<f32> {
    let t = template(subject);
    let phase = sentence.bytes().map(f32::from).sum::<f32>() * 0.01 + subject.len() as f32 * 0.1;
    let mut out = Vec::with_capacity(count * t.len() * 3);
    for f in 0..count {
        for (v, p) in t.iter().enumerate() {
            for (c, coordinate) in p.iter().enumerate() {
                let w = (0.37 * f as f32 + 0.11 * v as f32 + c as f32 + phase).sin();
                out.push(coordinate + 0.002 * w + 0.0005 * c as f32);
            }
        }
    }
    out
}

fn write_wav(path: &Path, frames: usize, seed: f32) {
    let samples = (frames as f64 / FPS * f64::from(SAMPLE_RATE)) as usize;
    let pcm: Vec<i16> = (0..samples)
        .map(|i| {
            let t = i as f32 / SAMPLE_RATE as f32;
            let s = 0.3 * (2.0 * std::f32::consts::PI * (180.0 + 40.0 * seed) * t).sin()
                + 0.1 * (2.0 * std::f32::consts::PI * 1250.0 * t).sin() * (7.0 * t).cos();
            (s * 20000.0) as i16
        })
        .collect();
    hava_testkit::write_wav_i16(path, &pcm, SAMPLE_RATE);
}

fn write_dataset(dir: &Path, with_poses: bool) {
    for sub in ["wav", "vertices_npy", "poses_npy"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
    }
    let templates = hava_io::pickle_writer::str_dict([TEST_SUBJECT, TRAIN_SUBJECT].map(|s| {
        let values: Vec<f32> = template(s).iter().flatten().copied().collect();
        let array = NpyArray::new(
            vec![DEFAULT_FACE_VERTICES, 3],
            ArrayData::Float32(values),
            false,
        )
        .unwrap();
        (s, PyValue::Array(array))
    }));
    hava_io::pickle_writer::write(dir.join("templates.pkl"), &templates).unwrap();
    for (i, (subject, sentence, count)) in SEQUENCES.iter().enumerate() {
        let key = format!("{subject}_{sentence}");
        let values = frames(subject, sentence, *count);
        hava_io::npy::write_f32(
            dir.join("vertices_npy").join(format!("{key}.npy")),
            &[*count, DEFAULT_FACE_VERTICES * 3],
            &values,
        )
        .unwrap();
        write_wav(
            &dir.join("wav").join(format!("{key}.wav")),
            *count,
            i as f32,
        );
        if with_poses {
            let pose: Vec<f64> = (0..count * 3)
                .map(|k| 0.02 * ((k as f64) * 0.3).sin())
                .collect();
            hava_io::npy::write_f64(
                dir.join("poses_npy").join(format!("{key}.npy")),
                &[*count, 3],
                &pose,
            )
            .unwrap();
        }
    }
}

const TINY_CONFIG: &str = r#"
variant = "lg-gcn"
[features]
backend = "log-mel"
dim = 8
window = 16
[features.settings]
n_mels = 8
[alm]
conv_layers = 5
conv_channels = 4
kernel = 4
stride = 1
hidden = 8
linear_layers = 4
c_local = 2
[agm]
conv_filters = [4, 4, 6, 6]
kernel = 3
stride = 2
hidden = 7
out = 5
[mlm]
frequencies = 4
[fsm]
layers = 2
hidden = 6
leaky_slope = 0.2
[psm]
mels = 6
conv_layers = 3
conv_channels = 4
kernel = 3
lstm_layers = 2
lstm_hidden = 5
"#;

fn write_checkpoint(path: &Path) {
    write_checkpoint_with(path, TINY_CONFIG);
}

fn write_checkpoint_with(path: &Path, config: &str) {
    let cfg = ModelConfig::from_toml_str(config, "test config").unwrap();
    let mesh = default_face_mesh().unwrap();
    let csr = mesh.neighbours().unwrap();
    let varmap = VarMap::new();
    let vb = seeded_var_builder(&varmap, 7, &Device::Cpu);
    Stage1::new(&cfg, &csr.offsets, &csr.indices, vb.clone()).unwrap();
    Psm::new(&cfg, vb.pp("psm")).unwrap();
    randomise(&varmap);
    let meta = CheckpointMeta {
        config: cfg,
        vertex_count: DEFAULT_FACE_VERTICES,
        topology_hash: mesh.topology_hash(),
        provenance: serde_json::json!({"command": "hava-eval test"}),
    };
    save(path, &meta, &varmap_tensors(&varmap)).unwrap();
}

/// Replaces every weight with seeded values in [-0.5, 0.5): a fresh model's output layers
/// start at zero, which would make it predict the template exactly.
fn randomise(varmap: &VarMap) {
    let data = varmap.data().lock().unwrap();
    let mut names: Vec<_> = data.keys().cloned().collect();
    names.sort();
    let mut state = 0x2545_f491_4f6c_dd1du64;
    for name in names {
        let var = &data[&name];
        let values: Vec<f32> = (0..var.elem_count())
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5
            })
            .collect();
        var.set(&candle_core::Tensor::from_vec(values, var.shape(), var.device()).unwrap())
            .unwrap();
    }
}

/// Straightforward metrics of `pred` against the truth, written out loop by loop.
fn naive(truth: &[f32], pred: &dyn Fn(usize) -> f32, regions: &MetricRegions) -> [f64; 4] {
    let n = DEFAULT_FACE_VERTICES;
    let frames = truth.len() / (n * 3);
    let err = |f: usize, v: usize| {
        (0..3)
            .map(|c| {
                let i = (f * n + v) * 3 + c;
                (f64::from(truth[i]) - f64::from(pred(i))).powi(2)
            })
            .sum::<f64>()
    };
    let (mut vl, mut ve, mut lve, mut mve) = (0.0, 0.0, 0.0, 0.0);
    for f in 0..frames {
        let lip_sq = regions
            .lips
            .iter()
            .map(|&v| err(f, v as usize))
            .fold(0.0, f64::max);
        vl += lip_sq.sqrt();
        lve += lip_sq;
        ve += regions
            .eyes
            .iter()
            .map(|&v| err(f, v as usize).sqrt())
            .fold(0.0, f64::max);
        mve += (0..n).map(|v| err(f, v).sqrt()).sum::<f64>();
    }
    let t = frames as f64;
    [
        vl / t * 1000.0,
        ve / t * 1000.0,
        lve / t,
        mve / (t * n as f64) * 1000.0,
    ]
}

fn test_truth() -> Vec<f32> {
    SEQUENCES[..2]
        .iter()
        .flat_map(|(s, sentence, count)| frames(s, sentence, *count))
        .collect()
}

fn assert_metrics(what: &str, got: &hava_eval::MeshMetrics, want: [f64; 4]) {
    let got = [got.e_vl_mm, got.e_ve_mm, got.lve, got.mve_mm];
    for (name, (g, w)) in ["E_vl", "E_ve", "LVE", "MVE"]
        .iter()
        .zip(got.iter().zip(want))
    {
        assert!((g - w).abs() <= 1e-9 * w.abs(), "{what} {name}: {g} vs {w}");
    }
}

fn options(data: &Path, ckpt: &Path) -> EvalOptions {
    let mut o = EvalOptions::new(
        data,
        vec![
            ModelChoice::Checkpoint(ckpt.to_path_buf()),
            ModelChoice::parse("template"),
            ModelChoice::parse("mean-offset"),
        ],
    );
    o.frame_chunk = 5;
    o
}

#[test]
fn evaluates_a_checkpoint_and_both_baselines_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    write_dataset(&data, true);
    let ckpt = dir.path().join("tiny.safetensors");
    write_checkpoint(&ckpt);
    let out = dir.path().join("out");
    let mut opts = options(&data, &ckpt);
    opts.out = Some(out.clone());
    let report = hava_eval::run(&opts, &()).unwrap();

    assert_eq!(
        report.sequences,
        [
            format!("{TEST_SUBJECT}_sentence21"),
            format!("{TEST_SUBJECT}_sentence22")
        ]
    );
    assert_eq!(report.frames, 23);
    assert_eq!(report.results.len(), 3);
    let regions = metric_regions(None, DEFAULT_FACE_VERTICES).unwrap();
    let truth = test_truth();
    let tpl: Vec<f32> = template(TEST_SUBJECT).iter().flatten().copied().collect();
    let per_frame = DEFAULT_FACE_VERTICES * 3;

    // Static template: exactly the metrics of (gt vs template); its FDD is the truth's own
    // upper-face motion std (the prediction does not move).
    let static_result = &report.results[1];
    assert_eq!(static_result.kind, "static-template");
    assert_metrics(
        "static template",
        &static_result.mesh,
        naive(&truth, &|i| tpl[i % per_frame], &regions),
    );
    assert!(static_result.mesh.fdd > 0.0);
    assert!(static_result.pose.is_none());

    // Mean training offset: the template plus the mean of (gt - template) over training frames.
    let mut offset = vec![0.0f64; per_frame];
    let mut count = 0usize;
    for (subject, sentence, n) in &SEQUENCES[2..] {
        let t: Vec<f32> = template(subject).iter().flatten().copied().collect();
        for frame in frames(subject, sentence, *n).chunks_exact(per_frame) {
            for (o, (v, t)) in offset.iter_mut().zip(frame.iter().zip(&t)) {
                *o += f64::from(*v) - f64::from(*t);
            }
            count += 1;
        }
    }
    let offset: Vec<f32> = offset.iter().map(|o| (o / count as f64) as f32).collect();
    let mean_result = &report.results[2];
    assert_metrics(
        "mean offset",
        &mean_result.mesh,
        naive(
            &truth,
            &|i| tpl[i % per_frame] + offset[i % per_frame],
            &regions,
        ),
    );

    // The checkpoint: stage 1 and stage 2 ran, pose error measured against the dataset's.
    let net = &report.results[0];
    assert_eq!(net.variant.as_deref(), Some("lg-gcn"));
    assert_eq!(net.feature_backend.as_deref(), Some("log-mel"));
    assert!(net.mesh.e_vl_mm.is_finite() && net.mesh.e_vl_mm > 0.0);
    assert_ne!(net.mesh, static_result.mesh, "the network moves the face");
    let pose = net.pose.as_ref().expect("stage 2 evaluated");
    assert!(pose.mean_angle_rad > 0.0, "the network moves the head");
    assert_eq!((pose.frames, pose.sequences_with_truth), (23, 2));
    assert!(pose.mean_error_rad.unwrap().is_finite());
    assert!(net.ground_truth_pose.is_some());
    assert_eq!(net.sequences.len(), 2);
    assert_eq!(net.pose_plots.len(), 2);

    // Files: JSON round-trips, CSV and Markdown are complete, pictures exist.
    let parsed = hava_eval::report::read_report(&out.join("results.json")).unwrap();
    // serde_json's default parser may differ from the written value in the last bit.
    assert_eq!(parsed.sequences, report.sequences);
    assert_eq!(parsed.results.len(), report.results.len());
    for (p, r) in parsed.results.iter().zip(&report.results) {
        assert_eq!(
            (&p.model, &p.kind, &p.heatmap, &p.pose_plots),
            (&r.model, &r.kind, &r.heatmap, &r.pose_plots)
        );
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-14 * b.abs();
        assert!(
            close(p.mesh.e_vl_mm, r.mesh.e_vl_mm)
                && close(p.mesh.lve, r.mesh.lve)
                && close(p.mesh.fdd, r.mesh.fdd)
        );
        assert_eq!(p.pose.is_some(), r.pose.is_some());
    }
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], hava_eval::report::CSV_COLUMNS.join(","));
    assert_eq!(
        lines.len(),
        1 + 3 * 3,
        "a row per model and sequence plus ALL rows"
    );
    for line in &lines[1..] {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), hava_eval::report::CSV_COLUMNS.len(), "{line}");
        for cell in &cells[3..8] {
            cell.parse::<f64>()
                .unwrap_or_else(|_| panic!("{cell:?} in {line}"));
        }
    }
    let all_static = lines
        .iter()
        .find(|l| l.starts_with("static template,ALL"))
        .unwrap();
    let e_vl: f64 = all_static.split(',').nth(3).unwrap().parse().unwrap();
    assert_eq!(e_vl, static_result.mesh.e_vl_mm);
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(
        md.contains("| model | E_vl (mm) | E_ve (mm) | LVE (CodeTalker, m^2) |"),
        "{md}"
    );
    assert!(md.contains("| static template |"));
    for r in &report.results {
        let png = out.join(r.heatmap.as_ref().expect("heatmap written"));
        assert_eq!(&std::fs::read(&png).unwrap()[..4], b"\x89PNG");
        for p in &r.pose_plots {
            assert_eq!(&std::fs::read(out.join(p)).unwrap()[..4], b"\x89PNG");
        }
    }
    let table = hava_eval::report::terminal_table(&report);
    assert!(
        table.contains("mean training offset") && table.contains("head pose"),
        "{table}"
    );
}

fn noisy(data: &Path, ckpt: &Path, snr: Option<f64>, seed: u64) -> EvalReport {
    let mut o = options(data, ckpt);
    o.models.truncate(2);
    o.noise_snr_db = snr;
    o.noise_seed = seed;
    o.pose = false;
    hava_eval::run(&o, &()).unwrap()
}

#[test]
fn noise_changes_the_features_but_is_seeded() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    write_dataset(&data, false);
    let ckpt = dir.path().join("tiny.safetensors");
    write_checkpoint(&ckpt);
    let clean = noisy(&data, &ckpt, None, 0);
    let a = noisy(&data, &ckpt, Some(5.0), 1);
    let b = noisy(&data, &ckpt, Some(5.0), 1);
    let c = noisy(&data, &ckpt, Some(5.0), 2);
    assert_eq!(a, b, "same seed, same result");
    let e_vl = |r: &EvalReport| r.results[0].mesh.e_vl_mm;
    assert_ne!(e_vl(&a), e_vl(&clean), "noise reaches the network");
    assert_ne!(e_vl(&a), e_vl(&c), "another seed, other noise");
    // The baseline does not listen: noise leaves it unchanged.
    assert_eq!(a.results[1].mesh, clean.results[1].mesh);
    assert_eq!(a.noise.as_ref().map(|n| n.snr_db), Some(5.0));
    assert!(clean.results[0].pose.is_none());
    assert_ne!(
        hava_eval::evaluate::noise_seed(1, "a_sentence01"),
        hava_eval::evaluate::noise_seed(1, "a_sentence02")
    );

    // The paper's tables from the noiseless and the noisy run.
    let runs = vec![
        hava_eval::tables::Run {
            path: "clean/results.json".into(),
            report: clean,
        },
        hava_eval::tables::Run {
            path: "noisy/results.json".into(),
            report: a,
        },
    ];
    let md = hava_eval::tables::paper_tables(&runs);
    for needle in [
        "## Noiseless audio",
        "## Noisy audio",
        "## Feature ablation",
        "VOCA (paper)",
        "6.384",
        "6.051",
        "LG-MLP (paper)",
        "5.414",
    ] {
        assert!(md.contains(needle), "{needle} missing from\n{md}");
    }
    assert!(
        md.contains("tiny [LG-GCN]") && md.contains("5 dB SNR"),
        "{md}"
    );
}

#[test]
fn noisy_features_shared_across_models_match_each_model_alone() {
    // Two checkpoints with the same backend share the noisy clip's features; a third with
    // other mel settings must get its own (a wrongly shared cache gives it the wrong width
    // or the wrong values).
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    write_dataset(&data, false);
    let a = dir.path().join("a.safetensors");
    let b = dir.path().join("b.safetensors");
    let c = dir.path().join("c.safetensors");
    write_checkpoint(&a);
    std::fs::copy(&a, &b).unwrap();
    let other = TINY_CONFIG
        .replace("dim = 8", "dim = 6")
        .replace("n_mels = 8", "n_mels = 6");
    write_checkpoint_with(&c, &other);
    let run = |models: &[&Path]| {
        let mut o = options(&data, &a);
        o.models = models
            .iter()
            .map(|p| ModelChoice::Checkpoint(p.to_path_buf()))
            .collect();
        o.noise_snr_db = Some(10.0);
        o.noise_seed = 3;
        o.pose = false;
        hava_eval::run(&o, &()).unwrap()
    };
    let together = run(&[&a, &b, &c]);
    let alone_a = run(&[&a]);
    let alone_c = run(&[&c]);
    assert_eq!(together.results[0].mesh, alone_a.results[0].mesh);
    assert_eq!(together.results[1].mesh, alone_a.results[0].mesh);
    assert_eq!(together.results[2].mesh, alone_c.results[0].mesh);
    assert_ne!(together.results[0].mesh, together.results[2].mesh);
}

#[test]
fn missing_regions_and_bad_options_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    write_dataset(&data, false);
    let mut o = EvalOptions::new(&data, vec![ModelChoice::StaticTemplate]);
    o.split = "nonexistent".into();
    let err = hava_eval::run(&o, &()).unwrap_err().to_string();
    assert!(err.contains("nonexistent"), "{err}");
    let mut o = EvalOptions::new(&data, vec![ModelChoice::StaticTemplate]);
    o.regions = Some(dir.path().join("missing.pkl"));
    let err = hava_eval::run(&o, &()).unwrap_err().to_string();
    assert!(err.contains("missing.pkl"), "{err}");
    let o = EvalOptions::new(
        &data,
        vec![ModelChoice::Checkpoint(dir.path().join("none.safetensors"))],
    );
    let err = hava_eval::run(&o, &()).unwrap_err().to_string();
    assert!(err.contains("none.safetensors"), "{err}");
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"format\": \"other\"}").unwrap();
    let err = hava_eval::report::read_report(&bad)
        .unwrap_err()
        .to_string();
    assert!(err.contains("bad.json"), "{err}");
}
