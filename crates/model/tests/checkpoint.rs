//! Checkpoint files: round trip, atomic writes, clear errors for damage and mismatches.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use candle_nn::{VarBuilder, VarMap};
use common::{assert_close, csr_from_edges, pseudo_random, randomise, tiny_config};
use hava_model::checkpoint::{save, varmap_tensors};
use hava_model::{
    Checkpoint, CheckpointMeta, DType, Device, Expected, ModelError, Psm, Stage1, Tensor, Variant,
};

const EDGES: [[u32; 2]; 7] = [[0, 1], [1, 2], [2, 3], [3, 0], [0, 2], [3, 4], [4, 5]];
const N: usize = 6;
const HASH: u64 = 0xfeed_beef_0123_4567;

/// Builds both stages with random weights and saves them.
fn write_checkpoint(path: &Path) -> (Stage1, Psm, CheckpointMeta) {
    let cfg = tiny_config(Variant::LgGcn);
    let (offsets, indices) = csr_from_edges(N, &EDGES);
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let stage1 = Stage1::new(&cfg, &offsets, &indices, vb.clone()).unwrap();
    let psm = Psm::new(&cfg, vb.pp("psm")).unwrap();
    randomise(&varmap, 9, 0.5);
    let meta = CheckpointMeta {
        config: cfg,
        vertex_count: N,
        topology_hash: HASH,
        provenance: serde_json::json!({"command": "test", "epochs": 0, "git": "abc123"}),
    };
    save(path, &meta, &varmap_tensors(&varmap)).unwrap();
    (stage1, psm, meta)
}

fn inputs(cfg: &hava_model::ModelConfig) -> (Tensor, Tensor, Tensor) {
    let dev = Device::Cpu;
    let f = &cfg.features;
    let d = Tensor::from_vec(
        pseudo_random(2 * f.window * f.dim, 1),
        (2, f.window, f.dim),
        &dev,
    )
    .unwrap();
    let t = Tensor::from_vec(pseudo_random(N * 3, 2), (N, 3), &dev).unwrap();
    let m = Tensor::from_vec(
        pseudo_random(9 * cfg.psm.mels, 3),
        (1, 9, cfg.psm.mels),
        &dev,
    )
    .unwrap();
    (d, t, m)
}

#[test]
fn round_trip_restores_metadata_and_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.safetensors");
    let (stage1, psm, meta) = write_checkpoint(&path);
    let expected = Expected {
        vertex_count: Some(N),
        topology_hash: Some(HASH),
        feature_backend: Some("parity-test".into()),
        feature_dim: Some(meta.config.features.dim),
    };
    let ck = Checkpoint::load(&path, &expected, &Device::Cpu).unwrap();
    assert_eq!(ck.meta, meta);
    let (offsets, indices) = csr_from_edges(N, &EDGES);
    let loaded1 = ck.stage1(&offsets, &indices).unwrap();
    let loaded2 = ck.psm().unwrap();
    let (d, t, m) = inputs(&meta.config);
    assert_close(
        "stage 1 after reload",
        &loaded1.forward(&d, &t).unwrap(),
        &stage1.forward(&d, &t).unwrap(),
        1e-7,
    );
    assert_close(
        "psm after reload",
        &loaded2.forward(&m).unwrap(),
        &psm.forward(&m).unwrap(),
        1e-7,
    );
    // Atomic write: nothing but the checkpoint is left in the directory.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("model.safetensors")]);
}

#[test]
fn a_window_lead_round_trips_and_a_checkpoint_without_one_is_centred() {
    let dir = tempfile::tempdir().unwrap();
    let (centred, lead) = (
        dir.path().join("centred.safetensors"),
        dir.path().join("lead.safetensors"),
    );
    let (_, _, meta) = write_checkpoint(&centred);
    let ck = Checkpoint::load(&centred, &Expected::default(), &Device::Cpu).unwrap();
    assert_eq!(ck.meta.config.features.window_lead, 0);
    let mut lead_meta = meta.clone();
    lead_meta.config.features.window_lead = 5;
    save(
        &lead,
        &lead_meta,
        &ck.tensors
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect(),
    )
    .unwrap();
    let ck = Checkpoint::load(&lead, &Expected::default(), &Device::Cpu).unwrap();
    assert_eq!(ck.meta, lead_meta);
    let placement = ck.meta.config.features.placement();
    assert_eq!((placement.window, placement.back), (16, 3));
}

