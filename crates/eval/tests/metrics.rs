//! Metrics against hand-computed cases and against scripts/fixtures/eval_metrics.py's
//! independent numpy implementation on seeded random data.

use std::path::PathBuf;

use hava_eval::{MeshMetricsAccumulator, MetricRegions, PoseMetricsAccumulator};
use hava_io::NpyArray;
use hava_pose::PoseTrack;
use serde_json::Value;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/eval_metrics")
        .join(name)
}

fn npy_f64(name: &str) -> Vec<f64> {
    let path = fixture(name);
    NpyArray::read(&path)
        .unwrap_or_else(|e| panic!("{e} (run scripts/fixtures/eval_metrics.py)"))
        .to_f64_vec()
        .unwrap()
}

fn expected() -> Value {
    let path = fixture("expected.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (run scripts/fixtures/eval_metrics.py)",
            path.display()
        )
    });
    serde_json::from_str(&text).unwrap()
}

fn u32s(v: &Value) -> Vec<u32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as u32)
        .collect()
}

fn close(what: &str, got: f64, want: f64) {
    let tol = 1e-9 * want.abs().max(1e-12) + 1e-15;
    assert!(
        (got - want).abs() <= tol.max(want.abs() * 1e-9),
        "{what}: got {got:e}, numpy {want:e}"
    );
}

/// Two vertices, two frames, every value worked out by hand (see the comments).
#[test]
fn mesh_metrics_match_a_hand_computed_case() {
    let regions = MetricRegions::new(vec![0], vec![1], vec![0, 1], "hand").unwrap();
    let mut acc = MeshMetricsAccumulator::new(&regions, 2, 1.0).unwrap();
    acc.begin_sequence("s", &[[0.0; 3], [0.0; 3]]).unwrap();
    let truth = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0, 0.0];
    let predicted = [3.0, 4.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    acc.add_frames(&truth, &predicted).unwrap();
    let seq = acc.end_sequence().unwrap();
    let m = acc.finish().unwrap();
    // Errors: frame 0 (5, 1), frame 1 (0, 2).
    assert_eq!(m.e_vl_mm, 2.5); // lips = vertex 0: (5 + 0) / 2
    assert_eq!(m.e_ve_mm, 1.5); // eyes = vertex 1: (1 + 2) / 2
    assert_eq!(m.lve, 12.5); // (25 + 0) / 2, squared, no root
    assert_eq!(m.mve_mm, 2.0); // (5 + 1 + 0 + 2) / 4
    // |motion|^2 over time: truth v0 [0, 1] (std 0.5), v1 [0, 4] (std 2) -> 1.25;
    // prediction v0 [25, 1] (std 12), v1 [1, 0] (std 0.5) -> 6.25. FDD = 1.25 - 6.25.
    assert_eq!(m.fdd, -5.0);
    assert_eq!(seq.fdd, -5.0);
    assert_eq!((m.frames, m.sequences), (2, 1));
    assert_eq!(acc.per_vertex_mean_error_mm(), vec![2.5, 1.5]);
    assert_eq!(m.dataset_unit, "mm");
    assert_eq!(m.lve_label(), "LVE (CodeTalker, mm^2)");
}

