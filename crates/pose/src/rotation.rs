//! 3D rotations and their representations: rotation vectors (axis-angle, radians), 3x3
//! matrices, unit quaternions and Euler angles, plus composition, inverse, slerp and the
//! geodesic angle, all in f64.
//!
//! Conventions (the same as `scipy.spatial.transform.Rotation`, which the tests compare to):
//! - Rotations act on column vectors: `v' = R v`. A matrix is `m[row][col]`.
//! - `a.compose(b)` (also `a * b`) is the rotation "first `b`, then `a`": its matrix is `A B`.
//! - Quaternions are stored as `[w, x, y, z]` (scalar first). [`Rotation::to_quat_xyzw`] /
//!   [`Rotation::from_quat_xyzw`] give scipy's scalar-last order. Quaternions that leave this
//!   module are canonical: `w >= 0` (when `w == 0`, the first non-zero of x, y, z is positive).
//! - Euler angles follow scipy's `from_euler`/`as_euler`: a lowercase sequence (`"xyz"`) is
//!   extrinsic (rotations about the fixed axes, the first angle applied first), an uppercase
//!   one (`"XYZ"`) is intrinsic (about the rotating axes): intrinsic `XYZ` is
//!   `R = Rx(a) Ry(b) Rz(c)`, extrinsic `xyz` is `R = Rz(c) Ry(b) Rx(a)`.

use std::fmt;
use std::ops::Mul;
use std::str::FromStr;

use crate::PoseError;

/// A 3x3 matrix, `m[row][col]`.
pub type Matrix3 = [[f64; 3]; 3];
/// A 4x4 matrix, `m[row][col]`.
pub type Matrix4 = [[f64; 4]; 4];

/// Below this angle (radians), rotation-vector conversions use Taylor series, as scipy does,
/// so that `sin(θ/2)/θ` never divides 0 by 0 and keeps full precision near the identity.
const SMALL_ANGLE: f64 = 1e-3;
/// Euler's second angle this close to its singular values (0 or pi) counts as gimbal lock
/// (scipy's threshold).
const GIMBAL_EPS: f64 = 1e-7;

/// A rotation in 3D, stored as a unit quaternion `[w, x, y, z]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotation {
    q: [f64; 4],
}

impl Default for Rotation {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Rotation {
    /// The identity rotation.
    pub const IDENTITY: Rotation = Rotation {
        q: [1.0, 0.0, 0.0, 0.0],
    };

    /// From a rotation vector (axis times angle, radians). Exact identity for the zero vector.
    /// Non-finite input gives a non-finite rotation; [`Rotation::try_from_rotvec`] checks.
    pub fn from_rotvec(v: [f64; 3]) -> Rotation {
        let angle = norm3(v);
        let scale = if angle <= SMALL_ANGLE {
            let a2 = angle * angle;
            0.5 - a2 / 48.0 + a2 * a2 / 3840.0
        } else {
            (angle / 2.0).sin() / angle
        };
        Rotation {
            q: [
                (angle / 2.0).cos(),
                v[0] * scale,
                v[1] * scale,
                v[2] * scale,
            ],
        }
    }

    /// Like [`Rotation::from_rotvec`], but rejects non-finite components.
    pub fn try_from_rotvec(v: [f64; 3]) -> Result<Rotation, PoseError> {
        check_finite(&v, "rotation vector")?;
        Ok(Rotation::from_rotvec(v))
    }

    /// The rotation vector (radians), angle in `[0, pi]`. Accurate near 0 (Taylor series) and
    /// near pi (the quaternion form has no singularity there).
    pub fn to_rotvec(&self) -> [f64; 3] {
        let [w, x, y, z] = canonical(self.q);
        let vnorm = norm3([x, y, z]);
        let angle = 2.0 * vnorm.atan2(w);
        let scale = if angle <= SMALL_ANGLE {
            let a2 = angle * angle;
            2.0 + a2 / 12.0 + 7.0 * a2 * a2 / 2880.0
        } else {
            angle / (angle / 2.0).sin()
        };
        [x * scale, y * scale, z * scale]
    }

    /// The rotation angle in radians, in `[0, pi]`.
    pub fn angle(&self) -> f64 {
        let [w, x, y, z] = self.q;
        2.0 * norm3([x, y, z]).atan2(w.abs())
    }