#[test]
fn truncated_and_corrupt_files_give_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.safetensors");
    write_checkpoint(&path);
    let bytes = std::fs::read(&path).unwrap();
    let damaged = dir.path().join("damaged.safetensors");
    for (what, data) in [
        ("empty", Vec::new()),
        ("truncated header", bytes[..20].to_vec()),
        ("truncated data", bytes[..bytes.len() - 10].to_vec()),
        (
            "huge header length",
            [&u64::MAX.to_le_bytes()[..], &bytes[8..]].concat(),
        ),
        ("garbage", vec![0xAB; 500]),
    ] {
        std::fs::write(&damaged, &data).unwrap();
        let err = Checkpoint::load(&damaged, &Expected::default(), &Device::Cpu).unwrap_err();
        assert!(
            matches!(err, ModelError::Checkpoint { .. }),
            "{what}: {err}"
        );
        assert!(
            err.to_string().contains("damaged.safetensors"),
            "{what}: {err}"
        );
    }
    let missing = dir.path().join("missing.safetensors");
    let err = Checkpoint::load(&missing, &Expected::default(), &Device::Cpu)
        .unwrap_err()
        .to_string();
    assert!(err.contains("missing.safetensors"), "{err}");
}

#[test]
fn plain_safetensors_without_metadata_is_not_a_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("plain.safetensors");
    let t = Tensor::zeros(3, DType::F32, &Device::Cpu).unwrap();
    candle_core::safetensors::save(&std::collections::HashMap::from([("x", t)]), &path).unwrap();
    let err = Checkpoint::load(&path, &Expected::default(), &Device::Cpu)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("plain.safetensors") && err.contains("hava.format"),
        "{err}"
    );
}

#[test]
fn mismatches_say_what_differs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.safetensors");
    write_checkpoint(&path);
    let cases = [
        (
            Expected {
                vertex_count: Some(5023),
                ..Default::default()
            },
            "5023",
        ),
        (
            Expected {
                topology_hash: Some(1),
                ..Default::default()
            },
            "topology",
        ),
        (
            Expected {
                feature_backend: Some("whisper-base".into()),
                ..Default::default()
            },
            "whisper-base",
        ),
        (
            Expected {
                feature_dim: Some(512),
                ..Default::default()
            },
            "512",
        ),
    ];
    for (expected, word) in cases {
        let err = Checkpoint::load(&path, &expected, &Device::Cpu).unwrap_err();
        assert!(matches!(err, ModelError::Mismatch { .. }), "{err}");
        let msg = err.to_string();
        assert!(
            msg.contains(word) && msg.contains("model.safetensors"),
            "{msg}"
        );
    }
    // A neighbour graph for another vertex count is refused before building.
    let ck = Checkpoint::load(&path, &Expected::default(), &Device::Cpu).unwrap();
    let (offsets, indices) = csr_from_edges(4, &[[0, 1], [1, 2], [2, 3]]);
    let err = ck.stage1(&offsets, &indices).unwrap_err().to_string();
    assert!(err.contains("6 vertices"), "{err}");
}

#[test]
fn missing_weights_are_reported_with_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.safetensors");
    let (_, _, meta) = write_checkpoint(&path);
    // Save only stage 1 weights under a config whose checkpoint then lacks PsM.
    let ck = Checkpoint::load(&path, &Expected::default(), &Device::Cpu).unwrap();
    let stage1_only = ck
        .tensors
        .iter()
        .filter(|(k, _)| !k.starts_with("psm."))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    let partial = dir.path().join("stage1_only.safetensors");
    save(&partial, &meta, &stage1_only).unwrap();
    let ck = Checkpoint::load(&partial, &Expected::default(), &Device::Cpu).unwrap();
    let err = ck.psm().unwrap_err().to_string();
    assert!(
        err.contains("stage1_only.safetensors") && err.contains("psm"),
        "{err}"
    );
}

#[test]
fn non_finite_weights_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.safetensors");
    let (_, _, meta) = write_checkpoint(&path);
    let ck = Checkpoint::load(&path, &Expected::default(), &Device::Cpu).unwrap();
    let mut tensors: std::collections::BTreeMap<_, _> = ck.tensors.clone().into_iter().collect();
    tensors.insert(
        "fsm.out.bias".into(),
        Tensor::new(&[f32::NAN, 0.0, 0.0], &Device::Cpu).unwrap(),
    );
    let bad = dir.path().join("nan.safetensors");
    save(&bad, &meta, &tensors).unwrap();
    let err = Checkpoint::load(&bad, &Expected::default(), &Device::Cpu)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("nan.safetensors") && err.contains("fsm.out.bias"),
        "{err}"
    );
}

