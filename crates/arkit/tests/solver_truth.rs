//! The ARKit solver against known truth: landmark motion made by driving the ICT head
//! (assets/ict) with known weights, on a head of another identity, seen through another
//! similarity (rotated, scaled, moved), must give back those weights and landmarks.

use std::path::PathBuf;

use hava_arkit::{ARKIT_COUNT, ARKIT_NAMES, ArkitSolver, SolverOptions, arkit_index, head_weights};
use hava_mesh::BlendshapeHead;
use hava_pose::Rotation;

fn head() -> BlendshapeHead {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/ict");
    BlendshapeHead::load(&dir).expect("assets/ict loads")
}

/// The speech shapes the synthetic corpus and a talking avatar move, each a smooth
/// non-negative wave of its own period; mouthClose only while the jaw is open (as ARKit
/// defines it).
const SPEECH: [&str; 14] = [
    "jawOpen",
    "mouthFunnel",
    "mouthPucker",
    "mouthStretchLeft",
    "mouthStretchRight",
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthRollLower",
    "mouthUpperUpLeft",
    "mouthLowerDownRight",
    "mouthPressLeft",
    "eyeBlinkLeft",
    "eyeBlinkRight",
    "browInnerUp",
];

fn truth(frames: usize) -> Vec<[f32; ARKIT_COUNT]> {
    (0..frames)
        .map(|t| {
            let mut w = [0.0f32; ARKIT_COUNT];
            for (k, name) in SPEECH.iter().enumerate() {
                let phase = t as f32 * (0.11 + 0.037 * k as f32) + k as f32;
                w[arkit_index(name).unwrap()] = (0.8 * phase.sin()).max(0.0);
            }
            let jaw = w[arkit_index("jawOpen").unwrap()];
            w[arkit_index("mouthClose").unwrap()] =
                0.5 * jaw * (0.5 + 0.5 * (t as f32 * 0.07).cos());
            w
        })
        .collect()
}

struct Scene {
    head: BlendshapeHead,
    identity: Vec<f32>,
    rotation: [[f64; 3]; 3],
    scale: f64,
    offset: [f64; 3],
}

impl Scene {
    fn new() -> Self {
        let head = head();
        let identity: Vec<f32> = (0..head.identities.len())
            .map(|k| 1.2 * ((k as f32 * 1.7).sin()) / (1.0 + 0.1 * k as f32))
            .collect();
        Self {
            head,
            identity,
            rotation: Rotation::from_rotvec([0.12, -0.2, 0.05]).to_matrix(),
            scale: 0.93,
            offset: [0.01, -0.02, 0.3],
        }
    }

    /// The 468 landmarks of the scene's identity wearing `arkit`, in the scene's frame.
    fn landmarks(&self, arkit: &[f32; ARKIT_COUNT]) -> Vec<[f32; 3]> {
        let mut v = self.head.identity_shape(&self.identity).unwrap();
        self.head
            .add_expression(&mut v, &head_weights(&self.head, arkit))
            .unwrap();
        self.head
            .landmarks(&v)
            .iter()
            .map(|p| {
                std::array::from_fn(|r| {
                    (self.scale
                        * (0..3)
                            .map(|c| self.rotation[r][c] * f64::from(p[c]))
                            .sum::<f64>()
                        + self.offset[r]) as f32
                })
            })
            .collect()
    }
}

fn rms_mm(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    let s: f64 = a
        .iter()
        .zip(b)
        .map(|(p, q)| (0..3).map(|k| f64::from(p[k] - q[k]).powi(2)).sum::<f64>())
        .sum();
    (s / a.len() as f64).sqrt() * 1000.0
}

