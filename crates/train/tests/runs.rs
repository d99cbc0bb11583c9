//! Run-folder behaviour through the public API: a killed-and-resumed run ends with the
//! same weights as an uninterrupted one, the metrics log is well-formed, the best
//! checkpoint loads back with hava-model and scores the best validation loss reported,
//! progress is reported per epoch and batch, and misuse is refused with a clear error.

mod common;

use std::collections::HashMap;
use std::path::Path;

use common::{Spec, options, quiet, vertex_count, write_dataset};
use hava_model::checkpoint::{Checkpoint, Expected};
use hava_model::{Device, Tensor};
use hava_train::state::read_metrics;
use hava_train::{Stage, TrainError, evaluate, run};

const LR: f64 = 3e-3;

fn dataset(dir: &Path, with_pose: bool) -> (std::path::PathBuf, std::path::PathBuf) {
    let data = dir.join("data");
    let spec = Spec {
        subjects: 2,
        sentences: 3,
        seconds: 2.0,
        with_pose,
    };
    let topology = write_dataset(&data, &spec, 5);
    (data, topology)
}

fn weights(path: &Path) -> HashMap<String, Vec<f32>> {
    let ck = Checkpoint::load(path, &Expected::default(), &Device::Cpu).unwrap();
    ck.tensors
        .iter()
        .map(|(k, t): (&String, &Tensor)| (k.clone(), t.flatten_all().unwrap().to_vec1().unwrap()))
        .collect()
}

/// Epoch records without their wall-clock times.
fn epoch_records(run: &Path) -> Vec<serde_json::Value> {
    read_metrics(&run.join("metrics.jsonl"))
        .unwrap()
        .into_iter()
        .filter(|r| r["kind"] == "epoch")
        .map(|mut r| {
            r.as_object_mut().unwrap().remove("time_s");
            r
        })
        .collect()
}

fn check_resume_reproduces(stage: Stage, with_pose: bool, epochs: usize) {
    check_resume_reproduces_with(stage, with_pose, epochs, |_| {});
}

fn check_resume_reproduces_with(
    stage: Stage,
    with_pose: bool,
    epochs: usize,
    configure: impl Fn(&mut hava_model::ModelConfig),
) {
    let dir = tempfile::tempdir().unwrap();
    let (data, topology) = dataset(dir.path(), with_pose);
    let straight_dir = dir.path().join("straight");
    let mut o = options(stage, &data, &straight_dir, &topology, LR);
    configure(&mut o.config);
    o.epochs = Some(epochs);
    o.save_every = 7;
    let straight = run(&o, &quiet()).unwrap();
    assert!(straight.finished);
    let total = straight.steps;

    // Stop in the middle of an epoch, between two periodic saves.
    let resumed_dir = dir.path().join("resumed");
    let mut first = o.clone();
    first.out = resumed_dir.clone();
    first.stop_after = Some(total / 2 + 1);
    let part = run(&first, &quiet()).unwrap();
    assert!(!part.finished);
    assert_eq!(part.steps, total / 2 + 1);

    let mut second = o.clone();
    second.out = resumed_dir.clone();
    second.resume = true;
    second.seed = None;
    let done = run(&second, &quiet()).unwrap();
    assert!(done.finished);
    assert_eq!(done.steps, total);

    assert_eq!(
        weights(&straight_dir.join("last.safetensors")),
        weights(&resumed_dir.join("last.safetensors")),
        "weights differ after resume"
    );
    assert_eq!(
        weights(&straight_dir.join("best.safetensors")),
        weights(&resumed_dir.join("best.safetensors"))
    );
    assert_eq!(epoch_records(&straight_dir), epoch_records(&resumed_dir));
    assert_eq!(straight.best_val, done.best_val);
}

#[test]
fn stage1_stop_and_resume_gives_identical_weights() {
    check_resume_reproduces(Stage::Stage1, false, 2);
}