    /// From a quaternion `[w, x, y, z]` (normalised here; need not be canonical).
    pub fn from_quat_wxyz(q: [f64; 4]) -> Result<Rotation, PoseError> {
        check_finite(&q, "quaternion")?;
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        if n <= 1e-12 {
            return Err(PoseError::Degenerate(format!(
                "quaternion {q:?} has (near) zero norm"
            )));
        }
        Ok(Rotation {
            q: [q[0] / n, q[1] / n, q[2] / n, q[3] / n],
        })
    }

    /// From a quaternion in scipy's order `[x, y, z, w]`.
    pub fn from_quat_xyzw(q: [f64; 4]) -> Result<Rotation, PoseError> {
        Rotation::from_quat_wxyz([q[3], q[0], q[1], q[2]])
    }

    /// The canonical unit quaternion `[w, x, y, z]` (`w >= 0`).
    pub fn to_quat_wxyz(&self) -> [f64; 4] {
        canonical(self.q)
    }

    /// The canonical unit quaternion in scipy's order `[x, y, z, w]` (`w >= 0`).
    pub fn to_quat_xyzw(&self) -> [f64; 4] {
        let [w, x, y, z] = canonical(self.q);
        [x, y, z, w]
    }

    /// The rotation matrix.
    pub fn to_matrix(&self) -> Matrix3 {
        let [w, x, y, z] = self.q;
        let (xx, yy, zz) = (x * x, y * y, z * z);
        let (xy, xz, yz) = (x * y, x * z, y * z);
        let (wx, wy, wz) = (w * x, w * y, w * z);
        [
            [1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
            [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
            [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)],
        ]
    }

    /// From a 3x3 matrix. A matrix that is orthonormal to 1e-12 is used as is; any other
    /// matrix with a positive determinant (e.g. a rotation times a scale, or one with
    /// rounding noise) is replaced by its nearest rotation, the orthogonal factor of its polar
    /// decomposition (see [`nearest_rotation`]). Non-finite, singular or improper
    /// (determinant <= 0, a reflection) matrices are errors.
    pub fn from_matrix(m: Matrix3) -> Result<Rotation, PoseError> {
        let r = nearest_rotation(m)?;
        Ok(Rotation::from_orthonormal_matrix(&r))
    }

    /// Shepperd's method: pick the numerically largest of the four quaternion components
    /// (from the diagonal and trace) and derive the others from it, so precision holds at
    /// every angle including pi. The same case split as scipy's.
    fn from_orthonormal_matrix(m: &Matrix3) -> Rotation {
        let trace = m[0][0] + m[1][1] + m[2][2];
        let candidates = [m[0][0], m[1][1], m[2][2], trace];
        let mut choice = 0;
        for (i, &c) in candidates.iter().enumerate() {
            if c > candidates[choice] {
                choice = i;
            }
        }
        // [x, y, z, w] as in scipy's derivation.
        let xyzw = match choice {
            0 => [
                1.0 - trace + 2.0 * m[0][0],
                m[1][0] + m[0][1],
                m[2][0] + m[0][2],
                m[2][1] - m[1][2],
            ],
            1 => [
                m[1][0] + m[0][1],
                1.0 - trace + 2.0 * m[1][1],
                m[2][1] + m[1][2],
                m[0][2] - m[2][0],
            ],
            2 => [
                m[2][0] + m[0][2],
                m[2][1] + m[1][2],
                1.0 - trace + 2.0 * m[2][2],
                m[1][0] - m[0][1],
            ],
            _ => [
                m[2][1] - m[1][2],
                m[0][2] - m[2][0],
                m[1][0] - m[0][1],
                1.0 + trace,
            ],
        };
        let n = norm4(xyzw);
        Rotation {
            q: [xyzw[3] / n, xyzw[0] / n, xyzw[1] / n, xyzw[2] / n],
        }
    }

    /// From Euler angles in radians, `angles[k]` about `convention.axes[k]`.
    pub fn from_euler(convention: EulerConvention, angles: [f64; 3]) -> Rotation {
        let elementary: [Rotation; 3] =
            std::array::from_fn(|k| Rotation::about_axis(convention.axes[k], angles[k]));
        match convention.frame {
            // Intrinsic: each later rotation is about the already-rotated axes, i.e. it
            // multiplies on the right.
            EulerFrame::Intrinsic => elementary[0] * elementary[1] * elementary[2],
            EulerFrame::Extrinsic => elementary[2] * elementary[1] * elementary[0],
        }
    }

    /// From Euler angles in degrees.
    pub fn from_euler_degrees(convention: EulerConvention, angles_deg: [f64; 3]) -> Rotation {
        Rotation::from_euler(convention, angles_deg.map(f64::to_radians))
    }

    /// Euler angles in radians for `convention`, in scipy's ranges: first and third angle in
    /// `[-pi, pi)`; the second in `[-pi/2, pi/2]` for Tait-Bryan sequences (three distinct
    /// axes) and in `[0, pi]` for proper Euler sequences (`xyx`, ...). At gimbal lock (second
    /// angle within 1e-7 of a singular value) the third angle is set to zero and the first
    /// carries the whole rotation about the merged axes, so `from_euler(to_euler(r)) == r`
    /// still holds.
    ///
    /// This is the quaternion method of Bernardes and Viollet (2022, "Quaternion to Euler
    /// angles conversion: a direct, general and computationally efficient method"), as used by
    /// scipy, written for extrinsic sequences; an intrinsic sequence `ABC` with angles
    /// `(a, b, c)` is the extrinsic sequence `CBA` with angles `(c, b, a)`.
    pub fn to_euler(&self, convention: EulerConvention) -> [f64; 3] {
        let extrinsic = convention.frame == EulerFrame::Extrinsic;
        let mut seq = convention.axes.map(Axis::index);
        if !extrinsic {
            seq.reverse();
        }
        let (i, j, mut k) = (seq[0], seq[1], seq[2]);
        let symmetric = i == k;
        if symmetric {
            k = 3 - i - j;
        }
        // +1 for an even permutation of (x, y, z), -1 for an odd one.
        let sign =
            ((i as i64 - j as i64) * (j as i64 - k as i64) * (k as i64 - i as i64) / 2) as f64;
        let [w, x, y, z] = self.q;
        let v = [x, y, z];
        let (a, b, c, d) = if symmetric {
            (w, v[i], v[j], v[k] * sign)
        } else {
            (w - v[j], v[i] + v[k] * sign, v[j] + w, v[k] * sign - v[i])
        };
        let mut second = 2.0 * c.hypot(d).atan2(a.hypot(b));
        let half_sum = b.atan2(a);
        let half_diff = d.atan2(c);
        let (first, mut third);
        if second.abs() <= GIMBAL_EPS {
            // Only the sum first + third is determined.
            if extrinsic {
                (first, third) = (2.0 * half_sum, 0.0);
            } else {
                (first, third) = (0.0, 2.0 * half_sum);
            }
        } else if (second - std::f64::consts::PI).abs() <= GIMBAL_EPS {
            // Only the difference third - first is determined.
            if extrinsic {
                (first, third) = (-2.0 * half_diff, 0.0);
            } else {
                (first, third) = (0.0, 2.0 * half_diff);
            }
        } else {
            (first, third) = (half_sum - half_diff, half_sum + half_diff);
        }
        if !symmetric {
            third *= sign;
            second -= std::f64::consts::FRAC_PI_2;
        }
        let mut angles = [first, second, third];
        if !extrinsic {
            angles.swap(0, 2);
        }
        angles.map(wrap_angle)
    }

    /// Euler angles in degrees; see [`Rotation::to_euler`].
    pub fn to_euler_degrees(&self, convention: EulerConvention) -> [f64; 3] {
        self.to_euler(convention).map(f64::to_degrees)
    }

    /// The rotation by `angle` radians about a coordinate axis.
    pub fn about_axis(axis: Axis, angle: f64) -> Rotation {
        let mut q = [(angle / 2.0).cos(), 0.0, 0.0, 0.0];
        q[1 + axis.index()] = (angle / 2.0).sin();
        Rotation { q }
    }

    /// "First `other`, then `self`": the matrix product `self * other`.
    pub fn compose(&self, other: &Rotation) -> Rotation {
        let [w1, x1, y1, z1] = self.q;
        let [w2, x2, y2, z2] = other.q;
        let q = [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ];
        // Renormalise so long chains of compositions do not drift off the unit sphere.
        let n = norm4(q);
        Rotation {
            q: q.map(|c| c / n),
        }
    }

    /// The inverse (transpose) rotation.
    pub fn inverse(&self) -> Rotation {
        let [w, x, y, z] = self.q;
        Rotation { q: [w, -x, -y, -z] }
    }

    /// `base^-1 * self`: this rotation relative to `base`, so that
    /// `base * self.relative_to(base) == self` (the paper's `p_0^-1 p_i`).
    pub fn relative_to(&self, base: &Rotation) -> Rotation {
        base.inverse().compose(self)
    }

    /// The rotation `self^t` along the shortest path: `exp(t * log(self))`.
    pub fn powf(&self, t: f64) -> Rotation {
        let v = self.to_rotvec();
        Rotation::from_rotvec([v[0] * t, v[1] * t, v[2] * t])
    }

    /// Spherical linear interpolation along the shortest arc, constant angular speed:
    /// `self * (self^-1 other)^t`; `t = 0` gives `self`, `t = 1` gives `other`. The same
    /// as scipy's `Slerp` between two key rotations.
    pub fn slerp(&self, other: &Rotation, t: f64) -> Rotation {
        self.compose(&other.relative_to(self).powf(t))
    }

    /// The geodesic distance: the angle (radians, `[0, pi]`) of `self^-1 other`.
    pub fn angle_to(&self, other: &Rotation) -> f64 {
        other.relative_to(self).angle()
    }

    /// Rotates a vector.
    pub fn apply(&self, v: [f64; 3]) -> [f64; 3] {
        mat_vec(&self.to_matrix(), v)
    }

    /// The same physical rotation written in another coordinate frame: `B R B^T`, where `B`
    /// maps this rotation's coordinates to the new ones (orthonormal, e.g. a camera frame
    /// with y down and z forward to a mesh frame with y up: `diag(1, -1, -1)`). `basis` is
    /// orthonormalised first; a reflection (determinant -1) is allowed here because
    /// conjugating by it still yields a proper rotation.
    pub fn change_basis(&self, basis: Matrix3) -> Result<Rotation, PoseError> {
        check_finite(basis.as_flattened(), "basis matrix")?;
        let det = det3(&basis);
        // A reflection B = -B' with B' proper gives the same conjugate, so use B'.
        let proper = if det < 0.0 {
            basis.map(|row| row.map(|c| -c))
        } else {
            basis
        };
        let b = Rotation::from_matrix(proper)?;
        Ok(b.compose(self).compose(&b.inverse()))
    }
}

impl Mul for Rotation {
    type Output = Rotation;
    fn mul(self, rhs: Rotation) -> Rotation {
        self.compose(&rhs)
    }
}

impl Mul<&Rotation> for &Rotation {
    type Output = Rotation;
    fn mul(self, rhs: &Rotation) -> Rotation {
        self.compose(rhs)
    }
}

/// A coordinate axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    /// 0, 1, 2 for x, y, z.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// Whether Euler rotations are about fixed (extrinsic) or rotating (intrinsic) axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EulerFrame {
    Extrinsic,
    Intrinsic,
}

/// An Euler-angle convention: three axes (no two consecutive equal) and a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct EulerConvention {
    pub axes: [Axis; 3],
    pub frame: EulerFrame,
}

