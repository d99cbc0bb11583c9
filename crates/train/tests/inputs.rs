//! Where stage-1 inputs come from does not change what is trained: inputs cached on disk
//! (memory budget exceeded) and features precomputed into the dataset's
//! `features/<backend>/` folder give the same run as features computed in memory.

mod common;

use std::path::Path;

use common::{Spec, options, quiet, write_dataset};
use hava_model::Device;
use hava_model::checkpoint::{Checkpoint, Expected};
use hava_train::{Stage, TrainOptions, run};

fn last_weights(o: &TrainOptions) -> Vec<(String, Vec<f32>)> {
    let ck = Checkpoint::load(
        &o.out.join("last.safetensors"),
        &Expected::default(),
        &Device::Cpu,
    )
    .unwrap();
    let mut w: Vec<_> = ck
        .tensors
        .iter()
        .map(|(k, t)| {
            (
                k.clone(),
                t.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            )
        })
        .collect();
    w.sort_by(|a, b| a.0.cmp(&b.0));
    w
}

fn setup(dir: &Path) -> TrainOptions {
    let data = dir.join("data");
    let spec = Spec {
        subjects: 2,
        sentences: 3,
        seconds: 2.0,
        with_pose: false,
    };
    let topology = write_dataset(&data, &spec, 21);
    let mut o = options(Stage::Stage1, &data, &dir.join("memory"), &topology, 3e-4);
    o.epochs = Some(1);
    o
}

#[test]
fn inputs_cached_on_disk_train_the_same_weights() {
    let dir = tempfile::tempdir().unwrap();
    let o = setup(dir.path());
    run(&o, &quiet()).unwrap();
    let mut disk = o.clone();
    disk.out = dir.path().join("disk");
    disk.memory_budget = 0;
    run(&disk, &quiet()).unwrap();
    let cached = std::fs::read_dir(disk.out.join("cache/features-log-mel"))
        .unwrap()
        .count();
    assert_eq!(cached, 6, "one cached array per sequence");
    assert_eq!(last_weights(&o), last_weights(&disk));
}

#[test]
fn precomputed_features_in_the_dataset_folder_are_used() {
    let dir = tempfile::tempdir().unwrap();
    let o = setup(dir.path());
    let reference = run(&o, &quiet()).unwrap();

    // The same log-mel, precomputed as `hava features` would into features/precomputed/.
    let mut table = toml::Table::new();
    table.insert("n_mels".into(), toml::Value::Integer(8));
    let logmel = hava_features::open_backend("log-mel", 8, &table, None).unwrap();
    let folder = o.data.join("features/precomputed");
    std::fs::create_dir_all(&folder).unwrap();
    for entry in std::fs::read_dir(o.data.join("wav")).unwrap() {
        let path = entry.unwrap().path();
        let audio = hava_audio::load_mono(&path, Some(16_000)).unwrap();
        let m = logmel.extract(&audio.samples).unwrap();
        let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
        hava_io::npy::write_f32(
            folder.join(format!("{stem}.npy")),
            &[m.frames(), m.dim()],
            m.as_slice(),
        )
        .unwrap();
    }
    let mut pre = o.clone();
    pre.out = dir.path().join("precomputed");
    pre.config.features.backend = "precomputed".into();
    pre.config.features.settings = toml::Table::new();
    pre.config
        .features
        .settings
        .insert("fps".into(), toml::Value::Float(logmel.fps()));
    let summary = run(&pre, &quiet()).unwrap();
    assert_eq!(summary.baseline_val, reference.baseline_val);
    assert_eq!(summary.best_val, reference.best_val);
    assert_eq!(last_weights(&o), last_weights(&pre));

    // Without the folder the precomputed backend has nothing to read: a clear error.
    std::fs::remove_dir_all(&folder).unwrap();
    let mut missing = pre.clone();
    missing.out = dir.path().join("missing");
    let err = run(&missing, &quiet()).unwrap_err().to_string();
    assert!(err.contains("precomputed"), "{err}");
}

#[test]
fn psm_input_for_inference_is_what_training_reads() {
    let dir = tempfile::tempdir().unwrap();
    let o = setup(dir.path());
    let dataset = hava_data::Dataset::open(&o.data).unwrap();
    let backend = hava_train::inputs::psm_mel_backend(16).unwrap();
    for seq in 0..dataset.len() {
        let info = dataset.info(seq).unwrap();
        let trained = hava_train::inputs::aligned_rows(&dataset, seq, &backend).unwrap();
        let audio = dataset.audio_16k(seq).unwrap();
        let inferred =
            hava_train::inputs::psm_input(&audio.samples, info.fps, info.frames, 16).unwrap();
        assert_eq!(trained.shape(), (info.frames, 16));
        assert_eq!(trained, inferred);
    }
}