#[test]
fn stage1_with_input_augmentation_resumes_to_identical_weights() {
    // The noise is drawn from the seed and the step count, so a resumed run draws the same.
    check_resume_reproduces_with(Stage::Stage1, false, 2, |c| {
        c.train.stage1.input_noise = 0.3;
        c.train.stage1.input_shift = 0.3;
    });
}

#[test]
fn input_augmentation_changes_the_training_but_not_the_validation() {
    let dir = tempfile::tempdir().unwrap();
    let (data, topology) = dataset(dir.path(), false);
    let train = |name: &str, noise: f64| {
        let mut o = options(Stage::Stage1, &data, &dir.path().join(name), &topology, LR);
        o.config.train.stage1.input_noise = noise;
        o.epochs = Some(1);
        run(&o, &quiet()).unwrap();
        (weights(&dir.path().join(name).join("last.safetensors")), o)
    };
    let (plain, o) = train("plain", 0.0);
    let (noisy, _) = train("noisy", 0.5);
    assert_ne!(plain, noisy, "input_noise must change what is learnt");
    // Validation reads the features as they are: the same checkpoint scores the same
    // whether the options ask for noise or not.
    let ck = dir.path().join("plain/last.safetensors");
    let mut with_noise = o.clone();
    with_noise.config.train.stage1.input_noise = 0.5;
    let a = evaluate(&o, &ck, &quiet()).unwrap();
    let b = evaluate(&with_noise, &ck, &quiet()).unwrap();
    assert_eq!(a.total, b.total);
}

#[test]
fn stage2_stop_and_resume_gives_identical_weights() {
    check_resume_reproduces(Stage::Stage2, true, 3);
}

#[test]
fn resume_after_a_kill_drops_the_lost_metrics_and_continues() {
    // A kill leaves metrics lines written after the last saved state; the resumed run
    // must drop them (it writes them again) and still match the straight run.
    let dir = tempfile::tempdir().unwrap();
    let (data, topology) = dataset(dir.path(), false);
    let mut o = options(Stage::Stage1, &data, &dir.path().join("a"), &topology, LR);
    o.epochs = Some(1);
    o.log_every = 1;
    o.save_every = 5;
    let straight = run(&o, &quiet()).unwrap();

    let mut killed = o.clone();
    killed.out = dir.path().join("b");
    killed.stop_after = Some(10);
    run(&killed, &quiet()).unwrap();
    // Forge what a kill after the save would leave: an extra half-session of lines.
    let metrics = killed.out.join("metrics.jsonl");
    let mut text = std::fs::read_to_string(&metrics).unwrap();
    text.push_str("{\"kind\":\"step\",\"step\":11}\n{\"kind\":\"step\",\"step\":12}\n");
    std::fs::write(&metrics, text).unwrap();

    let mut resumed = killed.clone();
    resumed.stop_after = None;
    resumed.resume = true;
    let done = run(&resumed, &quiet()).unwrap();
    assert_eq!(done.steps, straight.steps);
    let steps: Vec<u64> = read_metrics(&metrics)
        .unwrap()
        .iter()
        .filter(|r| r["kind"] == "step")
        .map(|r| r["step"].as_u64().unwrap())
        .collect();
    let expected: Vec<u64> = (1..=straight.steps).collect();
    assert_eq!(steps, expected, "each step logged once, in order");
    assert_eq!(
        weights(&o.out.join("last.safetensors")),
        weights(&killed.out.join("last.safetensors"))
    );
}

