//! The ICT head asset (assets/ict/) as hava-mesh loads it: shapes evaluated as numpy
//! evaluates them (scripts/fixtures/ict_head.py), the default face's landmarks on it
//! checked against ICT's own 68 landmark vertices, and bad files refused with their name.

use std::path::{Path, PathBuf};

use hava_io::NpyArray;
use hava_mesh::BlendshapeHead;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn head() -> BlendshapeHead {
    BlendshapeHead::load(&repo().join("assets/ict")).expect("assets/ict loads")
}

fn fixture(name: &str) -> NpyArray {
    NpyArray::read(
        repo()
            .join("crates/mesh/tests/fixtures/ict_head")
            .join(name),
    )
    .unwrap()
}

#[test]
fn the_asset_holds_the_whole_head_and_its_arkit_shapes() {
    let head = head();
    assert_eq!(head.vertex_count(), 26_719);
    assert_eq!(head.expressions.len(), 53);
    assert_eq!(head.landmarks.triangles.len(), 468);
    assert!(head.identities.len() >= 20);
    for name in [
        "jawOpen",
        "mouthClose",
        "mouthFunnel",
        "mouthPucker",
        "mouthSmile_L",
        "eyeBlink_R",
    ] {
        assert!(head.expression_index(name).is_some(), "{name} missing");
    }
    assert_eq!(head.part("teeth"), Some(17_039..=21_450));
    assert_eq!(head.triangle_material.len(), head.mesh.faces.len());
    assert!(head.materials.iter().any(|m| m.name == "M_Teeth"));
}

#[test]
fn shapes_and_landmarks_match_numpy() {
    let head = head();
    let mut weights =
        hava_io::NpzReader::open(repo().join("crates/mesh/tests/fixtures/ict_head/weights.npz"))
            .unwrap();
    let identity = weights.read("identity").unwrap();
    let expression = weights.read("expression").unwrap();
    let (n_id, n_ex) = (identity.shape()[1], expression.shape()[1]);
    let identity = identity.to_f32_vec().unwrap();
    let expression = expression.to_f32_vec().unwrap();
    let ids = fixture("vertex_ids.npy").to_i64_vec().unwrap();
    let want_vertices = fixture("vertices.npy").to_f64_vec().unwrap();
    let want_landmarks = fixture("landmarks.npy").to_f64_vec().unwrap();
    for case in 0..2 {
        let mut v = head
            .identity_shape(&identity[case * n_id..(case + 1) * n_id])
            .unwrap();
        head.add_expression(&mut v, &expression[case * n_ex..(case + 1) * n_ex])
            .unwrap();
        let mut worst = 0.0f64;
        for (i, &id) in ids.iter().enumerate() {
            for k in 0..3 {
                let want = want_vertices[(case * ids.len() + i) * 3 + k];
                worst = worst.max((f64::from(v[id as usize][k]) - want).abs());
            }
        }
        assert!(
            worst < 2e-6,
            "case {case}: vertices differ from numpy by {worst:e} m"
        );
        let lm = head.landmarks(&v);
        let mut worst = 0.0f64;
        for (i, p) in lm.iter().enumerate() {
            for k in 0..3 {
                worst =
                    worst.max((f64::from(p[k]) - want_landmarks[(case * 468 + i) * 3 + k]).abs());
            }
        }
        assert!(
            worst < 2e-6,
            "case {case}: landmarks differ from numpy by {worst:e} m"
        );
    }
}

/// The correspondence fit's check, redone on the shipped asset: the default face's 68-point
/// subset, sampled on ICT's neutral head, against ICT's own 68 landmark vertices.
#[test]
fn the_default_faces_68_points_land_on_icts_landmarks() {
    let head = head();
    let lm = head.landmarks(&head.mesh.vertices);
    let dist_mm: Vec<f64> = head
        .mediapipe68
        .iter()
        .zip(&head.multipie68)
        .map(|(pair, &ict)| {
            let q = head.mesh.vertices[ict as usize];
            let p: [f32; 3] =
                std::array::from_fn(|k| 0.5 * (lm[pair[0] as usize][k] + lm[pair[1] as usize][k]));
            (0..3)
                .map(|k| f64::from(p[k] - q[k]).powi(2))
                .sum::<f64>()
                .sqrt()
                * 1000.0
        })
        .collect();
    let worst = |r: std::ops::Range<usize>| dist_mm[r].iter().copied().fold(0.0, f64::max);
    // Contour points are silhouettes in a 68-point markup, the rest fixed skin points.
    assert!(worst(0..17) < 4.0, "contour {:.2} mm", worst(0..17));
    assert!(worst(17..68) < 1.5, "inner points {:.2} mm", worst(17..68));
}

