//! Applying poses to vertices: fixed points, rigidity, weights, sequences, pivot and weight
//! helpers, and bad input.

use hava_pose::{
    Axis, HeightFalloff, PoseError, PoseRig, PoseTrack, Rotation, apply_pose, apply_pose_in_place,
    apply_pose_sequence, default_pivot,
};
use proptest::prelude::*;

fn cloud(n: usize, seed: u32) -> Vec<[f32; 3]> {
    // Deterministic points in a 0.3 m cube around (0, 0.02, 0.01).
    (0..n as u32)
        .map(|i| {
            let h = |k: u32| {
                let x = (i.wrapping_mul(2654435761) ^ seed.wrapping_add(k).wrapping_mul(40503))
                    .wrapping_mul(2246822519);
                (x >> 8) as f32 / (1u32 << 24) as f32 - 0.5
            };
            [0.3 * h(1), 0.02 + 0.3 * h(2), 0.01 + 0.3 * h(3)]
        })
        .collect()
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f64 {
    (0..3)
        .map(|c| (f64::from(a[c]) - f64::from(b[c])).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn rotvec() -> impl Strategy<Value = [f64; 3]> {
    (-1.5f64..1.5, -1.5f64..1.5, -1.5f64..1.5).prop_map(|(x, y, z)| [x, y, z])
}

#[test]
fn identity_pose_leaves_vertices_bit_identical() {
    let v = cloud(200, 1);
    let weights: Vec<f32> = (0..200).map(|i| i as f32 / 199.0).collect();
    let mut out = vec![[9.0f32; 3]; 200];
    for w in [None, Some(weights.as_slice())] {
        apply_pose(&v, [0.0; 3], [0.1, -0.2, 0.0], w, &mut out).unwrap();
        assert_eq!(out, v);
    }
}

proptest! {
    // Integration tests have no lib.rs beside them to keep a regressions file.
    #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn full_weight_vertices_move_rigidly_and_zero_weight_ones_stay(p in rotvec(), seed in 0u32..1000) {
        let v = cloud(64, seed);
        let pivot = [0.0, -0.09, -0.01];
        // First half weight 1, second half weight 0.
        let weights: Vec<f32> = (0..64).map(|i| if i < 32 { 1.0 } else { 0.0 }).collect();
        let mut out = vec![[0.0f32; 3]; 64];
        apply_pose(&v, p, pivot, Some(&weights), &mut out).unwrap();
        for i in 0..32 {
            for j in 0..32 {
                prop_assert!((dist(out[i], out[j]) - dist(v[i], v[j])).abs() < 1e-6);
            }
            prop_assert!((dist(out[i], pivot) - dist(v[i], pivot)).abs() < 1e-6);
        }
        prop_assert_eq!(&out[32..], &v[32..]);
        // Without weights every vertex moves rigidly; same result as weight 1.
        let mut rigid = vec![[0.0f32; 3]; 64];
        apply_pose(&v, p, pivot, None, &mut rigid).unwrap();
        prop_assert_eq!(&rigid[..32], &out[..32]);
    }

    #[test]
    fn the_pivot_is_a_fixed_point(p in rotvec(), w in 0.0f32..=1.0) {
        let pivot = [0.013, -0.087, -0.021];
        let v = vec![pivot, [0.0, 0.1, 0.0]];
        let mut out = v.clone();
        apply_pose_in_place(&mut out, p, pivot, Some(&[w, w])).unwrap();
        prop_assert_eq!(out[0], pivot);
    }

    #[test]
    fn a_weight_scales_the_rotation_vector(p in rotvec(), w in 0.0f32..=1.0) {
        let pivot = [0.0, -0.1, 0.0];
        let v = [[0.05f32, 0.07, 0.09]];
        let mut out = [[0.0f32; 3]];
        apply_pose(&v, p, pivot, Some(&[w]), &mut out).unwrap();
        let d: [f64; 3] = std::array::from_fn(|c| f64::from(v[0][c]) - f64::from(pivot[c]));
        let scaled = p.map(|c| c * f64::from(w));
        let expected = Rotation::from_rotvec(scaled).apply(d);
        for c in 0..3 {
            prop_assert!((f64::from(out[0][c]) - (expected[c] + f64::from(pivot[c]))).abs() < 1e-7);
        }
    }

    #[test]
    fn in_place_and_out_of_place_agree(p in rotvec(), seed in 0u32..100) {
        let v = cloud(50, seed);
        let weights: Vec<f32> = (0..50).map(|i| (i % 7) as f32 / 6.0).collect();
        let mut out = vec![[0.0f32; 3]; 50];
        apply_pose(&v, p, [0.0; 3], Some(&weights), &mut out).unwrap();
        let mut inplace = v.clone();
        apply_pose_in_place(&mut inplace, p, [0.0; 3], Some(&weights)).unwrap();
        prop_assert_eq!(out, inplace);
    }
}

#[test]
fn sequences_pose_each_frame_with_its_own_rotation() {
    let n = 40;
    let v = cloud(n, 5);
    let pivot = default_pivot(&v).unwrap();
    let weights = HeightFalloff::for_mesh(&v, pivot)
        .unwrap()
        .weights(&v)
        .unwrap();
    let track = PoseTrack::new(vec![[0.0; 3], [0.1, 0.0, 0.0], [0.0, -0.3, 0.2]], 60.0).unwrap();
    let mut frames: Vec<[f32; 3]> = (0..3).flat_map(|_| v.clone()).collect();
    apply_pose_sequence(&mut frames, n, &track, pivot, Some(&weights)).unwrap();
    let rig = PoseRig::new(pivot, Some(&weights)).unwrap();
    assert_eq!(rig.vertex_count(), Some(n));
    for (i, rotvec) in track.rotvecs().iter().enumerate() {
        let mut expected = vec![[0.0f32; 3]; n];
        rig.apply(&v, *rotvec, &mut expected).unwrap();
        assert_eq!(&frames[i * n..(i + 1) * n], &expected[..], "frame {i}");
    }
    // Length checks.
    let mut wrong = frames.clone();
    wrong.pop();
    assert!(matches!(
        rig.apply_sequence(&mut wrong, n, &track),
        Err(PoseError::LengthMismatch { .. })
    ));
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let v = cloud(4, 0);
    let mut out = vec![[0.0f32; 3]; 4];
    assert!(matches!(
        apply_pose(
            &v,
            [0.1; 3],
            [0.0; 3],
            Some(&[1.0, 0.5, 1.5, 0.0]),
            &mut out
        ),
        Err(PoseError::InvalidWeight { index: 2, .. })
    ));
    assert!(apply_pose(&v, [0.1; 3], [0.0; 3], Some(&[f32::NAN; 4]), &mut out).is_err());
    assert!(apply_pose(&v, [0.1; 3], [0.0; 3], Some(&[1.0; 3]), &mut out).is_err());
    assert!(apply_pose(&v, [f64::NAN, 0.0, 0.0], [0.0; 3], None, &mut out).is_err());
    assert!(apply_pose(&v, [0.1; 3], [f32::INFINITY, 0.0, 0.0], None, &mut out).is_err());
    assert!(apply_pose(&v, [0.1; 3], [0.0; 3], None, &mut out[..3]).is_err());
    assert!(default_pivot(&[]).is_err());
    assert!(default_pivot(&[[0.0, f32::NAN, 0.0]]).is_err());
    let bad_floor = HeightFalloff {
        up_axis: Axis::Y,
        full_weight_at: 0.0,
        floor_at: 0.1,
        floor_weight: 0.2,
    };
    assert!(matches!(
        bad_floor.weights(&v),
        Err(PoseError::InvalidFalloff(_))
    ));
    let bad_weight = HeightFalloff {
        floor_at: -0.1,
        floor_weight: 1.2,
        ..bad_floor
    };
    assert!(bad_weight.weights(&v).is_err());
}

#[test]
fn height_falloff_is_one_above_floor_below_linear_between() {
    let falloff = HeightFalloff {
        up_axis: Axis::Y,
        full_weight_at: 0.0,
        floor_at: -0.1,
        floor_weight: 0.2,
    };
    let v = [
        [0.0, 0.3, 0.0],
        [0.0, 0.0, 0.0],
        [0.0, -0.05, 0.0],
        [0.0, -0.075, 0.0],
        [0.0, -0.1, 0.0],
        [0.0, -0.4, 0.0],
    ];
    let w = falloff.weights(&v).unwrap();
    let expected = [1.0, 1.0, 0.6, 0.4, 0.2, 0.2];
    for (a, e) in w.iter().zip(expected) {
        assert!((a - e).abs() < 1e-6, "{w:?}");
    }
    // Along another axis.
    let z_falloff = HeightFalloff {
        up_axis: Axis::Z,
        ..falloff
    };
    let wz = z_falloff
        .weights(&[[0.0, -1.0, 0.5], [0.0, 1.0, -0.05]])
        .unwrap();
    assert!((wz[0] - 1.0).abs() < 1e-6 && (wz[1] - 0.6).abs() < 1e-6);
    // A step when both heights coincide.
    let step = HeightFalloff {
        floor_at: 0.0,
        ..falloff
    };
    assert_eq!(step.weights(&v[..3]).unwrap(), vec![1.0, 1.0, 0.2]);
}

#[test]
fn default_pivot_is_below_the_centroid() {
    // A box from y = -1 to 3, centroid y = 1: pivot at y = (1 + -1) / 2 = 0.
    let mut v = Vec::new();
    for x in [-1.0f32, 1.0] {
        for y in [-1.0f32, 3.0] {
            for z in [-2.0f32, 4.0] {
                v.push([x, y, z]);
            }
        }
    }
    assert_eq!(default_pivot(&v).unwrap(), [0.0, 0.0, 1.0]);
    let falloff = HeightFalloff::for_mesh(&v, [0.0, 0.0, 1.0]).unwrap();
    assert_eq!(
        (
            falloff.full_weight_at,
            falloff.floor_at,
            falloff.floor_weight
        ),
        (0.0, -1.0, HeightFalloff::DEFAULT_FLOOR_WEIGHT)
    );
}

/// Reads the vertex block of the FLAME sample (binary little-endian PLY, float x y z first).
fn flame_template() -> Option<Vec<[f32; 3]>> {
    let path = hava_testkit::shared_asset("flame/FLAME_sample.ply");
    let Ok(bytes) = std::fs::read(&path) else {
        hava_testkit::skip_optional(&format!("FLAME template {} not found", path.display()));
        return None;
    };
    let marker = b"end_header\n";
    let start = bytes.windows(marker.len()).position(|w| w == marker)? + marker.len();
    let header = std::str::from_utf8(&bytes[..start]).ok()?;
    let count: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))?
        .trim()
        .parse()
        .ok()?;
    let body = bytes.get(start..start + count * 12)?;
    Some(
        body.chunks_exact(12)
            .map(|c| {
                std::array::from_fn(|k| f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().unwrap()))
            })
            .collect(),
    )
}

