//! Algebraic properties of the rotation representations (proptest).

use std::f64::consts::PI;

use hava_pose::{
    Axis, EulerConvention, EulerFrame, Matrix3, Rotation, Similarity, nearest_rotation,
};
use proptest::prelude::*;

fn unit_axis() -> impl Strategy<Value = [f64; 3]> {
    (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
        .prop_filter("non-degenerate axis", |(x, y, z)| {
            x * x + y * y + z * z > 1e-4
        })
        .prop_map(|(x, y, z)| {
            let n = (x * x + y * y + z * z).sqrt();
            [x / n, y / n, z / n]
        })
}

/// Rotation vectors with angle in `[0, max_angle]`, small angles well represented.
fn rotvec(max_angle: f64) -> impl Strategy<Value = [f64; 3]> {
    (
        unit_axis(),
        prop_oneof![0.0..max_angle, 0.0..1e-3, 0.0..1e-7],
    )
        .prop_map(|(a, angle)| a.map(|c| c * angle))
}

fn rotation() -> impl Strategy<Value = Rotation> {
    rotvec(PI).prop_map(Rotation::from_rotvec)
}

fn matmul(a: &Matrix3, b: &Matrix3) -> Matrix3 {
    let mut m = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            m[r][c] = (0..3).map(|k| a[r][k] * b[k][c]).sum();
        }
    }
    m
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

const ALL_AXES: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

fn conventions() -> Vec<EulerConvention> {
    let mut out = Vec::new();
    for frame in [EulerFrame::Extrinsic, EulerFrame::Intrinsic] {
        for a in ALL_AXES {
            for b in ALL_AXES {
                for c in ALL_AXES {
                    if let Ok(conv) = EulerConvention::new([a, b, c], frame) {
                        out.push(conv);
                    }
                }
            }
        }
    }
    assert_eq!(out.len(), 24);
    out
}

fn is_proper(conv: &EulerConvention) -> bool {
    conv.axes[0] == conv.axes[2]
}