impl EulerConvention {
    /// OpenFace's `pose_Rx, pose_Ry, pose_Rz` (radians): `R = Rx * Ry * Rz`, i.e. intrinsic
    /// XYZ. Checked against OpenFace's `Euler2RotationMatrix` (RotationHelpers.h), whose
    /// entries are those of the product of the standard right-handed elementary matrices.
    /// Its angles are in OpenFace's camera frame (x right, y down, z forward): use
    /// [`Rotation::change_basis`] to move them into a mesh frame.
    pub const OPENFACE: EulerConvention = EulerConvention {
        axes: [Axis::X, Axis::Y, Axis::Z],
        frame: EulerFrame::Intrinsic,
    };
    /// scipy `"xyz"`: extrinsic x, then y, then z (`R = Rz Ry Rx`; roll-pitch-yaw about
    /// fixed axes).
    pub const EXTRINSIC_XYZ: EulerConvention = EulerConvention {
        axes: [Axis::X, Axis::Y, Axis::Z],
        frame: EulerFrame::Extrinsic,
    };
    /// scipy `"ZYX"`: intrinsic z, y', x'' (`R = Rz Ry Rx`; the aerospace yaw-pitch-roll).
    /// The same rotation as `"xyz"` with the angles reversed.
    pub const INTRINSIC_ZYX: EulerConvention = EulerConvention {
        axes: [Axis::Z, Axis::Y, Axis::X],
        frame: EulerFrame::Intrinsic,
    };