#[test]
fn solver_recovers_known_weights_on_another_identity_and_frame() {
    let scene = Scene::new();
    let template = scene.landmarks(&[0.0; ARKIT_COUNT]);
    let solver = ArkitSolver::fit(&scene.head, &template, SolverOptions::default()).unwrap();
    // The template is an ICT identity: identity modes alone explain it, with no expression.
    assert!(
        solver.rest_rms_mm() < 0.3,
        "rest rms {:.3} mm",
        solver.rest_rms_mm()
    );
    let rest = solver.rest_weights();
    assert!(rest.iter().all(|&w| w < 0.05), "rest weights {rest:?}");

    let truth = truth(240);
    let frames: Vec<Vec<[f32; 3]>> = truth.iter().map(|w| scene.landmarks(w)).collect();
    let solved = solver.solve(&frames).unwrap();
    let mut recon = 0.0f64;
    let mut err = [0.0f64; ARKIT_COUNT];
    for ((frame, w), s) in frames.iter().zip(&truth).zip(&solved) {
        recon = recon.max(rms_mm(frame, &solver.reconstruct(s)));
        for a in 0..ARKIT_COUNT {
            err[a] += f64::from((w[a] - s[a]).abs()) / truth.len() as f64;
        }
    }
    let speech_mae: f64 = SPEECH
        .iter()
        .map(|n| err[arkit_index(n).unwrap()])
        .sum::<f64>()
        / SPEECH.len() as f64;
    let worst = (0..ARKIT_COUNT)
        .max_by(|&a, &b| err[a].total_cmp(&err[b]))
        .unwrap();
    eprintln!(
        "reconstruction rms (worst frame) {recon:.3} mm; speech-shape weight MAE {speech_mae:.4}; worst shape {} MAE {:.4}; jawOpen {:.4}",
        ARKIT_NAMES[worst],
        err[worst],
        err[arkit_index("jawOpen").unwrap()]
    );
    assert!(recon < 0.15, "worst frame reconstruction {recon:.3} mm");
    assert!(err[arkit_index("jawOpen").unwrap()] < 0.02);
    assert!(
        speech_mae < 0.015,
        "speech-shape weight MAE {speech_mae:.4}"
    );
    assert!(
        err[worst] < 0.05,
        "{} MAE {:.4}",
        ARKIT_NAMES[worst],
        err[worst]
    );
}

#[test]
fn solver_rejects_mismatched_frames() {
    let scene = Scene::new();
    let template = scene.landmarks(&[0.0; ARKIT_COUNT]);
    let solver = ArkitSolver::fit(&scene.head, &template, SolverOptions::default()).unwrap();
    let short = vec![template[..400].to_vec()];
    let err = solver.solve(&short).unwrap_err().to_string();
    assert!(err.contains("400 vertices"), "{err}");
    let mut bad = template.clone();
    bad[3][1] = f32::NAN;
    let err = solver.solve(&[bad]).unwrap_err().to_string();
    assert!(err.contains("non-finite"), "{err}");
    assert!(ArkitSolver::fit(&scene.head, &template[..10], SolverOptions::default()).is_err());
}

/// The default face (assets/face) is not an ICT identity: identity modes explain most of
/// it, and its parted lips are a little jawOpen, the rest's only expression.
#[test]
fn the_default_face_rests_with_its_lips_parted() {
    let head = head();
    let obj =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/face/canonical_face.obj");
    let face = hava_mesh::Mesh::load(&obj).unwrap();
    let solver = ArkitSolver::fit(&head, &face.vertices, SolverOptions::default()).unwrap();
    let rest = solver.rest_weights();
    let jaw = rest[arkit_index("jawOpen").unwrap()];
    eprintln!(
        "default face: rest fit {:.2} mm rms, rest jawOpen {jaw:.3}",
        solver.rest_rms_mm()
    );
    assert!(
        solver.rest_rms_mm() < 3.5,
        "rest fit {:.2} mm",
        solver.rest_rms_mm()
    );
    assert!((0.05..0.4).contains(&jaw), "rest jawOpen {jaw}");
    let others = (0..ARKIT_COUNT).filter(|&a| a != arkit_index("jawOpen").unwrap());
    assert!(others.into_iter().all(|a| rest[a] == 0.0), "rest {rest:?}");
    // Its own rest solves to its rest weights.
    let solved = solver.solve(std::slice::from_ref(&face.vertices)).unwrap();
    let worst = (0..ARKIT_COUNT)
        .map(|a| (solved[0][a] - rest[a]).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst < 0.02,
        "rest frame solves {worst} away from the rest weights"
    );
}