proptest! {
    // Integration tests have no lib.rs beside them to keep a regressions file.
    #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn rotvec_matrix_rotvec_round_trip(v in rotvec(PI - 1e-6)) {
        let back = Rotation::from_matrix(Rotation::from_rotvec(v).to_matrix()).unwrap().to_rotvec();
        prop_assert!(max_diff(&back, &v) < 1e-9, "{v:?} -> {back:?}");
    }

    #[test]
    fn rotvec_quaternion_rotvec_round_trip(v in rotvec(PI - 1e-6)) {
        let r = Rotation::from_rotvec(v);
        let wxyz = Rotation::from_quat_wxyz(r.to_quat_wxyz()).unwrap().to_rotvec();
        let xyzw = Rotation::from_quat_xyzw(r.to_quat_xyzw()).unwrap().to_rotvec();
        prop_assert!(max_diff(&wxyz, &v) < 1e-12 && max_diff(&xyzw, &v) < 1e-12);
        let q = r.to_quat_wxyz();
        prop_assert!(q[0] >= 0.0);
        prop_assert!((q.iter().map(|c| c * c).sum::<f64>() - 1.0).abs() < 1e-14);
    }

    #[test]
    fn near_pi_matrices_give_the_right_rotation(axis in unit_axis(), eps in 0.0f64..1e-6) {
        let v = axis.map(|c| c * (PI - eps));
        let m = Rotation::from_rotvec(v).to_matrix();
        let r = Rotation::from_matrix(m).unwrap();
        prop_assert!(max_diff(r.to_matrix().as_flattened(), m.as_flattened()) < 1e-12);
        prop_assert!((r.angle() - (PI - eps)).abs() < 1e-9);
    }

    #[test]
    fn euler_round_trip_away_from_gimbal_lock(
        first in -179.0f64..179.0,
        second_frac in 0.03f64..0.97,
        third in -179.0f64..179.0,
        conv_index in 0usize..24,
    ) {
        let conv = conventions()[conv_index];
        let second = if is_proper(&conv) { second_frac * 180.0 } else { second_frac * 180.0 - 90.0 };
        let angles = [first, second, third];
        let r = Rotation::from_euler_degrees(conv, angles);
        let back = r.to_euler_degrees(conv);
        prop_assert!(max_diff(&back, &angles) < 1e-8, "{conv}: {angles:?} -> {back:?}");
        // A second path through the matrix.
        let via_matrix = Rotation::from_matrix(r.to_matrix()).unwrap().to_euler_degrees(conv);
        prop_assert!(max_diff(&via_matrix, &angles) < 1e-8);
    }

    #[test]
    fn euler_at_gimbal_lock_still_reproduces_the_rotation(
        first in -3.0f64..3.0,
        third in -3.0f64..3.0,
        lock in 0usize..2,
        conv_index in 0usize..24,
    ) {
        let conv = conventions()[conv_index];
        let second = match (is_proper(&conv), lock) {
            (true, 0) => 0.0,
            (true, _) => PI,
            (false, 0) => PI / 2.0,
            (false, _) => -PI / 2.0,
        };
        let r = Rotation::from_euler(conv, [first, second, third]);
        let angles = r.to_euler(conv);
        prop_assert!(angles[2] == 0.0, "{conv}: third angle {angles:?}");
        let back = Rotation::from_euler(conv, angles);
        prop_assert!(r.angle_to(&back) < 1e-9, "{conv}: {angles:?}, {}", r.angle_to(&back));
    }

    #[test]
    fn every_rotation_has_euler_angles_in_range(r in rotation(), conv_index in 0usize..24) {
        let conv = conventions()[conv_index];
        let a = r.to_euler(conv);
        prop_assert!(a.iter().all(|x| (-PI..PI).contains(x)));
        if is_proper(&conv) {
            prop_assert!(a[1] >= -1e-12);
        } else {
            prop_assert!(a[1].abs() <= PI / 2.0 + 1e-12);
        }
        // Within 1e-7 rad of gimbal lock the third angle is dropped (scipy's threshold), which
        // costs up to about that much.
        prop_assert!(r.angle_to(&Rotation::from_euler(conv, a)) < 2e-7);
    }

    #[test]
    fn identity_and_inverse(r in rotation()) {
        let i = Rotation::IDENTITY;
        prop_assert!((r * i).angle_to(&r) < 1e-12 && (i * r).angle_to(&r) < 1e-12);
        prop_assert!((r * r.inverse()).angle() < 1e-12);
        let m = r.to_matrix();
        let mt_m = matmul(&r.inverse().to_matrix(), &m);
        let eye = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        prop_assert!(max_diff(mt_m.as_flattened(), eye.as_flattened()) < 1e-14);
    }

    #[test]
    fn composition_is_the_matrix_product(a in rotation(), b in rotation(), p in rotvec(5.0)) {
        let ab = (a * b).to_matrix();
        let product = matmul(&a.to_matrix(), &b.to_matrix());
        prop_assert!(max_diff(ab.as_flattened(), product.as_flattened()) < 1e-14);
        prop_assert!(max_diff(&(a * b).apply(p), &a.apply(b.apply(p))) < 1e-13);
    }

    #[test]
    fn small_angles_are_identity_plus_cross_product(axis in unit_axis(), angle in 0.0f64..1e-4) {
        let w = axis.map(|c| c * angle);
        let m = Rotation::from_rotvec(w).to_matrix();
        let first_order = [
            [1.0, -w[2], w[1]],
            [w[2], 1.0, -w[0]],
            [-w[1], w[0], 1.0],
        ];
        // The neglected term is (w x)^2 / 2, of size angle^2 / 2.
        prop_assert!(max_diff(m.as_flattened(), first_order.as_flattened()) <= 0.5 * angle * angle + 1e-16);
        prop_assert!(max_diff(&Rotation::from_rotvec(w).to_rotvec(), &w) < 1e-18);
    }

    #[test]
    fn slerp_has_the_right_endpoints_and_constant_speed(
        a in rotation(),
        v in rotvec(PI - 1e-3),
        t1 in 0.0f64..1.0,
        t2 in 0.0f64..1.0,
    ) {
        let b = a * Rotation::from_rotvec(v);
        let total = a.angle_to(&b);
        prop_assert!(a.slerp(&b, 0.0).angle_to(&a) < 1e-9);
        prop_assert!(a.slerp(&b, 1.0).angle_to(&b) < 1e-9);
        let (r1, r2) = (a.slerp(&b, t1), a.slerp(&b, t2));
        prop_assert!((a.angle_to(&r1) - t1 * total).abs() < 1e-9);
        prop_assert!((r1.angle_to(&r2) - (t1 - t2).abs() * total).abs() < 1e-9);
    }

    #[test]
    fn geodesic_angle_is_a_symmetric_invariant_distance(a in rotation(), b in rotation(), c in rotation()) {
        let d = a.angle_to(&b);
        prop_assert!((0.0..=PI).contains(&d));
        prop_assert!((d - b.angle_to(&a)).abs() < 1e-12);
        prop_assert!(((c * a).angle_to(&(c * b)) - d).abs() < 1e-9);
        prop_assert!(a.angle_to(&c) <= d + b.angle_to(&c) + 1e-9);
    }

    #[test]
    fn nearest_rotation_removes_scale(r in rotation(), scale in 0.01f64..100.0, t in rotvec(10.0)) {
        let m = r.to_matrix().map(|row| row.map(|c| c * scale));
        let u = nearest_rotation(m).unwrap();
        prop_assert!(max_diff(u.as_flattened(), r.to_matrix().as_flattened()) < 1e-12);
        let mut m4 = [[0.0; 4]; 4];
        for row in 0..3 {
            m4[row][..3].copy_from_slice(&m[row]);
            m4[row][3] = t[row];
        }
        m4[3][3] = 1.0;
        let s = Similarity::from_matrix4(m4).unwrap();
        prop_assert!(s.rotation.angle_to(&r) < 1e-9);
        prop_assert!((s.scale - scale).abs() < 1e-12 * scale);
        prop_assert_eq!(s.translation, t);
    }

    #[test]
    fn change_of_basis_is_a_conjugation(r in rotation(), b in rotation(), v in rotvec(3.0)) {
        let bm = b.to_matrix();
        let conj = r.change_basis(bm).unwrap();
        // B R B^T (B v) = B (R v)
        prop_assert!(max_diff(&conj.apply(b.apply(v)), &b.apply(r.apply(v))) < 1e-12);
        // A reflection basis gives a proper rotation too.
        let flip = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
        let conj_flip = r.change_basis(flip).unwrap().to_matrix();
        let expected = matmul(&matmul(&flip, &r.to_matrix()), &flip);
        prop_assert!(max_diff(conj_flip.as_flattened(), expected.as_flattened()) < 1e-12);
    }
}