    /// A convention from its parts; errors when two consecutive axes are equal.
    pub fn new(axes: [Axis; 3], frame: EulerFrame) -> Result<EulerConvention, PoseError> {
        if axes[0] == axes[1] || axes[1] == axes[2] {
            return Err(PoseError::BadEulerSequence(format!("{axes:?}")));
        }
        Ok(EulerConvention { axes, frame })
    }

    /// scipy's notation: three of `xyz` (extrinsic) or three of `XYZ` (intrinsic).
    pub fn parse(seq: &str) -> Result<EulerConvention, PoseError> {
        let bad = || PoseError::BadEulerSequence(seq.to_string());
        let chars: Vec<char> = seq.chars().collect();
        if chars.len() != 3 {
            return Err(bad());
        }
        let frame = if chars.iter().all(|c| "xyz".contains(*c)) {
            EulerFrame::Extrinsic
        } else if chars.iter().all(|c| "XYZ".contains(*c)) {
            EulerFrame::Intrinsic
        } else {
            return Err(bad());
        };
        let axis = |c: char| match c.to_ascii_lowercase() {
            'x' => Axis::X,
            'y' => Axis::Y,
            _ => Axis::Z,
        };
        EulerConvention::new([axis(chars[0]), axis(chars[1]), axis(chars[2])], frame)
            .map_err(|_| bad())
    }
}