/// Chunked animation solves frame by frame: the stream gives the whole solve's weights.
#[test]
fn streamed_solve_equals_the_whole_solve() {
    let scene = Scene::new();
    let template = scene.landmarks(&[0.0; ARKIT_COUNT]);
    let frames: Vec<Vec<[f32; 3]>> = truth(20).iter().map(|w| scene.landmarks(w)).collect();
    let solver = ArkitSolver::fit(&scene.head, &template, SolverOptions::default()).unwrap();
    let whole = solver.solve(&frames).unwrap();
    let mut stream = solver.stream();
    for (t, frame) in frames.iter().enumerate() {
        assert_eq!(stream.next_frame(frame).unwrap(), whole[t], "frame {t}");
    }
}

#[test]
fn negative_or_non_finite_solver_options_are_refused() {
    let scene = Scene::new();
    let template = scene.landmarks(&[0.0; ARKIT_COUNT]);
    for options in [
        SolverOptions {
            lip_weight: -1.0,
            ..SolverOptions::default()
        },
        SolverOptions {
            l2: f64::NAN,
            ..SolverOptions::default()
        },
    ] {
        let err = ArkitSolver::fit(&scene.head, &template, options)
            .unwrap_err()
            .to_string();
        assert!(err.contains("must be a finite number"), "{err}");
    }
}

/// Motion the basis cannot express exactly (the mouth narrowed sideways without the rest
/// of ICT's pucker) is fitted closer at the lips when they weigh more: the lip weight does
/// what it claims.
#[test]
fn the_lip_weight_fits_the_mouth_closer() {
    let scene = Scene::new();
    let template = scene.landmarks(&[0.0; ARKIT_COUNT]);
    let (left, right) = (61usize, 291usize);
    // Every landmark within 25 mm of the mouth's centre pulled 20% toward it along the
    // corner-to-corner axis.
    let centre: [f32; 3] = std::array::from_fn(|k| 0.5 * (template[left][k] + template[right][k]));
    let across: [f32; 3] = std::array::from_fn(|k| template[left][k] - template[right][k]);
    let norm = across.iter().map(|a| a * a).sum::<f32>().sqrt();
    let across = across.map(|a| a / norm);
    let narrowed: Vec<[f32; 3]> = template
        .iter()
        .map(|p| {
            let d: [f32; 3] = std::array::from_fn(|k| p[k] - centre[k]);
            if d.iter().map(|x| x * x).sum::<f32>().sqrt() > 0.025 {
                return *p;
            }
            let along: f32 = (0..3).map(|k| d[k] * across[k]).sum();
            std::array::from_fn(|k| p[k] - 0.2 * along * across[k])
        })
        .collect();
    let width = |p: &[[f32; 3]]| -> f32 {
        (0..3)
            .map(|k| (p[left][k] - p[right][k]).powi(2))
            .sum::<f32>()
            .sqrt()
    };
    let fitted_width = |lip_weight: f64| {
        let options = SolverOptions {
            lip_weight,
            temporal: 0.0,
            ..SolverOptions::default()
        };
        let solver = ArkitSolver::fit(&scene.head, &template, options).unwrap();
        let w = solver.solve(std::slice::from_ref(&narrowed)).unwrap();
        width(&solver.reconstruct(&w[0]))
    };
    let target = width(&narrowed);
    let (plain, weighted) = (fitted_width(1.0), fitted_width(10.0));
    eprintln!(
        "mouth width: template {:.1} mm, target {:.1}, plain fit {:.1}, lip-weighted {:.1}",
        1000.0 * width(&template),
        1000.0 * target,
        1000.0 * plain,
        1000.0 * weighted
    );
    assert!(
        (weighted - target).abs() < (plain - target).abs(),
        "lip weight 10: {weighted} vs plain {plain}, target {target}"
    );
}