#[test]
fn mesh_metrics_match_numpy_and_do_not_depend_on_chunking() {
    let exp = expected();
    let inputs = &exp["inputs"];
    let n = inputs["vertices"].as_u64().unwrap() as usize;
    let mm = inputs["mm_per_unit"].as_f64().unwrap();
    let lengths: Vec<usize> = u32s(&inputs["lengths"])
        .into_iter()
        .map(|v| v as usize)
        .collect();
    let subjects = u32s(&inputs["subjects"]);
    let regions = MetricRegions::new(
        u32s(&inputs["lips"]),
        u32s(&inputs["eyes"]),
        u32s(&inputs["upper_face"]),
        "fixture",
    )
    .unwrap();
    let gt: Vec<f32> = npy_f64("gt.npy").into_iter().map(|v| v as f32).collect();
    let pred: Vec<f32> = npy_f64("pred.npy").into_iter().map(|v| v as f32).collect();
    let templates: Vec<[f32; 3]> = npy_f64("templates.npy")
        .chunks_exact(3)
        .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
        .collect();
    let want = &exp["mesh"];
    for chunk in [1usize, 3, 100] {
        let mut acc = MeshMetricsAccumulator::new(&regions, n, mm).unwrap();
        let mut offset = 0;
        for (i, (&len, &subject)) in lengths.iter().zip(&subjects).enumerate() {
            let template = &templates[subject as usize * n..(subject as usize + 1) * n];
            acc.begin_sequence(&format!("seq{i}"), template).unwrap();
            let mut f = 0;
            while f < len {
                let end = (f + chunk).min(len);
                let range = (offset + f) * n * 3..(offset + end) * n * 3;
                acc.add_frames(&gt[range.clone()], &pred[range]).unwrap();
                f = end;
            }
            let seq = acc.end_sequence().unwrap();
            let ws = &want["sequences"][i];
            assert_eq!(seq.frames, len);
            for (name, got) in [
                ("e_vl_mm", seq.e_vl_mm),
                ("e_ve_mm", seq.e_ve_mm),
                ("lve", seq.lve),
                ("mve_mm", seq.mve_mm),
                ("fdd", seq.fdd),
            ] {
                close(
                    &format!("sequence {i} {name} (chunk {chunk})"),
                    got,
                    ws[name].as_f64().unwrap(),
                );
            }
            offset += len;
        }
        let m = acc.finish().unwrap();
        assert_eq!(m.frames as u64, want["frames"].as_u64().unwrap());
        for (name, got) in [
            ("e_vl_mm", m.e_vl_mm),
            ("e_ve_mm", m.e_ve_mm),
            ("lve", m.lve),
            ("fdd", m.fdd),
            ("mve_mm", m.mve_mm),
        ] {
            close(
                &format!("{name} (chunk {chunk})"),
                got,
                want[name].as_f64().unwrap(),
            );
        }
        assert_eq!(m.dataset_unit, "m");
        let per_vertex = acc.per_vertex_mean_error_mm();
        for (v, (got, want)) in per_vertex
            .iter()
            .zip(want["per_vertex_mean_error_mm"].as_array().unwrap())
            .enumerate()
        {
            close(
                &format!("per-vertex error {v}"),
                *got,
                want.as_f64().unwrap(),
            );
        }
    }
}

#[test]
fn pose_metrics_match_numpy() {
    let exp = expected();
    let lengths: Vec<usize> = u32s(&exp["inputs"]["lengths"])
        .into_iter()
        .map(|v| v as usize)
        .collect();
    let pred = npy_f64("pose_pred.npy");
    let truth = npy_f64("pose_true.npy");
    let track = |values: &[f64]| {
        PoseTrack::new(
            values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
            60.0,
        )
        .unwrap()
    };
    let mut acc = PoseMetricsAccumulator::new();
    let mut offset = 0;
    for (i, &len) in lengths.iter().enumerate() {
        let range = offset * 3..(offset + len) * 3;
        acc.add_sequence(
            &format!("seq{i}"),
            &track(&pred[range.clone()]),
            Some(&track(&truth[range])),
        )
        .unwrap();
        offset += len;
    }
    let m = acc.finish().unwrap();
    let want = &exp["pose"];
    assert_eq!(m.frames as u64, want["frames"].as_u64().unwrap());
    assert_eq!(m.sequences_with_truth, lengths.len());
    // Rotation composition differs between the two implementations (quaternions in numpy,
    // hava-pose's own in Rust): agreement to ~1e-12 rad is expected, not bit equality.
    let pairs = [
        ("mean_angle_rad", m.mean_angle_rad),
        ("max_angle_rad", m.max_angle_rad),
        ("mean_abs_change_rad", m.mean_abs_change_rad),
        ("mean_max_change_rad", m.mean_max_change_rad),
        ("max_change_rad", m.max_change_rad),
        ("mean_error_rad", m.mean_error_rad.unwrap()),
        (
            "mean_magnitude_error_rad",
            m.mean_magnitude_error_rad.unwrap(),
        ),
    ];
    for (name, got) in pairs {
        let w = want[name].as_f64().unwrap();
        assert!((got - w).abs() < 1e-10, "{name}: got {got}, numpy {w}");
    }
}

