//! The corpus driven through the ICT head (assets/ict): its frames are the head's ARKit
//! shapes at the default face's landmarks, so the ARKit solver gives back the weights saved
//! beside them; bilabials close the lips, open vowels open them, rounding narrows the
//! mouth; each subject is another real head shape. Needs espeak-ng (skips loudly without;
//! fails under HAVA_REQUIRE_TOOLS).

use std::path::{Path, PathBuf};

mod common;

use common::espeak_ok;
use hava_arkit::{ARKIT_COUNT, ArkitSolver, SolverOptions, arkit_index};
use hava_mesh::BlendshapeHead;
use hava_synth::ict::{IctFaces, Style, arkit_weights};
use hava_synth::motion::FaceControls;
use hava_synth::{SynthOptions, Viseme, generate};

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

fn head() -> BlendshapeHead {
    BlendshapeHead::load(&assets().join("ict/ict_head.npz")).unwrap()
}

fn face() -> hava_mesh::Mesh {
    hava_mesh::Mesh::load(assets().join("face/canonical_face.obj")).unwrap()
}

fn weight(w: &[f32; ARKIT_COUNT], name: &str) -> f32 {
    w[arkit_index(name).unwrap()]
}

#[test]
fn the_viseme_table_gives_each_sound_its_shapes() {
    let controls = |viseme: Viseme| FaceControls {
        viseme,
        blink: 0.0,
        brow: 0.0,
    };
    let rest = 0.13;
    let pause = arkit_weights(&controls(Viseme::default()), rest, Style::default());
    assert_eq!(weight(&pause, "jawOpen"), rest as f32);
    assert!(
        pause
            .iter()
            .enumerate()
            .all(|(a, &w)| w == 0.0 || a == arkit_index("jawOpen").unwrap())
    );
    let m = arkit_weights(
        &controls(Viseme {
            jaw: 0.1,
            close: 1.0,
            ..Viseme::default()
        }),
        rest,
        Style::default(),
    );
    // ARKit's mouthClose closes the lips over the jaw's opening.
    assert_eq!(weight(&m, "mouthClose"), weight(&m, "jawOpen"));
    let u = arkit_weights(
        &controls(Viseme {
            jaw: 0.15,
            round: 1.0,
            ..Viseme::default()
        }),
        rest,
        Style::default(),
    );
    assert!(weight(&u, "mouthPucker") > 0.8 && weight(&u, "mouthStretchLeft") == 0.0);
    let a = arkit_weights(
        &controls(Viseme {
            jaw: 0.9,
            spread: 0.2,
            ..Viseme::default()
        }),
        rest,
        Style::default(),
    );
    assert!(weight(&a, "jawOpen") > 0.4 && weight(&a, "mouthClose") == 0.0);
    let wide = arkit_weights(
        &controls(Viseme {
            jaw: 0.9,
            ..Viseme::default()
        }),
        rest,
        Style {
            jaw: 1.15,
            ..Style::default()
        },
    );
    assert!(
        weight(&wide, "jawOpen") > weight(&a, "jawOpen"),
        "a subject's style scales it"
    );
}