#[test]
fn metrics_log_is_well_formed() {
    let dir = tempfile::tempdir().unwrap();
    let (data, topology) = dataset(dir.path(), false);
    let mut o = options(Stage::Stage1, &data, &dir.path().join("run"), &topology, LR);
    o.epochs = Some(3);
    o.log_every = 4;
    let summary = run(&o, &quiet()).unwrap();
    let records = read_metrics(&summary.metrics).unwrap();
    assert_eq!(records[0]["kind"], "start");
    assert_eq!(records[0]["provenance"]["seed"], 7);
    assert_eq!(records[0]["provenance"]["command_line"][0], "hava");
    let mut last_step = 0;
    let mut last_time = 0.0;
    let mut epochs = Vec::new();
    for r in &records[1..] {
        let step = r["step"].as_u64().expect("every record has a step");
        assert!(step >= last_step);
        last_step = step;
        let time = r["time_s"].as_f64().expect("every record has a time");
        assert!(time >= last_time);
        last_time = time;
        assert_eq!(r["lr"].as_f64(), Some(LR));
        let train = &r["train"];
        for part in ["total", "reconstruction", "velocity"] {
            let v = train[part]
                .as_f64()
                .unwrap_or_else(|| panic!("{r}: no train.{part}"));
            assert!(v.is_finite() && v >= 0.0);
        }
        match r["kind"].as_str().unwrap() {
            "step" => {
                assert_eq!(step % 4, 0);
                assert!(r["frames_per_s"].as_f64().unwrap() > 0.0);
            }
            "epoch" => {
                epochs.push(r["epoch"].as_u64().unwrap());
                for part in ["total", "reconstruction", "velocity", "mve_mm"] {
                    assert!(r["val"][part].as_f64().unwrap().is_finite());
                }
            }
            other => panic!("unexpected record kind {other}"),
        }
    }
    assert_eq!(epochs, [0, 1, 2]);
    assert_eq!(last_step, summary.steps);
    assert!(
        summary.loss_plot.as_ref().is_some_and(|p| p.is_file()),
        "loss.png is drawn"
    );
    let png = std::fs::read(summary.loss_plot.unwrap()).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn progress_has_a_phase_per_epoch_steps_per_batch_and_epoch_notes() {
    let dir = tempfile::tempdir().unwrap();
    let (data, topology) = dataset(dir.path(), false);
    let mut o = options(Stage::Stage1, &data, &dir.path().join("run"), &topology, LR);
    o.epochs = Some(2);
    let recorder = hava_progress::Recorder::new();
    let summary = run(&o, &recorder).unwrap();
    assert_eq!(
        recorder.phases(),
        [
            "stage1 speech features",
            "stage1 epoch 1/2",
            "stage1 epoch 2/2"
        ]
    );
    let steps = recorder.steps();
    // One step per sequence while preparing inputs (3 sentences of 2 subjects), then one
    // per batch, each counting its epoch's batches (their number varies with the epoch's
    // chunk offsets) and saying the loss.
    let (prepare, batches) = steps.split_at(6);
    assert!(prepare.iter().all(|(_, total, _)| *total == 6));
    assert_eq!(batches.len() as u64, summary.steps);
    let first_epoch = batches[0].1 as usize;
    for epoch in [&batches[..first_epoch], &batches[first_epoch..]] {
        for (k, (done, total, item)) in epoch.iter().enumerate() {
            assert_eq!((*done, *total), (k as u64 + 1, epoch.len() as u64));
            assert!(
                item.starts_with("loss ") && item.ends_with(" frames/s"),
                "{item}"
            );
        }
    }
    let notes: Vec<String> = recorder
        .events()
        .into_iter()
        .filter_map(|e| match e {
            hava_progress::Event::Note(text) => Some(text),
            _ => None,
        })
        .collect();
    assert_eq!(notes.len(), 2);
    assert!(
        notes[0].starts_with("stage1 epoch 1/2: train "),
        "{notes:?}"
    );
    assert!(notes[0].ends_with("(best)"), "{notes:?}");
}

#[test]
fn best_checkpoint_loads_back_and_scores_the_reported_best() {
    let dir = tempfile::tempdir().unwrap();
    let (data, topology) = dataset(dir.path(), false);
    let mut o = options(Stage::Stage1, &data, &dir.path().join("run"), &topology, LR);
    o.epochs = Some(3);
    let summary = run(&o, &quiet()).unwrap();
    let best = summary.best_val.clone().unwrap();

    // The best epoch is the one with the lowest validation loss in the log.
    let records = epoch_records(&summary.run_dir);
    let lowest = records
        .iter()
        .min_by(|a, b| {
            a["val"]["total"]
                .as_f64()
                .partial_cmp(&b["val"]["total"].as_f64())
                .unwrap()
        })
        .unwrap();
    assert_eq!(lowest["epoch"].as_u64(), summary.best_epoch);
    assert_eq!(lowest["val"]["total"].as_f64(), Some(best.total));

    let mesh = hava_mesh::Mesh::load(&topology).unwrap();
    let expected = Expected {
        vertex_count: Some(vertex_count()),
        topology_hash: Some(mesh.topology_hash()),
        feature_backend: Some("log-mel".into()),
        feature_dim: Some(8),
    };
    let ck = Checkpoint::load(&summary.best_checkpoint, &expected, &Device::Cpu).unwrap();
    let p = &ck.meta.provenance;
    assert_eq!(p["seed"], 7);
    assert_eq!(p["epochs"], 3);
    assert_eq!(p["stage"], "stage1");
    assert!(p["data_dir"].as_str().unwrap().ends_with("data"));
    assert_eq!(p["checkpoint"]["epoch"].as_u64(), summary.best_epoch);
    assert_eq!(ck.meta.config.train.stage1.epochs, 3);

    let again = evaluate(&o, &summary.best_checkpoint, &quiet()).unwrap();
    assert!(
        (again.total - best.total).abs() <= 1e-6 * best.total,
        "{} vs {}",
        again.total,
        best.total
    );
}

#[test]
fn stage2_without_any_pose_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let (data, topology) = dataset(dir.path(), false);
    let o = options(Stage::Stage2, &data, &dir.path().join("run"), &topology, LR);
    let err = run(&o, &quiet()).unwrap_err();
    assert!(matches!(err, TrainError::Dataset { .. }), "{err}");
    assert!(err.to_string().contains("pose"), "{err}");
}