/// The lips' landmarks follow ICT's mouth shapes the way the shapes' names say.
#[test]
fn mouth_shapes_move_the_default_faces_lips() {
    let head = head();
    let measure = |name: &str, w: f32| -> (f32, f32) {
        let mut weights = vec![0.0; head.expressions.len()];
        if !name.is_empty() {
            weights[head.expression_index(name).unwrap()] = w;
        }
        let mut v = head.mesh.vertices.clone();
        head.add_expression(&mut v, &weights).unwrap();
        let lm = head.landmarks(&v);
        let gap = (lm[13][1] - lm[14][1]) * 1000.0;
        let width = (0..3)
            .map(|k| (lm[61][k] - lm[291][k]).powi(2))
            .sum::<f32>()
            .sqrt()
            * 1000.0;
        (gap, width)
    };
    let (gap0, width0) = measure("", 0.0);
    assert!(gap0.abs() < 2.0, "neutral lips {gap0:.1} mm apart");
    let (gap, _) = measure("jawOpen", 1.0);
    assert!(gap > 25.0, "jawOpen opens the lips to {gap:.1} mm");
    let (_, width) = measure("mouthPucker", 1.0);
    assert!(
        width < width0 - 6.0,
        "mouthPucker narrows {width0:.1} -> {width:.1} mm"
    );
    let (_, width) = measure("mouthSmile_L", 1.0);
    assert!(
        width > width0 + 5.0,
        "mouthSmile_L widens {width0:.1} -> {width:.1} mm"
    );
}

fn copy_asset(to: &Path) {
    for name in ["ict_head.npz", "ict_head.json"] {
        std::fs::copy(repo().join("assets/ict").join(name), to.join(name)).unwrap();
    }
}

#[test]
fn bad_head_files_are_refused_with_their_name() {
    let dir = tempfile::tempdir().unwrap();
    copy_asset(dir.path());
    let npz = dir.path().join("ict_head.npz");
    let bytes = std::fs::read(&npz).unwrap();
    std::fs::write(&npz, &bytes[..bytes.len() / 3]).unwrap();
    let err = BlendshapeHead::load(dir.path()).unwrap_err().to_string();
    assert!(err.contains("ict_head.npz"), "{err}");

    let dir = tempfile::tempdir().unwrap();
    copy_asset(dir.path());
    std::fs::remove_file(dir.path().join("ict_head.json")).unwrap();
    let err = BlendshapeHead::load(dir.path()).unwrap_err().to_string();
    assert!(err.contains("ict_head.json"), "{err}");

    // Metadata that promises more expressions than the arrays hold.
    let dir = tempfile::tempdir().unwrap();
    copy_asset(dir.path());
    let json = dir.path().join("ict_head.json");
    let text = std::fs::read_to_string(&json).unwrap();
    std::fs::write(
        &json,
        text.replacen("\"browDown_L\",", "\"browDown_L\", \"extra\",", 1),
    )
    .unwrap();
    let err = BlendshapeHead::load(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("ict_head.npz") && err.contains("expression_offsets"),
        "{err}"
    );
}

/// What exporters and previews draw: every vertex, every triangle but the eye overlays.
#[test]
fn the_drawn_mesh_leaves_out_only_the_overlays() {
    let head = head();
    let drawn = head.drawn_mesh();
    assert_eq!(drawn.vertices, head.mesh.vertices);
    let overlay_triangles = head
        .triangle_material
        .iter()
        .filter(|&&m| head.is_overlay(usize::from(m)))
        .count();
    assert!(overlay_triangles > 0);
    assert_eq!(drawn.faces.len() + overlay_triangles, head.mesh.faces.len());
    let names: Vec<&str> = (0..head.materials.len())
        .filter(|&m| head.is_overlay(m))
        .map(|m| head.materials[m].name.as_str())
        .collect();
    assert_eq!(names, ["M_EyeBlend", "M_EyeOcclusion", "M_LacrimalFluid"]);
    drawn.validate().unwrap();
}