#[test]
fn pose_metrics_match_a_hand_computed_case() {
    // Rotations about z by 0, 0.1, 0.3 rad: steps 0.1 and 0.2.
    let predicted = PoseTrack::new(
        vec![[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.0, 0.0, 0.3]],
        30.0,
    )
    .unwrap();
    let truth = PoseTrack::identity(3, 30.0).unwrap();
    let mut acc = PoseMetricsAccumulator::new();
    let seq = acc.add_sequence("s", &predicted, Some(&truth)).unwrap();
    let m = acc.finish().unwrap();
    let eps = 1e-12;
    assert!((m.mean_angle_rad - 0.4 / 3.0).abs() < eps);
    assert!((m.max_angle_rad - 0.3).abs() < eps);
    assert!((m.mean_abs_change_rad - 0.15).abs() < eps);
    assert!((m.max_change_rad - 0.2).abs() < eps);
    assert!((m.mean_max_change_rad - 0.2).abs() < eps);
    assert!((m.mean_error_rad.unwrap() - 0.4 / 3.0).abs() < eps);
    assert!((seq.mean_magnitude_error_rad.unwrap() - 0.4 / 3.0).abs() < eps);
    // Without truth there is no error, and a run of only such sequences reports none.
    let mut no_truth = PoseMetricsAccumulator::new();
    no_truth.add_sequence("s", &predicted, None).unwrap();
    let m = no_truth.finish().unwrap();
    assert_eq!((m.mean_error_rad, m.sequences_with_truth), (None, 0));
    assert!(PoseMetricsAccumulator::new().finish().is_none());
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let regions = MetricRegions::new(vec![0], vec![1], vec![0, 1], "hand").unwrap();
    assert!(
        MeshMetricsAccumulator::new(&regions, 1, 1.0).is_err(),
        "region index beyond the mesh"
    );
    assert!(MeshMetricsAccumulator::new(&regions, 2, f64::NAN).is_err());
    assert!(
        MetricRegions::new(vec![], vec![1], vec![1], "x").is_err(),
        "empty region"
    );
    let mut acc = MeshMetricsAccumulator::new(&regions, 2, 1.0).unwrap();
    assert!(
        acc.add_frames(&[0.0; 6], &[0.0; 6]).is_err(),
        "frames outside a sequence"
    );
    assert!(
        acc.begin_sequence("s", &[[0.0; 3]]).is_err(),
        "template of the wrong size"
    );
    acc.begin_sequence("s", &[[0.0; 3]; 2]).unwrap();
    assert!(
        acc.begin_sequence("t", &[[0.0; 3]; 2]).is_err(),
        "nested sequence"
    );
    assert!(
        acc.add_frames(&[0.0; 6], &[0.0; 5]).is_err(),
        "length mismatch"
    );
    assert!(
        acc.add_frames(&[0.0; 5], &[0.0; 5]).is_err(),
        "partial frame"
    );
    let mut nan = [0.0f32; 6];
    nan[4] = f32::NAN;
    let err = acc.add_frames(&[0.0; 6], &nan).unwrap_err().to_string();
    assert!(err.contains("predicted vertex 1 of frame 0"), "{err}");
    assert!(acc.finish().is_err(), "sequence still open");
    let mut empty = MeshMetricsAccumulator::new(&regions, 2, 1.0).unwrap();
    empty.begin_sequence("e", &[[0.0; 3]; 2]).unwrap();
    assert!(empty.end_sequence().is_err(), "sequence without frames");
    assert!(empty.finish().is_err(), "nothing evaluated");
}

#[test]
fn default_face_regions_are_built_in_and_flame_needs_a_file() {
    let r = hava_eval::regions::metric_regions(None, 468).unwrap();
    assert!(!r.lips.is_empty() && !r.eyes.is_empty() && !r.upper_face.is_empty());
    let err = hava_eval::regions::metric_regions(None, 5023)
        .unwrap_err()
        .to_string();
    assert!(err.contains("FLAME_masks.pkl"), "{err}");
}

#[test]
fn flame_masks_give_lips_eyes_and_the_upper_face() {
    let path = hava_testkit::shared_asset("flame/FLAME_masks.pkl");
    if !path.is_file() {
        hava_testkit::skip_optional(&format!("{} not found", path.display()));
        return;
    }
    let r = hava_eval::regions::metric_regions(Some(&path), 5023).unwrap();
    // FLAME's lips list 254 indices of 250 distinct vertices; eye_region has 751.
    assert_eq!((r.lips.len(), r.eyes.len()), (250, 751));
    let masks = hava_mesh::regions::Regions::from_pickle(&path, 5023).unwrap();
    for part in hava_eval::metrics::UPPER_FACE_PARTS {
        for v in masks.get(part).unwrap() {
            assert!(
                r.upper_face.binary_search(v).is_ok(),
                "{part} vertex {v} missing from the upper face"
            );
        }
    }
}
