//! PoseTrack: relative-to-first, scale, offset, resampling, smoothing and the pose metrics.

use std::f64::consts::PI;

use hava_pose::{Axis, Boundary, GaussianSmoothing, PoseError, PoseTrack, Rotation};
use proptest::prelude::*;

/// A head sway: slow sines on each axis (radians), `frames` at `fps`.
fn sway(frames: usize, fps: f64) -> Vec<[f64; 3]> {
    (0..frames)
        .map(|i| {
            let t = i as f64 / fps;
            [
                0.1 * (2.0 * PI * 0.3 * t).sin(),
                0.15 * (2.0 * PI * 0.2 * t + 0.5).sin(),
                0.05 * (2.0 * PI * 0.45 * t + 1.0).sin(),
            ]
        })
        .collect()
}

/// Deterministic jitter in [-amp, amp] (a small LCG: no dependency needed for noise).
fn jitter(frames: usize, amp: f64, seed: u64) -> Vec<[f64; 3]> {
    let mut state = seed;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * amp
    };
    (0..frames).map(|_| [next(), next(), next()]).collect()
}

fn add(a: &[[f64; 3]], b: &[[f64; 3]]) -> Vec<[f64; 3]> {
    a.iter()
        .zip(b)
        .map(|(x, y)| [x[0] + y[0], x[1] + y[1], x[2] + y[2]])
        .collect()
}

fn max_angle_between(a: &PoseTrack, b: &PoseTrack) -> f64 {
    a.errors_to(b).unwrap().into_iter().fold(0.0, f64::max)
}

#[test]
fn relative_to_first_starts_at_identity_and_recomposes() {
    let track = PoseTrack::new(add(&sway(50, 30.0), &vec![[0.4, -0.3, 0.2]; 50]), 30.0).unwrap();
    let rel = track.relative_to_first();
    assert_eq!(rel.len(), track.len());
    assert_eq!(rel.rotvecs()[0], [0.0; 3]);
    let p0 = track.rotation(0);
    for i in 0..track.len() {
        assert!((p0 * rel.rotation(i)).angle_to(&track.rotation(i)) < 1e-12);
    }
    assert!(max_angle_between(&rel.relative_to_first(), &rel) < 1e-15);
    assert!(
        PoseTrack::identity(0, 30.0)
            .unwrap()
            .relative_to_first()
            .is_empty()
    );
}

#[test]
fn scaling_scales_motion_relative_to_the_first_frame() {
    let rel = PoseTrack::new(sway(40, 30.0), 30.0)
        .unwrap()
        .relative_to_first();
    let doubled = rel.scaled(2.0).unwrap();
    for (d, r) in doubled.rotvecs().iter().zip(rel.rotvecs()) {
        for c in 0..3 {
            assert!((d[c] - 2.0 * r[c]).abs() < 1e-12);
        }
    }
    // With a non-identity first frame, frame 0 is kept and the motion scales about it.
    let offset = Rotation::from_rotvec([0.3, 0.5, -0.2]);
    let absolute = rel.with_offset(offset);
    assert!(max_angle_between(&absolute.scaled(1.0).unwrap(), &absolute) < 1e-12);
    let frozen = absolute.scaled(0.0).unwrap();
    for i in 0..frozen.len() {
        assert!(frozen.rotation(i).angle_to(&absolute.rotation(0)) < 1e-12);
    }
    let half = absolute.scaled(0.5).unwrap();
    for i in 0..half.len() {
        let moved = half.rotation(0).angle_to(&half.rotation(i));
        let full = absolute.rotation(0).angle_to(&absolute.rotation(i));
        assert!(
            (moved - 0.5 * full).abs() < 1e-12,
            "frame {i}: {moved} vs {full}"
        );
    }
    assert!(rel.scaled(f64::NAN).is_err());
}