#[test]
fn f16_storage_halves_the_file_and_loads_as_f32_within_rounding() {
    use hava_model::checkpoint::{StoredDType, save_as};
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("f32.safetensors");
    let (stage1, psm, meta) = write_checkpoint(&full);
    let ck = Checkpoint::load(&full, &Expected::default(), &Device::Cpu).unwrap();
    let half = dir.path().join("f16.safetensors");
    let tensors = ck
        .tensors
        .iter()
        .map(|(k, t)| (k.clone(), t.clone()))
        .collect();
    save_as(&half, &meta, &tensors, StoredDType::F16).unwrap();
    // The weights' bytes halve (the header stays: compare the payloads).
    let payload = |p: &Path| {
        let bytes = std::fs::read(p).unwrap();
        let header = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        bytes.len() - 8 - header
    };
    assert_eq!(payload(&half) * 2, payload(&full));
    let loaded = Checkpoint::load(&half, &Expected::default(), &Device::Cpu).unwrap();
    for (name, t) in &loaded.tensors {
        assert_eq!(t.dtype(), DType::F32, "{name}");
    }
    let (offsets, indices) = csr_from_edges(N, &EDGES);
    let (d, t, m) = inputs(&meta.config);
    // f16 keeps 11 significant bits: relative rounding <= 2^-11 per weight.
    assert_close(
        "stage 1 from f16",
        &loaded
            .stage1(&offsets, &indices)
            .unwrap()
            .forward(&d, &t)
            .unwrap(),
        &stage1.forward(&d, &t).unwrap(),
        5e-3,
    );
    assert_close(
        "psm from f16",
        &loaded.psm().unwrap().forward(&m).unwrap(),
        &psm.forward(&m).unwrap(),
        5e-3,
    );
}

#[test]
fn combine_takes_stage1_from_one_checkpoint_and_psm_from_the_other() {
    use hava_model::checkpoint::combine;
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.safetensors");
    let b = dir.path().join("b.safetensors");
    let (stage1_a, _, meta_a) = write_checkpoint(&a);
    // A second checkpoint with other random weights: its PsM is the one to keep.
    let cfg = tiny_config(Variant::LgGcn);
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let psm_b = Psm::new(&cfg, vb.pp("psm")).unwrap();
    randomise(&varmap, 21, 0.5);
    let meta_b = CheckpointMeta {
        config: cfg,
        vertex_count: 0,
        topology_hash: 0,
        provenance: serde_json::json!({"command": "stage2"}),
    };
    save(&b, &meta_b, &varmap_tensors(&varmap)).unwrap();

    let ck_a = Checkpoint::load(&a, &Expected::default(), &Device::Cpu).unwrap();
    let ck_b = Checkpoint::load(&b, &Expected::default(), &Device::Cpu).unwrap();
    let (meta, tensors) = combine(&ck_a, &ck_b).unwrap();
    assert_eq!(meta.vertex_count, N);
    assert_eq!(meta.topology_hash, HASH);
    let out = dir.path().join("both.safetensors");
    save(&out, &meta, &tensors).unwrap();
    let both = Checkpoint::load(&out, &Expected::default(), &Device::Cpu).unwrap();
    let (offsets, indices) = csr_from_edges(N, &EDGES);
    let (d, t, m) = inputs(&meta_a.config);
    assert_close(
        "combined stage 1 is a's",
        &both
            .stage1(&offsets, &indices)
            .unwrap()
            .forward(&d, &t)
            .unwrap(),
        &stage1_a.forward(&d, &t).unwrap(),
        1e-7,
    );
    assert_close(
        "combined psm is b's",
        &both.psm().unwrap().forward(&m).unwrap(),
        &psm_b.forward(&m).unwrap(),
        1e-7,
    );
    // Swapped roles: b has no stage 1, a's PsM would silently be used; both are refused.
    let err = combine(&ck_b, &ck_a).unwrap_err().to_string();
    assert!(err.contains("no stage-1 weights"), "{err}");
    let no_psm: BTreeMap<String, Tensor> = ck_a
        .tensors
        .iter()
        .filter(|(k, _)| !k.starts_with("psm."))
        .map(|(k, t)| (k.clone(), t.clone()))
        .collect();
    let c = dir.path().join("c.safetensors");
    save(&c, &meta_a, &no_psm).unwrap();
    let ck_c = Checkpoint::load(&c, &Expected::default(), &Device::Cpu).unwrap();
    let err = combine(&ck_a, &ck_c).unwrap_err().to_string();
    assert!(err.contains("no pose-module"), "{err}");
}