#[test]
fn misuse_of_run_folders_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (data, topology) = dataset(dir.path(), false);
    let run_dir = dir.path().join("run");
    let mut o = options(Stage::Stage1, &data, &run_dir, &topology, LR);
    o.epochs = Some(1);
    o.stop_after = Some(3);

    let mut resume_nothing = o.clone();
    resume_nothing.resume = true;
    let err = run(&resume_nothing, &quiet()).unwrap_err();
    assert!(err.to_string().contains("no resume state"), "{err}");

    run(&o, &quiet()).unwrap();
    let err = run(&o, &quiet()).unwrap_err();
    assert!(err.to_string().contains("--resume"), "{err}");

    let mut other_config = o.clone();
    other_config.resume = true;
    other_config.lr = Some(1e-2);
    let err = run(&other_config, &quiet()).unwrap_err();
    assert!(err.to_string().contains("config differs"), "{err}");

    let mut other_seed = o.clone();
    other_seed.resume = true;
    other_seed.seed = Some(8);
    let err = run(&other_seed, &quiet()).unwrap_err();
    assert!(err.to_string().contains("seed 7"), "{err}");

    let mut no_faces = o.clone();
    no_faces.out = dir.path().join("other");
    no_faces.topology = None;
    let err = run(&no_faces, &quiet()).unwrap_err();
    assert!(err.to_string().contains("--topology"), "{err}");
}

