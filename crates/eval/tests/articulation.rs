//! Articulation metrics against scripts/fixtures/articulation.py's independent numpy
//! implementation, and the landmarks the shipped rigs resolve to.

use std::path::{Path, PathBuf};

use hava_eval::articulation::{Closure, DistanceAgreement};
use hava_eval::{Articulation, ArticulationAccumulator, Landmarks};
use hava_io::NpyArray;
use serde_json::Value;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/articulation")
        .join(name)
}

fn npy_f32(name: &str) -> Vec<f32> {
    NpyArray::read(fixture(name))
        .unwrap_or_else(|e| panic!("{e} (run scripts/fixtures/articulation.py)"))
        .to_f64_vec()
        .unwrap()
        .into_iter()
        .map(|v| v as f32)
        .collect()
}

fn close(what: &str, got: f64, want: f64) {
    assert!(
        (got - want).abs() <= 1e-9 * want.abs().max(1.0),
        "{what}: got {got}, numpy {want}"
    );
}

fn close_opt(what: &str, got: Option<f64>, want: &Value) {
    match (got, want.as_f64()) {
        (Some(g), Some(w)) => close(what, g, w),
        (None, None) => {}
        (g, _) => panic!("{what}: got {g:?}, numpy {want}"),
    }
}

fn check_agreement(what: &str, got: &DistanceAgreement, want: &Value) {
    close_opt(&format!("{what} r"), got.correlation, &want["correlation"]);
    close_opt(
        &format!("{what} amplitude"),
        got.amplitude_ratio,
        &want["amplitude_ratio"],
    );
    for (name, v) in [
        ("truth_p5_mm", got.truth_p5_mm),
        ("truth_p95_mm", got.truth_p95_mm),
        ("predicted_p5_mm", got.predicted_p5_mm),
        ("predicted_p95_mm", got.predicted_p95_mm),
    ] {
        close(&format!("{what} {name}"), v, want[name].as_f64().unwrap());
    }
}

fn check_closure(what: &str, got: &Closure, want: &Value) {
    close_opt(&format!("{what} recall"), got.recall, &want["recall"]);
    close_opt(
        &format!("{what} precision"),
        got.precision,
        &want["precision"],
    );
    assert_eq!(
        got.truth_closed_frames as u64,
        want["truth_closed_frames"].as_u64().unwrap(),
        "{what}"
    );
    assert_eq!(
        got.predicted_closed_frames as u64,
        want["predicted_closed_frames"].as_u64().unwrap(),
        "{what}"
    );
}

fn check(what: &str, got: &Articulation, want: &Value) {
    assert_eq!(
        got.frames as u64,
        want["frames"].as_u64().unwrap(),
        "{what}"
    );
    check_agreement(&format!("{what} gap"), &got.lip_gap, &want["lip_gap"]);
    check_agreement(
        &format!("{what} width"),
        &got.mouth_width,
        &want["mouth_width"],
    );
    check_closure(what, &got.closure, &want["closure"]);
    close(
        &format!("{what} iod"),
        got.inter_ocular_mm,
        want["inter_ocular_mm"].as_f64().unwrap(),
    );
}