#[test]
fn offset_composes_in_the_mesh_frame_and_undoes() {
    let track = PoseTrack::new(sway(30, 30.0), 30.0).unwrap();
    let down = Rotation::about_axis(Axis::X, 10f64.to_radians());
    let shifted = track.with_offset(down);
    for i in 0..track.len() {
        assert!(shifted.rotation(i).angle_to(&(down * track.rotation(i))) < 1e-14);
    }
    assert!(max_angle_between(&shifted.with_offset(down.inverse()), &track) < 1e-14);
    // An offset does not change the frame-to-frame motion.
    assert!((shifted.mean_abs_change() - track.mean_abs_change()).abs() < 1e-12);
}

#[test]
fn resampling_keeps_duration_frames_and_endpoints() {
    let track = PoseTrack::new(sway(100, 30.0), 30.0).unwrap();
    let same = track.resample(30.0).unwrap();
    assert!(max_angle_between(&same, &track) < 1e-15);
    let up = track.resample(60.0).unwrap();
    assert_eq!(up.len(), 200);
    assert_eq!(up.fps(), 60.0);
    assert!((up.duration_s() - track.duration_s()).abs() < 1e-12);
    // Every second output frame falls on an input frame.
    for i in 0..track.len() {
        assert!(up.rotation(2 * i).angle_to(&track.rotation(i)) < 1e-14);
    }
    // In between: on the geodesic between the neighbours, halfway.
    let (a, b, mid) = (track.rotation(10), track.rotation(11), up.rotation(21));
    assert!((a.angle_to(&mid) - b.angle_to(&mid)).abs() < 1e-12);
    assert!((a.angle_to(&mid) + mid.angle_to(&b) - a.angle_to(&b)).abs() < 1e-12);
    // Past the end: hold the last frame.
    let long = track.resample_to(30.0, 120).unwrap();
    for i in 100..120 {
        assert!(long.rotation(i).angle_to(&track.rotation(99)) < 1e-15);
    }
    let down = track.resample(25.0).unwrap();
    assert_eq!(down.len(), 83);
    assert!(track.sample_at(f64::NAN).is_err());
    assert!(
        PoseTrack::identity(0, 30.0)
            .unwrap()
            .sample_at(0.0)
            .is_err()
    );
    assert!(track.resample(0.0).is_err());
}

#[test]
fn smoothing_a_constant_track_changes_nothing() {
    for constant in [[0.0; 3], [0.4, -1.1, 0.7], [0.0, 0.0, 3.1]] {
        let track = PoseTrack::new(vec![constant; 45], 60.0).unwrap();
        for boundary in [Boundary::Reflect, Boundary::Nearest, Boundary::Mirror] {
            let s = GaussianSmoothing::new(1.0, 29, boundary).unwrap();
            assert!(max_angle_between(&track.smoothed(&s), &track) < 1e-14);
        }
    }
    assert!(
        PoseTrack::identity(0, 30.0)
            .unwrap()
            .smoothed(&GaussianSmoothing::paper())
            .is_empty()
    );
}