#[test]
fn flame_default_rig_turns_the_head_and_eases_the_neck() {
    let Some(v) = flame_template() else { return };
    assert_eq!(v.len(), 5023);
    let pivot = default_pivot(&v).unwrap();
    let (min_y, max_y) = v.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| {
        (lo.min(p[1]), hi.max(p[1]))
    });
    // Below the centroid (the template is centred at the origin), above the neck's base.
    assert!(pivot[1] < 0.0 && pivot[1] > min_y, "{pivot:?}");
    let weights = HeightFalloff::for_mesh(&v, pivot)
        .unwrap()
        .weights(&v)
        .unwrap();
    let top = v.iter().position(|p| p[1] == max_y).unwrap();
    let bottom = v.iter().position(|p| p[1] == min_y).unwrap();
    assert_eq!(weights[top], 1.0);
    assert_eq!(weights[bottom], HeightFalloff::DEFAULT_FLOOR_WEIGHT);
    // Turn 20 degrees: the top of the head moves, the neck's base moves less.
    let turn = [0.0, 20f64.to_radians(), 0.0];
    let mut out = vec![[0.0f32; 3]; v.len()];
    let start = std::time::Instant::now();
    let rig = PoseRig::new(pivot, Some(&weights)).unwrap();
    rig.apply(&v, turn, &mut out).unwrap();
    eprintln!("posed 5023 vertices in {:?}", start.elapsed());
    let moved = |i: usize| dist(out[i], v[i]);
    assert!(moved(top) > 0.0);
    let head_angle = Rotation::from_rotvec(turn).angle();
    // Distance from the (vertical) rotation axis through the pivot.
    let base_radius = dist(v[bottom], [pivot[0], v[bottom][1], pivot[2]]);
    let base_expected = 2.0 * base_radius * (0.5 * 0.2 * head_angle).sin();
    assert!((moved(bottom) - base_expected).abs() < 1e-6);
}