impl FromStr for EulerConvention {
    type Err = PoseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        EulerConvention::parse(s)
    }
}

impl fmt::Display for EulerConvention {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for axis in self.axes {
            let c = match (axis, self.frame) {
                (Axis::X, EulerFrame::Extrinsic) => 'x',
                (Axis::Y, EulerFrame::Extrinsic) => 'y',
                (Axis::Z, EulerFrame::Extrinsic) => 'z',
                (Axis::X, EulerFrame::Intrinsic) => 'X',
                (Axis::Y, EulerFrame::Intrinsic) => 'Y',
                (Axis::Z, EulerFrame::Intrinsic) => 'Z',
            };
            write!(f, "{c}")?;
        }
        Ok(())
    }
}

/// The nearest rotation matrix to `m` (Frobenius norm): the orthogonal factor `U` of the
/// polar decomposition `m = U P`, which equals `U Vt` of the SVD and removes any scale or
/// shear (e.g. MediaPipe's face transform, a rotation times a uniform scale).
///
/// Computed SVD-free by Higham's scaled Newton iteration `X <- (g X + X^-T / g) / 2`, which
/// converges quadratically for any non-singular matrix; unlike Gram-Schmidt it does not
/// depend on the column order. Matrices orthonormal to 1e-12 come back unchanged.
/// Errors: non-finite entries, a (near) singular matrix, or a determinant <= 0 (a
/// reflection has no nearest proper rotation that keeps its handedness).
pub fn nearest_rotation(m: Matrix3) -> Result<Matrix3, PoseError> {
    check_finite(m.as_flattened(), "rotation matrix")?;
    let det = det3(&m);
    let scale = frobenius(&m);
    // Entries are finite (checked above), so the comparison is total.
    if det <= 1e-12 * scale * scale * scale {
        return Err(PoseError::NotARotation {
            det,
            matrix: format!("{m:?}"),
        });
    }
    if is_orthonormal(&m, 1e-12) {
        return Ok(m);
    }
    let mut x = m;
    for _ in 0..100 {
        let inv_t = transpose(&inverse3(&x));
        let g = (frobenius(&inv_t) / frobenius(&x)).sqrt();
        let next: Matrix3 =
            std::array::from_fn(|r| std::array::from_fn(|c| 0.5 * (g * x[r][c] + inv_t[r][c] / g)));
        let change = frobenius(&sub3(&next, &x));
        x = next;
        if change < 1e-15 {
            break;
        }
    }
    Ok(x)
}

/// A similarity transform `x' = scale * R x + translation`, e.g. MediaPipe's facial
/// transformation matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    pub rotation: Rotation,
    pub translation: [f64; 3],
    /// The mean of the linear part's singular values (the uniform scale when there is no
    /// shear).
    pub scale: f64,
}

