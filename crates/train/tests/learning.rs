//! Training through the public `run()` actually learns, on a generated dataset where the
//! motion is a known function of the audio (see `common`): stage 1 cuts the validation
//! reconstruction error of the static template by at least half, stage 2 the squared
//! rotation error of the zero pose likewise.
//!
//! The learning rates are raised (1e-3) from the paper's 1e-4, which is for full widths
//! and 50 epochs over ~100k frames: these tiny networks need a higher rate to show
//! progress in a few hundred steps, and the suite must stay fast. Stage 1's targets are
//! millimetres in metres (as on VOCASET), so its output layer works in millimetres
//! (`fsm.output_scale = 0.001`): in metres, Adam's steps shake the output by more than the
//! motion to be learnt, and whether a run learns at all depends on the seed.

mod common;

use common::{Spec, options, quiet, write_dataset};
use hava_train::{Stage, run};

#[test]
fn stage1_cuts_the_static_template_error_by_half() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let spec = Spec {
        subjects: 2,
        sentences: 5,
        seconds: 6.0,
        with_pose: false,
    };
    let topology = write_dataset(&data, &spec, 11);
    // The fused FsM op (what `hava train` uses) and the composite candle layers.
    for fused in [true, false] {
        let mut o = options(
            Stage::Stage1,
            &data,
            &dir.path().join(format!("run-{fused}")),
            &topology,
            1e-3,
        );
        o.epochs = Some(4);
        o.config.fsm.output_scale = 1e-3;
        o.fused_graph_conv = fused;
        stage1_learns(&o, fused);
    }
}

fn stage1_learns(o: &hava_train::TrainOptions, fused: bool) {
    let summary = run(o, &quiet()).unwrap();
    assert!(summary.finished);
    let baseline = summary.baseline_val.part("reconstruction").unwrap();
    let best = summary
        .best_val
        .as_ref()
        .unwrap()
        .part("reconstruction")
        .unwrap();
    eprintln!(
        "stage 1 (fused FsM: {fused}): {} steps, val L1 {best:.3e} vs static template {baseline:.3e}, {:.0} frames/s",
        summary.steps, summary.frames_per_second
    );
    assert!(summary.steps >= 300, "{} steps", summary.steps);
    assert!(
        best < 0.5 * baseline,
        "val L1 {best} vs static template {baseline}"
    );
}

#[test]
fn stage2_cuts_the_zero_pose_error_by_half() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let spec = Spec {
        subjects: 2,
        sentences: 5,
        seconds: 6.0,
        with_pose: true,
    };
    let topology = write_dataset(&data, &spec, 12);
    let mut o = options(
        Stage::Stage2,
        &data,
        &dir.path().join("run"),
        &topology,
        1e-3,
    );
    o.epochs = Some(15);
    let summary = run(&o, &quiet()).unwrap();
    let baseline = summary.baseline_val.total;
    let best = summary.best_val.as_ref().unwrap().total;
    eprintln!(
        "stage 2: {} steps, val squared rotation error {best:.3e} vs zero pose {baseline:.3e}",
        summary.steps
    );
    assert!(summary.steps >= 300, "{} steps", summary.steps);
    assert!(best < 0.5 * baseline, "val {best} vs zero pose {baseline}");
    // The checkpoint carries the input statistics inference normalises with: finite,
    // positive spreads, means inside log-mel's range (natural log, floor ln 1e-10).
    let ck = hava_model::Checkpoint::load(
        &dir.path().join("run").join("best.safetensors"),
        &hava_model::Expected::default(),
        &candle_core::Device::Cpu,
    )
    .unwrap();
    assert!(ck.psm().unwrap().normalizes_input());
    let values = |name: &str| ck.tensors[name].to_vec1::<f32>().unwrap();
    let (mean, std) = (values("psm.input_norm.mean"), values("psm.input_norm.std"));
    assert_eq!(mean.len(), std.len());
    assert!(mean.iter().all(|m| (-23.1..10.0).contains(m)), "{mean:?}");
    assert!(std.iter().all(|s| s.is_finite() && *s > 0.0), "{std:?}");
    assert!(std.iter().any(|s| *s > 0.1), "{std:?}");
}
