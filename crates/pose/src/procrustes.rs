//! Fitting a similarity transform between corresponding point sets.

use crate::PoseError;
use crate::rotation::{Matrix4, nearest_rotation};

/// The similarity `target ~ s R source + t` minimising the weighted squared error, as a
/// row-major 4 x 4 matrix (column-vector convention, as [`Similarity::from_matrix4`] reads).
/// Weighted Umeyama: the rotation is the nearest rotation to the weighted cross-covariance.
pub fn fit_similarity(
    source: &[[f64; 3]],
    target: &[[f64; 3]],
    weights: &[f64],
) -> Result<Matrix4, PoseError> {
    let total: f64 = weights.iter().sum();
    let mean = |pts: &[[f64; 3]]| -> [f64; 3] {
        std::array::from_fn(|k| pts.iter().zip(weights).map(|(p, w)| p[k] * w).sum::<f64>() / total)
    };
    let (cs, ct) = (mean(source), mean(target));
    // Cross-covariance of the centred sets, and the source's spread.
    let mut cov = [[0.0; 3]; 3];
    let mut spread = 0.0;
    for ((s, t), &w) in source.iter().zip(target).zip(weights) {
        if w == 0.0 {
            continue;
        }
        let ds: [f64; 3] = std::array::from_fn(|k| s[k] - cs[k]);
        let dt: [f64; 3] = std::array::from_fn(|k| t[k] - ct[k]);
        for r in 0..3 {
            for c in 0..3 {
                cov[r][c] += w * dt[r] * ds[c];
            }
        }
        spread += w * (ds[0] * ds[0] + ds[1] * ds[1] + ds[2] * ds[2]);
    }
    let rotation = nearest_rotation(cov)?;
    // s = trace(R^T C) / spread.
    let mut trace = 0.0;
    for r in 0..3 {
        for c in 0..3 {
            trace += rotation[r][c] * cov[r][c];
        }
    }
    let scale = trace / spread;
    let mut m = [[0.0; 4]; 4];
    for r in 0..3 {
        let rotated_mean: f64 = (0..3).map(|c| rotation[r][c] * cs[c]).sum();
        for c in 0..3 {
            m[r][c] = scale * rotation[r][c];
        }
        m[r][3] = ct[r] - scale * rotated_mean;
    }
    m[3][3] = 1.0;
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Rotation;

    #[test]
    fn fit_similarity_recovers_a_similarity() {
        let source: Vec<[f64; 3]> = (0..20)
            .map(|i| {
                let t = i as f64;
                [t.sin() * 3.0, (t * 0.7).cos() * 2.0, (t * 1.3).sin()]
            })
            .collect();
        let weights: Vec<f64> = (0..20).map(|i| 0.5 + (i % 3) as f64).collect();
        let r = Rotation::from_rotvec([0.2, -0.4, 0.1]).to_matrix();
        let target: Vec<[f64; 3]> = source
            .iter()
            .map(|p| {
                std::array::from_fn(|k| {
                    1.7 * (0..3).map(|c| r[k][c] * p[c]).sum::<f64>() + [1.0, -2.0, 30.0][k]
                })
            })
            .collect();
        let m = fit_similarity(&source, &target, &weights).unwrap();
        for k in 0..3 {
            for c in 0..3 {
                assert!((m[k][c] - 1.7 * r[k][c]).abs() < 1e-9);
            }
        }
        assert!((m[2][3] - 30.0).abs() < 1e-9);
    }
}