impl Similarity {
    /// Decomposes a 4x4 affine matrix in the column-vector convention, `m[row][col]` with the
    /// translation in the last column and bottom row `[0, 0, 0, 1]` (the layout MediaPipe's
    /// Python API returns as a (4, 4) array; transpose a column-major buffer first). The
    /// rotation is the polar factor of the upper-left 3x3 block ([`nearest_rotation`]).
    pub fn from_matrix4(m: Matrix4) -> Result<Similarity, PoseError> {
        check_finite(m.as_flattened(), "4x4 transform")?;
        let bottom = m[3];
        if bottom[0].abs() > 1e-9
            || bottom[1].abs() > 1e-9
            || bottom[2].abs() > 1e-9
            || (bottom[3] - 1.0).abs() > 1e-9
        {
            return Err(PoseError::Degenerate(format!(
                "4x4 transform has bottom row {bottom:?}, expected [0, 0, 0, 1] (a projective or transposed matrix?)"
            )));
        }
        let linear: Matrix3 = std::array::from_fn(|r| [m[r][0], m[r][1], m[r][2]]);
        let r = nearest_rotation(linear)?;
        // linear = R P, so P = R^T linear and trace(P) is the sum of singular values.
        let p = mat_mul(&transpose(&r), &linear);
        Ok(Similarity {
            rotation: Rotation::from_orthonormal_matrix(&r),
            translation: [m[0][3], m[1][3], m[2][3]],
            scale: (p[0][0] + p[1][1] + p[2][2]) / 3.0,
        })
    }
}

/// Wraps an angle into `[-pi, pi)`, as scipy's `as_euler` does.
fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::PI;
    (a + PI).rem_euclid(2.0 * PI) - PI
}

fn canonical(q: [f64; 4]) -> [f64; 4] {
    let flip = if q[0] != 0.0 {
        q[0] < 0.0
    } else {
        q[1..].iter().find(|c| **c != 0.0).is_some_and(|c| *c < 0.0)
    };
    if flip { q.map(|c| -c) } else { q }
}

pub(crate) fn check_finite(values: &[f64], what: &str) -> Result<(), PoseError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(PoseError::NonFinite(format!("{what} {values:?}")))
    }
}

fn norm3(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn norm4(q: [f64; 4]) -> f64 {
    (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt()
}

pub(crate) fn mat_vec(m: &Matrix3, v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

/// The matrix product `a b`.
pub fn mat_mul(a: &Matrix3, b: &Matrix3) -> Matrix3 {
    std::array::from_fn(|r| {
        std::array::from_fn(|c| a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c])
    })
}

fn transpose(m: &Matrix3) -> Matrix3 {
    std::array::from_fn(|r| std::array::from_fn(|c| m[c][r]))
}

fn sub3(a: &Matrix3, b: &Matrix3) -> Matrix3 {
    std::array::from_fn(|r| std::array::from_fn(|c| a[r][c] - b[r][c]))
}

fn det3(m: &Matrix3) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

fn inverse3(m: &Matrix3) -> Matrix3 {
    let det = det3(m);
    let cof =
        |r0: usize, r1: usize, c0: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    // inverse = adjugate / det; adjugate[r][c] = cofactor[c][r].
    [
        [
            cof(1, 2, 1, 2) / det,
            -cof(0, 2, 1, 2) / det,
            cof(0, 1, 1, 2) / det,
        ],
        [
            -cof(1, 2, 0, 2) / det,
            cof(0, 2, 0, 2) / det,
            -cof(0, 1, 0, 2) / det,
        ],
        [
            cof(1, 2, 0, 1) / det,
            -cof(0, 2, 0, 1) / det,
            cof(0, 1, 0, 1) / det,
        ],
    ]
}

fn frobenius(m: &Matrix3) -> f64 {
    m.as_flattened().iter().map(|v| v * v).sum::<f64>().sqrt()
}

fn is_orthonormal(m: &Matrix3, tol: f64) -> bool {
    let g = mat_mul(m, &transpose(m));
    (0..3).all(|r| (0..3).all(|c| (g[r][c] - if r == c { 1.0 } else { 0.0 }).abs() <= tol))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse3_inverts() {
        let m = [[2.0, 0.5, 0.1], [0.3, 1.5, -0.2], [0.0, 0.4, 3.0]];
        let p = mat_mul(&m, &inverse3(&m));
        assert!(
            is_orthonormal(&p, 1e-12) && (p[0][0] - 1.0).abs() < 1e-12,
            "{p:?}"
        );
    }

    #[test]
    fn wrap_angle_range() {
        use std::f64::consts::PI;
        assert_eq!(wrap_angle(PI), -PI);
        assert!((wrap_angle(3.0 * PI + 0.1) - (-PI + 0.1)).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
    }
}