/// Subjects are different heads, each resting with the default face's parted lips.
#[test]
fn subjects_are_ict_identities_resting_like_the_template() {
    let template = face();
    let faces = IctFaces::new(head(), &template.vertices, 0.001).unwrap();
    assert!(
        (faces.rest_jaw() - 0.134).abs() < 0.01,
        "rest jawOpen {}",
        faces.rest_jaw()
    );
    let (a, _) = faces.subject(1, 0).unwrap();
    let (b, _) = faces.subject(1, 1).unwrap();
    let (a2, _) = faces.subject(1, 0).unwrap();
    assert_eq!(a, a2, "seeded");
    let rms = |x: &[[f32; 3]], y: &[[f32; 3]]| -> f32 {
        let s: f32 = x
            .iter()
            .zip(y)
            .map(|(p, q)| (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f32>())
            .sum();
        (s / x.len() as f32).sqrt() * 1000.0
    };
    let between = rms(&a, &b);
    let to_template = rms(&a, &template.vertices);
    eprintln!(
        "subject 0 vs 1: {between:.1} mm rms; subject 0 vs the default face {to_template:.1} mm"
    );
    assert!(between > 1.0 && between < 15.0, "{between}");
    assert!(
        to_template < 15.0,
        "laid onto the template's frame: {to_template}"
    );
    for t in [&a, &b] {
        let gap = (t[13][1] - t[14][1]) * 1000.0;
        assert!((2.5..8.0).contains(&gap), "rest gap {gap} mm");
    }
}

#[test]
fn the_ict_corpus_saves_weights_the_solver_gives_back() {
    if !espeak_ok() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("corpus");
    let mut o = SynthOptions::new(
        assets().join("face/canonical_face.obj"),
        assets().join("face/rig.toml"),
        &out,
    );
    o.voices = vec!["en-us".into()];
    o.sentences = 2;
    o.seed = 3;
    o.ict_head = Some(assets().join("ict/ict_head.npz"));
    generate(&o, &()).unwrap();
    let id = "Synth_01_en-us_sentence01";
    let frames =
        hava_io::NpyArray::read(out.join("vertices_npy").join(format!("{id}.npy"))).unwrap();
    let weights = hava_io::NpyArray::read(out.join("arkit_npy").join(format!("{id}.npy"))).unwrap();
    let t = frames.shape()[0];
    assert_eq!(weights.shape(), [t, ARKIT_COUNT]);
    let weights: Vec<[f32; ARKIT_COUNT]> = weights
        .to_f32_vec()
        .unwrap()
        .chunks_exact(ARKIT_COUNT)
        .map(|w| w.try_into().unwrap())
        .collect();
    assert!(weights.iter().flatten().all(|w| (0.0..=1.0).contains(w)));
    let frames: Vec<Vec<[f32; 3]>> = frames
        .to_f32_vec()
        .unwrap()
        .chunks_exact(468 * 3)
        .map(|f| f.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect())
        .collect();
    let gaps: Vec<f32> = frames
        .iter()
        .map(|f| (f[13][1] - f[14][1]) * 1000.0)
        .collect();
    let closed = gaps.iter().filter(|&&g| g < 1.0).count();
    let widest = gaps.iter().copied().fold(f32::MIN, f32::max);
    eprintln!("{t} frames: {closed} with the lips closed, widest gap {widest:.1} mm");
    assert!(closed > 0 && widest > 8.0);

    // The solver, fitted to the subject's own template, gives back the weights (metres).
    let templates = hava_io::pickle::read(out.join("templates.pkl")).unwrap();
    let template: Vec<[f32; 3]> = templates
        .get("Synth_01_en-us")
        .and_then(|v| v.as_array())
        .unwrap()
        .to_f32_vec()
        .unwrap()
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    let solver = ArkitSolver::fit(&head(), &template, SolverOptions::default()).unwrap();
    let solved = solver.solve(&frames).unwrap();
    let mut worst = (0.0f32, "");
    for name in [
        "jawOpen",
        "mouthClose",
        "mouthPucker",
        "mouthFunnel",
        "mouthStretchLeft",
        "mouthSmileRight",
        "eyeBlinkLeft",
    ] {
        let a = arkit_index(name).unwrap();
        let mae = solved
            .iter()
            .zip(&weights)
            .map(|(s, w)| (s[a] - w[a]).abs())
            .sum::<f32>()
            / t as f32;
        if mae > worst.0 {
            worst = (mae, name);
        }
    }
    eprintln!(
        "solver vs the saved weights: worst speech shape {} MAE {:.4}",
        worst.1, worst.0
    );
    assert!(worst.0 < 0.05, "{worst:?}");
}