#[test]
fn smoothing_removes_jitter_and_keeps_slow_motion() {
    let fps = 60.0;
    let slow = PoseTrack::new(sway(300, fps), fps).unwrap();
    let noisy = PoseTrack::new(add(&sway(300, fps), &jitter(300, 0.01, 7)), fps).unwrap();
    let paper = GaussianSmoothing::paper();
    let smoothed = noisy.smoothed(&paper);
    // Jitter of +-0.01 rad per frame dominates the frame-to-frame change of the noisy track
    // (the sway moves about 0.003 rad per frame).
    let (before, after) = (noisy.mean_abs_change(), smoothed.mean_abs_change());
    assert!(after < 0.4 * before, "mean change {before} -> {after}");
    assert!(smoothed.max_change() < 0.5 * noisy.max_change());
    // Smoothing brings the noisy track closer to the clean one...
    let err_noisy = noisy.mean_error_to(&slow).unwrap();
    let err_smoothed = smoothed.mean_error_to(&slow).unwrap();
    assert!(
        err_smoothed < 0.6 * err_noisy,
        "{err_noisy} -> {err_smoothed}"
    );
    // ...and leaves the slow motion itself nearly untouched: a Gaussian of sigma one frame
    // passes frequency f with gain exp(-2 (pi sigma f / fps)^2), so the sway's three sines
    // (amplitudes 0.1, 0.15, 0.05 rad at 0.3, 0.2, 0.45 Hz) lose at most
    // 0.1 * 4.9e-4 + 0.15 * 2.2e-4 + 0.05 * 1.1e-3 = 1.4e-4 rad together.
    let bound: f64 = [(0.1, 0.3), (0.15, 0.2), (0.05, 0.45)]
        .iter()
        .map(|(amp, f): &(f64, f64)| amp * (1.0 - (-2.0 * (PI * f / fps).powi(2)).exp()))
        .sum();
    let slow_smoothed = slow.smoothed(&paper);
    let errors = slow_smoothed.errors_to(&slow).unwrap();
    let interior = errors[5..295].iter().copied().fold(0.0, f64::max);
    assert!(
        interior < 1.1 * bound,
        "interior error {interior}, bound {bound}"
    );
    // At the ends the reflected samples bend a sloped signal back: the error is bounded by
    // about a frame's worth of motion (0.003 rad).
    let ends = errors.iter().copied().fold(0.0, f64::max);
    assert!(ends < 3e-3, "end error {ends}");
}

#[test]
fn smoothing_preserves_a_constant_speed_rotation_through_180_degrees() {
    // Rotation about a fixed axis from 0 to 3.6 rad: the relative rotation vector flips at
    // pi; the unwrapped tangent space keeps it a straight line, which a symmetric kernel
    // leaves unchanged away from the ends.
    let axis = [0.6, 0.0, 0.8];
    let frames = 90;
    let rotvecs: Vec<[f64; 3]> = (0..frames)
        .map(|i| axis.map(|c| c * 3.6 * i as f64 / (frames - 1) as f64))
        .collect();
    let track = PoseTrack::new(rotvecs, 30.0).unwrap();
    let smoothed = track.smoothed(&GaussianSmoothing::paper());
    for i in 8..frames - 8 {
        let err = smoothed.rotation(i).angle_to(&track.rotation(i));
        assert!(err < 1e-9, "frame {i}: {err}");
    }
}

#[test]
fn metrics_of_known_tracks() {
    // Constant speed 0.01 rad/frame about z, starting at 0.2 rad.
    let fps = 25.0;
    let rotvecs: Vec<[f64; 3]> = (0..50).map(|i| [0.0, 0.0, 0.2 + 0.01 * i as f64]).collect();
    let track = PoseTrack::new(rotvecs, fps).unwrap();
    let mags = track.magnitudes();
    for (i, m) in mags.iter().enumerate() {
        assert!((m - (0.2 + 0.01 * i as f64)).abs() < 1e-14);
    }
    let changes = track.frame_to_frame_changes();
    assert_eq!(changes.len(), 49);
    assert!(changes.iter().all(|c| (c - 0.01).abs() < 1e-12));
    assert!((track.mean_abs_change() - 0.01).abs() < 1e-12);
    assert!((track.max_change() - 0.01).abs() < 1e-12);
    let per_axis = track.mean_abs_component_change();
    assert!(per_axis[0] == 0.0 && per_axis[1] == 0.0 && (per_axis[2] - 0.01).abs() < 1e-12);
    let stats = track.stats();
    assert_eq!(stats.frames, 50);
    assert!((stats.mean_angle - (0.2 + 0.01 * 24.5)).abs() < 1e-12);
    assert!((stats.max_angle - 0.69).abs() < 1e-12);
    // A jump is the max change.
    let mut jumpy = track.rotvecs().to_vec();
    jumpy[30][0] = 0.1;
    let jumpy = PoseTrack::new(jumpy, fps).unwrap();
    let jump = jumpy.rotation(29).angle_to(&jumpy.rotation(30));
    assert!(jump > 0.09 && (jumpy.max_change() - jump).abs() < 1e-15);
    // Error against ground truth: a constant 3 degree offset about x.
    let tilt = Rotation::about_axis(Axis::X, 3f64.to_radians());
    let truth = track.with_offset(tilt);
    assert!((track.mean_error_to(&truth).unwrap() - 3f64.to_radians()).abs() < 1e-12);
    assert_eq!(track.mean_error_to(&track).unwrap(), 0.0);
    let short = PoseTrack::identity(3, fps).unwrap();
    assert!(matches!(
        track.mean_error_to(&short),
        Err(PoseError::LengthMismatch {
            expected: 50,
            actual: 3,
            ..
        })
    ));
    // Degenerate lengths.
    let one = PoseTrack::identity(1, fps).unwrap();
    assert_eq!((one.mean_abs_change(), one.max_change()), (0.0, 0.0));
    assert!(
        PoseTrack::identity(0, fps)
            .unwrap()
            .mean_error_to(&PoseTrack::identity(0, fps).unwrap())
            .is_err()
    );
}