#[test]
fn articulation_matches_numpy_per_sequence_and_pooled() {
    let text = std::fs::read_to_string(fixture("expected.json"))
        .unwrap_or_else(|e| panic!("{e} (run scripts/fixtures/articulation.py)"));
    let expected: Value = serde_json::from_str(&text).unwrap();
    let lm = &expected["landmarks"];
    let v = |n: &str| lm[n].as_u64().unwrap() as u32;
    let up = expected["up"].as_array().unwrap();
    let landmarks = Landmarks {
        up: [0, 1, 2].map(|k| up[k].as_f64().unwrap()),
        upper_lip: v("upper_lip"),
        lower_lip: v("lower_lip"),
        left_corner: v("left_corner"),
        right_corner: v("right_corner"),
        left_eye: v("left_eye"),
        right_eye: v("right_eye"),
    };
    let n = expected["vertices"].as_u64().unwrap() as usize;
    let mm = expected["mm_per_unit"].as_f64().unwrap();
    let mut acc = ArticulationAccumulator::new(landmarks, n, mm).unwrap();
    let sequences = expected["sequences"].as_array().unwrap();
    for (k, want) in sequences.iter().enumerate() {
        let flat = npy_f32(&format!("template_{k}.npy"));
        let template: Vec<[f32; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let truth = npy_f32(&format!("truth_{k}.npy"));
        let pred = npy_f32(&format!("pred_{k}.npy"));
        acc.begin_sequence(&template).unwrap();
        // In two uneven chunks, as the evaluator streams them.
        let split = (truth.len() / (n * 3) / 3) * n * 3;
        acc.add_frames(&truth[..split], &pred[..split]).unwrap();
        acc.add_frames(&truth[split..], &pred[split..]).unwrap();
        let got = acc.end_sequence().unwrap();
        check(&format!("sequence {k}"), &got, want);
    }
    check("pooled", &acc.finish().unwrap(), &expected["pooled"]);
}

#[test]
fn bad_inputs_are_errors() {
    let lm = Landmarks {
        up: [0.0, 1.0, 0.0],
        upper_lip: 0,
        lower_lip: 1,
        left_corner: 2,
        right_corner: 3,
        left_eye: 4,
        right_eye: 5,
    };
    assert!(ArticulationAccumulator::new(lm, 5, 1.0).is_err());
    let tilted = Landmarks {
        up: [0.0, 2.0, 0.0],
        ..lm
    };
    assert!(
        ArticulationAccumulator::new(tilted, 6, 1.0).is_err(),
        "non-unit up"
    );
    let mut acc = ArticulationAccumulator::new(lm, 6, 1.0).unwrap();
    assert!(
        acc.add_frames(&[0.0; 18], &[0.0; 18]).is_err(),
        "before begin"
    );
    let flat = [[0.0f32; 3]; 6];
    let err = acc.begin_sequence(&flat).unwrap_err().to_string();
    assert!(err.contains("inter-ocular"), "{err}");
    assert!(acc.finish().is_none());
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn resolved(rig: &Path, template: &Path, regions: Option<&Path>) -> Landmarks {
    let rig = hava_rig::Rig::load(rig).unwrap();
    let mesh = hava_mesh::Mesh::load(template).unwrap();
    let resolved = rig.resolve_with_regions(&mesh.vertices, regions).unwrap();
    Landmarks::from_rig(&resolved, "test").unwrap()
}

#[test]
fn default_face_rig_names_mediapipes_lip_and_eye_landmarks() {
    let lm = resolved(
        &repo().join("assets/face/rig.toml"),
        &repo().join("assets/face/canonical_face.obj"),
        None,
    );
    assert_eq!(
        (lm.upper_lip, lm.lower_lip, lm.left_corner, lm.right_corner),
        (13, 14, 291, 61)
    );
    assert_eq!((lm.left_eye, lm.right_eye), (263, 33));
}

/// FLAME's rig names no vertex: its landmarks resolve on the template to the lip vertices
/// at the seam's midline (a few mm apart, upper above lower) and lateral lip corners.
#[test]
fn flame_rig_resolves_landmarks_on_the_template() {
    let shared = repo().join("../shared/assets/flame");
    let (template, masks) = (
        shared.join("FLAME_sample.ply"),
        shared.join("FLAME_masks.pkl"),
    );
    if !template.exists() || !masks.exists() {
        hava_testkit::skip_optional(&format!("{} or its masks are absent", template.display()));
        return;
    }
    let lm = resolved(
        &repo().join("crates/synth/rigs/flame.toml"),
        &template,
        Some(&masks),
    );
    let mesh = hava_mesh::Mesh::load(&template).unwrap();
    let p = |v: u32| mesh.vertices[v as usize].map(f64::from);
    let (u, l) = (p(lm.upper_lip), p(lm.lower_lip));
    let gap_mm =
        ((u[0] - l[0]).powi(2) + (u[1] - l[1]).powi(2) + (u[2] - l[2]).powi(2)).sqrt() * 1000.0;
    assert!(u[1] >= l[1], "upper lip {u:?} below lower {l:?}");
    assert!(gap_mm < 6.0, "closed FLAME lips {gap_mm} mm apart");
    assert!(
        u[0].abs() < 0.005 && l[0].abs() < 0.005,
        "{u:?} {l:?} off the midline"
    );
    let (lc, rc) = (p(lm.left_corner), p(lm.right_corner));
    let width_mm = (lc[0] - rc[0]) * 1000.0;
    assert!(
        (35.0..70.0).contains(&width_mm),
        "mouth width {width_mm} mm"
    );
    let (le, re) = (p(lm.left_eye), p(lm.right_eye));
    assert!(le[0] > 0.02 && re[0] < -0.02, "eyes {le:?} {re:?}");
}