#[test]
fn bad_matrices_and_sequences_are_errors() {
    let reflection = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
    assert!(Rotation::from_matrix(reflection).is_err());
    assert!(Rotation::from_matrix([[0.0; 3]; 3]).is_err());
    let mut nan = Rotation::IDENTITY.to_matrix();
    nan[1][2] = f64::NAN;
    assert!(Rotation::from_matrix(nan).is_err());
    assert!(Rotation::from_quat_wxyz([0.0; 4]).is_err());
    assert!(Rotation::try_from_rotvec([f64::INFINITY, 0.0, 0.0]).is_err());
    for bad in ["xxy", "xyZ", "xy", "abc", "xyzx", ""] {
        assert!(EulerConvention::parse(bad).is_err(), "{bad}");
    }
    let mut m4 = [[0.0; 4]; 4];
    for (i, row) in m4.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    m4[3][0] = 0.5;
    assert!(Similarity::from_matrix4(m4).is_err());
}

#[test]
fn exact_identity_cases() {
    assert_eq!(Rotation::from_rotvec([0.0; 3]), Rotation::IDENTITY);
    assert_eq!(Rotation::IDENTITY.to_rotvec(), [0.0; 3]);
    assert_eq!(
        Rotation::IDENTITY.to_matrix(),
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    );
    assert_eq!(
        "ZYX".parse::<EulerConvention>().unwrap(),
        EulerConvention::INTRINSIC_ZYX
    );
    // Intrinsic ZYX with angles (a, b, c) is extrinsic xyz with (c, b, a).
    let a = Rotation::from_euler(EulerConvention::INTRINSIC_ZYX, [0.3, -0.2, 0.9]);
    let b = Rotation::from_euler(EulerConvention::EXTRINSIC_XYZ, [0.9, -0.2, 0.3]);
    assert!(a.angle_to(&b) < 1e-12);
}
