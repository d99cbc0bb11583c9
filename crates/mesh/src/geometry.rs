//! Geometry that depends on vertex positions: vertex normals, the bounding box, and a guess
//! of the length unit a mesh was modelled in.

use std::fmt;

/// Area-weighted vertex normals, normalised to unit length. Each face adds its
/// unnormalised cross product (twice its area times its unit normal) to its three
/// vertices, so large faces count more. A vertex whose faces all have zero area (or that
/// no face uses) gets `[0, 0, 0]` rather than NaN. Faces must index `vertices`
/// (see `Mesh::validate`); accumulation is in f64.
pub fn vertex_normals(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut sums = vec![[0f64; 3]; vertices.len()];
    let position = |i: u32| vertices[i as usize].map(f64::from);
    for &[a, b, c] in faces {
        let (pa, pb, pc) = (position(a), position(b), position(c));
        let e1 = sub(pb, pa);
        let e2 = sub(pc, pa);
        let n = cross(e1, e2);
        for v in [a, b, c] {
            let s = &mut sums[v as usize];
            for k in 0..3 {
                s[k] += n[k];
            }
        }
    }
    sums.iter()
        .map(|s| {
            let len = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
            if len > 0.0 && len.is_finite() {
                [
                    (s[0] / len) as f32,
                    (s[1] / len) as f32,
                    (s[2] / len) as f32,
                ]
            } else {
                [0.0; 3]
            }
        })
        .collect()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundingBox {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl BoundingBox {
    /// The box of `points`; `None` when there are none.
    pub fn of(points: &[[f32; 3]]) -> Option<Self> {
        let first = *points.first()?;
        let mut bb = Self {
            min: first,
            max: first,
        };
        for p in points {
            bb.min = [0, 1, 2].map(|k| bb.min[k].min(p[k]));
            bb.max = [0, 1, 2].map(|k| bb.max[k].max(p[k]));
        }
        Some(bb)
    }

    /// Extent along each axis.
    pub fn size(&self) -> [f32; 3] {
        [0, 1, 2].map(|k| self.max[k] - self.min[k])
    }

    pub fn centre(&self) -> [f32; 3] {
        [0, 1, 2].map(|k| 0.5 * (self.min[k] + self.max[k]))
    }

    /// Length of the box's diagonal (in f64, so huge coordinates do not overflow).
    pub fn diagonal(&self) -> f64 {
        self.size()
            .iter()
            .map(|&s| f64::from(s) * f64::from(s))
            .sum::<f64>()
            .sqrt()
    }
}

/// The length unit a head-sized mesh was probably modelled in, guessed from its bounding
/// box diagonal. The guess assumes a human head or bust (roughly 0.15 to 1 m across):
/// a diagonal below 3 reads as metres (FLAME: about 0.3), from 3 to below 100 as
/// centimetres (MediaPipe's canonical face: about 20), from 100 to below 10000 as
/// millimetres. The cm/mm boundary sits between a 30 cm head in cm (30) and in mm (300).
/// Diagonals at or below 0.01 (a point or an empty mesh) or at or above 10000 are
/// [`LikelyUnits::Unknown`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LikelyUnits {
    Metres,
    Centimetres,
    Millimetres,
    Unknown,
}

impl LikelyUnits {
    pub fn from_diagonal(diagonal: f64) -> Self {
        match diagonal {
            d if !d.is_finite() || d <= 0.01 => Self::Unknown,
            d if d < 3.0 => Self::Metres,
            d if d < 100.0 => Self::Centimetres,
            d if d < 10_000.0 => Self::Millimetres,
            _ => Self::Unknown,
        }
    }

    /// Factor that converts a length in this unit to metres.
    pub fn metres_per_unit(self) -> Option<f64> {
        match self {
            Self::Metres => Some(1.0),
            Self::Centimetres => Some(0.01),
            Self::Millimetres => Some(0.001),
            Self::Unknown => None,
        }
    }

    /// Short symbol: `m`, `cm`, `mm` or `unknown`.
    pub fn symbol(self) -> &'static str {
        match self {
            Self::Metres => "m",
            Self::Centimetres => "cm",
            Self::Millimetres => "mm",
            Self::Unknown => "unknown",
        }
    }
}

impl fmt::Display for LikelyUnits {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.symbol())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_of_a_flat_square_point_along_z() {
        let vertices = [[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]];
        let faces = [[0, 1, 2], [0, 2, 3]];
        for n in vertex_normals(&vertices, &faces) {
            assert_eq!(n, [0.0, 0.0, 1.0]);
        }
    }

    /// Two faces sharing vertex 0, one 4x the area of the other, at right angles: the
    /// normal at vertex 0 is their area-weighted mean, (1, 0, 4) / sqrt(17) up to sign.
    #[test]
    fn normals_are_area_weighted() {
        let vertices = [
            [0., 0., 0.],
            [2., 0., 0.],
            [0., 2., 0.], // face A in z = 0 plane, area 2, normal +z
            [0., 1., 0.],
            [0., 0., 1.], // face B in x = 0 plane, area 0.5, normal +x
        ];
        let faces = [[0, 1, 2], [0, 3, 4]];
        let n = vertex_normals(&vertices, &faces)[0];
        let norm = 17f32.sqrt();
        let expected = [1.0 / norm, 0.0, 4.0 / norm];
        for k in 0..3 {
            assert!((n[k] - expected[k]).abs() < 1e-6, "{n:?} vs {expected:?}");
        }
    }

    #[test]
    fn zero_area_and_unused_vertices_get_zero_normals() {
        let vertices = [[0., 0., 0.], [1., 0., 0.], [2., 0., 0.], [5., 5., 5.]];
        let normals = vertex_normals(&vertices, &[[0, 1, 2], [0, 0, 1]]);
        assert!(normals.iter().all(|n| *n == [0.0; 3]), "{normals:?}");
    }

    #[test]
    fn bounding_box_and_diagonal() {
        let bb = BoundingBox::of(&[[1., -2., 3.], [4., 2., 3.], [2., 0., -9.]]).unwrap();
        assert_eq!(bb.min, [1., -2., -9.]);
        assert_eq!(bb.max, [4., 2., 3.]);
        assert_eq!(bb.size(), [3., 4., 12.]);
        assert_eq!(bb.diagonal(), 13.0);
        assert!(BoundingBox::of(&[]).is_none());
    }

    #[test]
    fn units_guess_for_a_head_in_each_unit() {
        let head_diagonal_m = 0.3;
        assert_eq!(
            LikelyUnits::from_diagonal(head_diagonal_m),
            LikelyUnits::Metres
        );
        assert_eq!(
            LikelyUnits::from_diagonal(head_diagonal_m * 100.0),
            LikelyUnits::Centimetres
        );
        assert_eq!(
            LikelyUnits::from_diagonal(head_diagonal_m * 1000.0),
            LikelyUnits::Millimetres
        );
        assert_eq!(LikelyUnits::from_diagonal(0.0), LikelyUnits::Unknown);
        assert_eq!(LikelyUnits::from_diagonal(1e6), LikelyUnits::Unknown);
        assert_eq!(LikelyUnits::from_diagonal(f64::NAN), LikelyUnits::Unknown);
    }
}