#[test]
fn micro_batches_give_the_whole_batchs_update() {
    let dir = tempfile::tempdir().unwrap();
    let (data, topology) = dataset(dir.path(), false);
    let mut whole = options(
        Stage::Stage1,
        &data,
        &dir.path().join("whole"),
        &topology,
        LR,
    );
    whole.epochs = Some(1);
    // With the input augmentation on: each part must draw its frames' noise as the whole
    // batch does.
    whole.config.train.stage1.input_noise = 0.3;
    whole.config.train.stage1.input_shift = 0.3;
    let mut parts = whole.clone();
    parts.out = dir.path().join("parts");
    parts.micro_batch = Some(5);
    for o in [&mut whole, &mut parts] {
        o.stop_after = Some(3);
    }
    let a = run(&whole, &quiet()).unwrap();
    let b = run(&parts, &quiet()).unwrap();
    assert_eq!(a.steps, b.steps);
    // Same sums in another order: equal to rounding, after three Adam steps.
    let load = |d: &Path| {
        hava_train::state::load_state(&d.join("state.safetensors"), &Device::Cpu).unwrap()
    };
    let (sa, sb) = (load(&whole.out), load(&parts.out));
    let mut worst = 0f32;
    for (name, wa) in &sa.weights {
        let va = wa.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let vb = sb.weights[name]
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        for (x, y) in va.iter().zip(&vb) {
            worst = worst.max((x - y).abs());
        }
    }
    // Each step moves a weight by up to lr = 3e-3; agreement must be far finer.
    assert!(worst < 3e-5, "micro-batched weights differ by {worst}");
    let (la, lb) = (sa.position.epoch_accum.total, sb.position.epoch_accum.total);
    assert!((la - lb).abs() <= 1e-5 * la, "losses {la} vs {lb}");
}

#[test]
fn init_starts_a_new_run_from_a_checkpoints_weights() {
    let dir = tempfile::tempdir().unwrap();
    let (data, topology) = dataset(dir.path(), false);
    let mut source = options(
        Stage::Stage1,
        &data,
        &dir.path().join("source"),
        &topology,
        LR,
    );
    source.epochs = Some(1);
    // A checkpoint to start from.
    let mut finished = source.clone();
    finished.out = dir.path().join("finished");
    run(&finished, &quiet()).unwrap();
    let checkpoint = finished.out.join("last.safetensors");

    // Stopped before its first step, the new run holds exactly the checkpoint's weights.
    let mut warm = finished.clone();
    warm.out = dir.path().join("warm");
    warm.init = Some(checkpoint.clone());
    warm.seed = Some(99);
    warm.stop_after = Some(0);
    run(&warm, &quiet()).unwrap();
    let state =
        hava_train::state::load_state(&warm.out.join("state.safetensors"), &Device::Cpu).unwrap();
    let expected = weights(&checkpoint);
    assert!(!expected.is_empty());
    for (name, w) in &state.weights {
        let got: Vec<f32> = w.flatten_all().unwrap().to_vec1().unwrap();
        assert_eq!(&got, &expected[name], "{name}");
    }
    // A fresh run with that seed starts elsewhere.
    let mut fresh = warm.clone();
    fresh.out = dir.path().join("fresh");
    fresh.init = None;
    run(&fresh, &quiet()).unwrap();
    let fresh_state =
        hava_train::state::load_state(&fresh.out.join("state.safetensors"), &Device::Cpu).unwrap();
    assert!(
        fresh_state.weights.iter().any(|(name, w)| {
            w.flatten_all().unwrap().to_vec1::<f32>().unwrap() != expected[name]
        })
    );

    // A checkpoint of other widths is refused, naming the file and the weight.
    let mut narrow = warm.clone();
    narrow.out = dir.path().join("narrow");
    narrow.config.fsm.hidden += 4;
    let err = run(&narrow, &quiet()).unwrap_err().to_string();
    assert!(
        err.contains("last.safetensors") && err.contains("this config's is"),
        "{err}"
    );

    let mut missing = warm.clone();
    missing.out = dir.path().join("missing");
    missing.init = Some(dir.path().join("nope.safetensors"));
    let err = run(&missing, &quiet()).unwrap_err().to_string();
    assert!(err.contains("nope.safetensors"), "{err}");
}
