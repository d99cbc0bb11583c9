//! hava-pose against scipy.spatial.transform / scipy.linalg.polar / scipy.ndimage, through
//! the fixtures `scripts/fixtures/pose_scipy.py` writes.

use std::path::PathBuf;

use hava_pose::{
    Boundary, EulerConvention, GaussianSmoothing, PoseRig, PoseTrack, Rotation, Similarity,
    apply_pose, nearest_rotation,
};
use hava_testkit::max_abs_diff;
use serde::Deserialize;

fn load<T: for<'de> Deserialize<'de>>(name: &str) -> T {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/pose_scipy")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (run `python3 scripts/fixtures/pose_scipy.py` from the repo root)",
            path.display()
        )
    });
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

const TOL: f64 = 1e-9;

fn assert_close(actual: &[f64], expected: &[f64], tol: f64, what: &str) {
    assert_eq!(actual.len(), expected.len(), "{what}: length");
    for (i, (a, e)) in actual.iter().zip(expected).enumerate() {
        assert!(
            (a - e).abs() <= tol,
            "{what}[{i}]: {a} vs scipy {e} (|diff| {:e} > {tol:e})",
            (a - e).abs()
        );
    }
}

/// Rotation vectors are unique except at exactly pi, where `v` and `-v` are the same.
fn assert_rotvec(actual: [f64; 3], expected: [f64; 3], what: &str) {
    let near_pi = norm(expected) > std::f64::consts::PI - 1e-6;
    let direct = max_abs_diff(&actual, &expected);
    let flipped = max_abs_diff(&actual, &expected.map(|c| -c));
    let err = if near_pi { direct.min(flipped) } else { direct };
    assert!(
        err <= TOL,
        "{what}: {actual:?} vs scipy {expected:?} (err {err:e})"
    );
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[derive(Deserialize)]
struct Conversions {
    rotvecs: Vec<[f64; 3]>,
    matrices: Vec<[[f64; 3]; 3]>,
    quats_xyzw: Vec<[f64; 4]>,
    rotvecs_from_matrix: Vec<[f64; 3]>,
    other_rotvecs: Vec<[f64; 3]>,
    composed_rotvecs: Vec<[f64; 3]>,
    inverse_rotvecs: Vec<[f64; 3]>,
    geodesic: Vec<f64>,
}

#[test]
fn rotvec_matrix_quaternion_conversions_match_scipy() {
    let f: Conversions = load("conversions.json");
    for (i, v) in f.rotvecs.iter().enumerate() {
        let r = Rotation::from_rotvec(*v);
        assert_close(
            r.to_matrix().as_flattened(),
            f.matrices[i].as_flattened(),
            TOL,
            &format!("as_matrix of rotvec {i} {v:?}"),
        );
        let q = r.to_quat_xyzw();
        let e = f.quats_xyzw[i];
        // At exactly pi (w = 0) the canonical sign hangs on rounding of w.
        let err = if e[3].abs() < 1e-12 {
            max_abs_diff(&q, &e).min(max_abs_diff(&q, &e.map(|c| -c)))
        } else {
            max_abs_diff(&q, &e)
        };
        assert!(err <= TOL, "as_quat {i}: {q:?} vs {e:?}");
        let back = Rotation::from_matrix(f.matrices[i]).unwrap().to_rotvec();
        assert_rotvec(
            back,
            f.rotvecs_from_matrix[i],
            &format!("matrix -> rotvec {i}"),
        );
        let from_q = Rotation::from_quat_xyzw(e).unwrap().to_rotvec();
        assert_rotvec(
            from_q,
            f.rotvecs_from_matrix[i],
            &format!("quat -> rotvec {i}"),
        );
    }
}

#[test]
fn compose_inverse_and_geodesic_match_scipy() {
    let f: Conversions = load("conversions.json");
    for i in 0..f.rotvecs.len() {
        let a = Rotation::from_rotvec(f.rotvecs[i]);
        let b = Rotation::from_rotvec(f.other_rotvecs[i]);
        assert_rotvec(
            (a * b).to_rotvec(),
            f.composed_rotvecs[i],
            &format!("a * b {i}"),
        );
        assert_rotvec(
            a.inverse().to_rotvec(),
            f.inverse_rotvecs[i],
            &format!("inv {i}"),
        );
        assert_close(
            &[a.angle_to(&b)],
            &[f.geodesic[i]],
            TOL,
            &format!("geodesic {i}"),
        );
    }
}

#[derive(Deserialize)]
struct EulerCase {
    seq: String,
    angles_deg: Vec<[f64; 3]>,
    matrices: Vec<[[f64; 3]; 3]>,
    other_rotvecs: Vec<[f64; 3]>,
    other_euler_deg: Vec<[f64; 3]>,
}

#[derive(Deserialize)]
struct OpenFace {
    angles_rad: Vec<[f64; 3]>,
    matrices: Vec<[[f64; 3]; 3]>,
    #[serde(rename = "scipy_XYZ_matrices")]
    scipy_xyz_matrices: Vec<[[f64; 3]; 3]>,
}

#[derive(Deserialize)]
struct EulerFixture {
    cases: Vec<EulerCase>,
    openface: OpenFace,
}

/// Difference of two angles in degrees, modulo 360.
fn angle_diff_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

#[test]
fn euler_conversions_match_scipy_for_every_convention() {
    let f: EulerFixture = load("euler.json");
    for case in &f.cases {
        let conv = EulerConvention::parse(&case.seq).unwrap();
        assert_eq!(conv.to_string(), case.seq);
        for (i, angles) in case.angles_deg.iter().enumerate() {
            let r = Rotation::from_euler_degrees(conv, *angles);
            assert_close(
                r.to_matrix().as_flattened(),
                case.matrices[i].as_flattened(),
                TOL,
                &format!("from_euler({}, {angles:?})", case.seq),
            );
            // Inside scipy's output ranges, as_euler returns the angles it was built from.
            let back = r.to_euler_degrees(conv);
            for k in 0..3 {
                assert!(
                    angle_diff_deg(back[k], angles[k]) < 1e-7,
                    "{}: {angles:?} -> {back:?}",
                    case.seq
                );
            }
        }
        for (i, v) in case.other_rotvecs.iter().enumerate() {
            let got = Rotation::from_rotvec(*v).to_euler_degrees(conv);
            let want = case.other_euler_deg[i];
            for k in 0..3 {
                assert!(
                    angle_diff_deg(got[k], want[k]) < 1e-7,
                    "as_euler({}) of {v:?}: {got:?} vs scipy {want:?}",
                    case.seq
                );
            }
        }
    }
}

#[test]
fn openface_convention_is_rx_ry_rz() {
    let f: EulerFixture = load("euler.json");
    for (i, a) in f.openface.angles_rad.iter().enumerate() {
        let m = Rotation::from_euler(EulerConvention::OPENFACE, *a).to_matrix();
        let what = format!("OpenFace {a:?}");
        assert_close(
            m.as_flattened(),
            f.openface.matrices[i].as_flattened(),
            TOL,
            &what,
        );
        assert_close(
            m.as_flattened(),
            f.openface.scipy_xyz_matrices[i].as_flattened(),
            TOL,
            &what,
        );
    }
    let track =
        PoseTrack::from_euler_radians(&f.openface.angles_rad, EulerConvention::OPENFACE, 30.0)
            .unwrap();
    for (i, m) in f.openface.matrices.iter().enumerate() {
        assert_close(
            track.rotation(i).to_matrix().as_flattened(),
            m.as_flattened(),
            TOL,
            "track from OpenFace angles",
        );
    }
    let degrees: Vec<[f64; 3]> = f
        .openface
        .angles_rad
        .iter()
        .map(|a| a.map(f64::to_degrees))
        .collect();
    let track_deg =
        PoseTrack::from_euler_degrees(&degrees, EulerConvention::OPENFACE, 30.0).unwrap();
    for i in 0..track.len() {
        assert!(track.rotation(i).angle_to(&track_deg.rotation(i)) < 1e-12);
    }
}

#[derive(Deserialize)]
struct SlerpFixture {
    key_rotvecs: Vec<[f64; 3]>,
    times: Vec<f64>,
    slerp_rotvecs: Vec<[f64; 3]>,
    track_fps: f64,
    track_rotvecs: Vec<[f64; 3]>,
    resample_fps: f64,
    resampled_rotvecs: Vec<[f64; 3]>,
}

#[test]
fn slerp_matches_scipy() {
    let f: SlerpFixture = load("slerp.json");
    let a = Rotation::from_rotvec(f.key_rotvecs[0]);
    let b = Rotation::from_rotvec(f.key_rotvecs[1]);
    for (t, want) in f.times.iter().zip(&f.slerp_rotvecs) {
        assert_rotvec(a.slerp(&b, *t).to_rotvec(), *want, &format!("slerp t={t}"));
    }
}

#[test]
fn resampling_matches_scipy_slerp_over_frame_times() {
    let f: SlerpFixture = load("slerp.json");
    let track = PoseTrack::new(f.track_rotvecs.clone(), f.track_fps).unwrap();
    let resampled = track.resample(f.resample_fps).unwrap();
    assert_eq!(resampled.len(), f.resampled_rotvecs.len());
    assert_eq!(resampled.fps(), f.resample_fps);
    for (i, (got, want)) in resampled
        .rotvecs()
        .iter()
        .zip(&f.resampled_rotvecs)
        .enumerate()
    {
        assert_rotvec(*got, *want, &format!("resampled frame {i}"));
    }
}

#[derive(Deserialize)]
struct Orthonormal {
    noisy: Vec<[[f64; 3]; 3]>,
    polar_u: Vec<[[f64; 3]; 3]>,
    scipy_from_matrix_rotvecs: Vec<[f64; 3]>,
    transforms: Vec<[[f64; 4]; 4]>,
    transform_rotvecs: Vec<[f64; 3]>,
    transform_scales: Vec<f64>,
}

#[test]
fn nearest_rotation_is_the_polar_factor() {
    let f: Orthonormal = load("orthonormal.json");
    for (i, m) in f.noisy.iter().enumerate() {
        let u = nearest_rotation(*m).unwrap();
        assert_close(
            u.as_flattened(),
            f.polar_u[i].as_flattened(),
            TOL,
            &format!("polar {i}"),
        );
        let r = Rotation::from_matrix(*m).unwrap();
        assert_rotvec(
            r.to_rotvec(),
            f.scipy_from_matrix_rotvecs[i],
            &format!("from_matrix {i}"),
        );
    }
    let track = PoseTrack::from_matrices(&f.noisy, 60.0).unwrap();
    for (i, want) in f.scipy_from_matrix_rotvecs.iter().enumerate() {
        assert_rotvec(track.rotvecs()[i], *want, &format!("from_matrices {i}"));
    }
}

#[test]
fn similarity_transform_decomposition() {
    let f: Orthonormal = load("orthonormal.json");
    for (i, m) in f.transforms.iter().enumerate() {
        let s = Similarity::from_matrix4(*m).unwrap();
        assert_rotvec(
            s.rotation.to_rotvec(),
            f.transform_rotvecs[i],
            &format!("rotation {i}"),
        );
        assert_close(
            &[s.scale],
            &[f.transform_scales[i]],
            1e-9 * f.transform_scales[i],
            "scale",
        );
        assert_close(
            &s.translation,
            &[m[0][3], m[1][3], m[2][3]],
            0.0,
            "translation",
        );
    }
}

#[derive(Deserialize)]
struct Smoothed {
    #[serde(rename = "Reflect")]
    reflect: Vec<[f64; 3]>,
    #[serde(rename = "Nearest")]
    nearest: Vec<[f64; 3]>,
    #[serde(rename = "Mirror")]
    mirror: Vec<[f64; 3]>,
}

#[derive(Deserialize)]
struct SmoothingFixture {
    sigma: f64,
    window: usize,
    kernel: Vec<f64>,
    track: Vec<[f64; 3]>,
    smoothed: Smoothed,
    short_track: Vec<[f64; 3]>,
    short_smoothed: Smoothed,
    big_track: Vec<[f64; 3]>,
    big_smoothed: Vec<[f64; 3]>,
    sigma2: f64,
    window2: usize,
    smoothed2_nearest: Vec<[f64; 3]>,
}

fn check_smoothing(
    track: &[[f64; 3]],
    smoothing: GaussianSmoothing,
    want: &[[f64; 3]],
    what: &str,
) {
    let got = PoseTrack::new(track.to_vec(), 30.0)
        .unwrap()
        .smoothed(&smoothing);
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.rotvecs().iter().zip(want).enumerate() {
        assert_close(g, w, TOL, &format!("{what} frame {i}"));
    }
}

#[test]
fn paper_kernel_matches_scipy_gaussian() {
    let f: SmoothingFixture = load("smoothing.json");
    let paper = GaussianSmoothing::paper();
    assert_eq!((paper.sigma(), paper.window()), (f.sigma, f.window));
    assert_close(&paper.kernel(), &f.kernel, 1e-15, "kernel");
}

#[test]
fn smoothing_matches_scipy_convolution_in_every_boundary_mode() {
    let f: SmoothingFixture = load("smoothing.json");
    let modes = [
        (
            Boundary::Reflect,
            &f.smoothed.reflect,
            &f.short_smoothed.reflect,
        ),
        (
            Boundary::Nearest,
            &f.smoothed.nearest,
            &f.short_smoothed.nearest,
        ),
        (
            Boundary::Mirror,
            &f.smoothed.mirror,
            &f.short_smoothed.mirror,
        ),
    ];
    for (boundary, long, short) in modes {
        let s = GaussianSmoothing::new(f.sigma, f.window, boundary).unwrap();
        check_smoothing(&f.track, s, long, &format!("{boundary:?}"));
        check_smoothing(
            &f.short_track,
            s,
            short,
            &format!("{boundary:?}, 5-frame track"),
        );
    }
    let s2 = GaussianSmoothing::new(f.sigma2, f.window2, Boundary::Nearest).unwrap();
    check_smoothing(&f.track, s2, &f.smoothed2_nearest, "sigma 2.5, 11 taps");
}

#[test]
fn smoothing_large_rotations_works_in_the_first_frames_tangent_space() {
    let f: SmoothingFixture = load("smoothing.json");
    let got = PoseTrack::new(f.big_track.clone(), 30.0)
        .unwrap()
        .smoothed(&GaussianSmoothing::paper());
    for (i, (g, w)) in got.rotvecs().iter().zip(&f.big_smoothed).enumerate() {
        assert_rotvec(*g, *w, &format!("frame {i}"));
    }
}

#[derive(Deserialize)]
struct ApplyFixture {
    vertices: Vec<[f64; 3]>,
    pivot: [f64; 3],
    weights: Vec<f64>,
    rotvec: [f64; 3],
    rigid: Vec<[f64; 3]>,
    weighted: Vec<[f64; 3]>,
}

#[test]
fn applying_a_pose_matches_scipy_rotation_apply() {
    let f: ApplyFixture = load("apply.json");
    // The fixture's inputs are f32 values stored as doubles: the casts are exact.
    let vertices: Vec<[f32; 3]> = f.vertices.iter().map(|v| v.map(|c| c as f32)).collect();
    let pivot = f.pivot.map(|c| c as f32);
    let weights: Vec<f32> = f.weights.iter().map(|w| *w as f32).collect();
    let mut out = vec![[0.0f32; 3]; vertices.len()];
    // The outputs are rounded to f32 once; allow for that rounding.
    let tol = 1e-7;
    apply_pose(&vertices, f.rotvec, pivot, None, &mut out).unwrap();
    for (i, (o, w)) in out.iter().zip(&f.rigid).enumerate() {
        assert_close(&o.map(f64::from), w, tol, &format!("rigid vertex {i}"));
    }
    apply_pose(&vertices, f.rotvec, pivot, Some(&weights), &mut out).unwrap();
    for (i, (o, w)) in out.iter().zip(&f.weighted).enumerate() {
        assert_close(&o.map(f64::from), w, tol, &format!("weighted vertex {i}"));
    }
    // The sequence path gives the same as the single-frame path.
    let rig = PoseRig::new(pivot, Some(&weights)).unwrap();
    let track = PoseTrack::new(vec![[0.0; 3], f.rotvec], 60.0).unwrap();
    let mut frames = [vertices.clone(), vertices.clone()].concat();
    rig.apply_sequence(&mut frames, vertices.len(), &track)
        .unwrap();
    assert_eq!(&frames[..vertices.len()], &vertices[..]);
    assert_eq!(&frames[vertices.len()..], &out[..]);
}