#[test]
fn invalid_tracks_are_errors() {
    assert!(matches!(
        PoseTrack::new(vec![[0.0, f64::NAN, 0.0]], 30.0),
        Err(PoseError::NonFinite(_))
    ));
    for fps in [0.0, -30.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            PoseTrack::identity(2, fps),
            Err(PoseError::InvalidFps(_))
        ));
    }
    let reflection = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
    let identity = Rotation::IDENTITY.to_matrix();
    let err = PoseTrack::from_matrices(&[identity, reflection], 30.0).unwrap_err();
    assert!(err.to_string().contains("frame 1"), "{err}");
    let euler = hava_pose::EulerConvention::OPENFACE;
    assert!(PoseTrack::from_euler_degrees(&[[0.0, f64::INFINITY, 0.0]], euler, 30.0).is_err());
    assert!(PoseTrack::from_rotvecs_f32(&[[0.1, 0.2, 0.3]], 60.0).is_ok());
}

proptest! {
    // Integration tests have no lib.rs beside them to keep a regressions file.
    #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn resampled_frames_lie_on_the_slerp_between_neighbours(
        fps_in in 10.0f64..100.0,
        fps_out in 10.0f64..100.0,
    ) {
        let track = PoseTrack::new(sway(20, fps_in), fps_in).unwrap();
        let out = track.resample(fps_out).unwrap();
        prop_assert_eq!(out.len(), ((20.0 * fps_out / fps_in).round() as usize).max(1));
        for j in 0..out.len() {
            let pos = (j as f64 / fps_out * fps_in).min(19.0);
            let i = (pos.floor() as usize).min(18);
            let (a, b, r) = (track.rotation(i), track.rotation(i + 1), out.rotation(j));
            // On the arc between a and b, at the fraction given by the frame times.
            prop_assert!((a.angle_to(&r) + r.angle_to(&b) - a.angle_to(&b)).abs() < 1e-12);
            prop_assert!((a.angle_to(&r) - (pos - i as f64) * a.angle_to(&b)).abs() < 1e-12);
        }
    }

    #[test]
    fn smoothing_is_linear_on_small_relative_tracks(scale in 0.1f64..2.0) {
        // For a track relative to its first frame the filter acts on the rotation vectors
        // directly: scaling the input scales the output (while angles stay below pi).
        let base = PoseTrack::new(add(&sway(60, 30.0), &jitter(60, 0.02, 3)), 30.0)
            .unwrap()
            .relative_to_first();
        let paper = GaussianSmoothing::paper();
        let a = base.scaled(scale).unwrap().smoothed(&paper);
        let b = base.smoothed(&paper);
        for i in 0..a.len() {
            for c in 0..3 {
                prop_assert!((a.rotvecs()[i][c] - scale * b.rotvecs()[i][c]).abs() < 1e-12);
            }
        }
    }
}
