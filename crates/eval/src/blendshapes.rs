//! Agreement of two blendshape-weight tracks over the same frames: hava's ARKit weights
//! (solved from landmark motion) against another source's scores for the same shape names
//! (MediaPipe's blendshape network on the same video). Per shape: Pearson's r over time and
//! each side's mean and 95th percentile, since two solvers may agree on timing and differ
//! in scale.

use serde::Serialize;

use crate::articulation::{pearson, percentile};

/// One shape's agreement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShapeAgreement {
    pub name: String,
    pub frames: usize,
    /// `None` when either side never moves.
    pub correlation: Option<f64>,
    pub ours_mean: f64,
    pub theirs_mean: f64,
    pub ours_p95: f64,
    pub theirs_p95: f64,
}

/// The agreement of `ours` and `theirs` (the same frames) for the shape `name`.
pub fn agreement(name: &str, ours: &[f64], theirs: &[f64]) -> ShapeAgreement {
    let n = ours.len().min(theirs.len());
    let mean = |v: &[f64]| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    ShapeAgreement {
        name: name.to_string(),
        frames: n,
        correlation: pearson(&ours[..n], &theirs[..n]),
        ours_mean: mean(&ours[..n]),
        theirs_mean: mean(&theirs[..n]),
        ours_p95: percentile(&ours[..n], 95.0),
        theirs_p95: percentile(&theirs[..n], 95.0),
    }
}

/// A Markdown table of agreements (r to 2 decimals, `-` when undefined).
pub fn markdown_table(rows: &[ShapeAgreement]) -> String {
    let mut out = String::from(
        "| shape | r | mean (hava / other) | p95 (hava / other) |\n|---|---|---|---|\n",
    );
    for r in rows {
        let corr = r.correlation.map_or("-".to_string(), |c| format!("{c:.2}"));
        out.push_str(&format!(
            "| {} | {corr} | {:.2} / {:.2} | {:.2} / {:.2} |\n",
            r.name, r.ours_mean, r.theirs_mean, r.ours_p95, r.theirs_p95
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agreement_reads_timing_and_scale_apart() {
        let ours: Vec<f64> = (0..100).map(|i| (i as f64 * 0.2).sin().max(0.0)).collect();
        let theirs: Vec<f64> = ours.iter().map(|x| 0.5 * x + 0.1).collect();
        let a = agreement("jawOpen", &ours, &theirs);
        assert!((a.correlation.unwrap() - 1.0).abs() < 1e-12);
        assert!((a.theirs_mean - (0.5 * a.ours_mean + 0.1)).abs() < 1e-12);
        assert_eq!(agreement("x", &[0.0; 10], &theirs[..10]).correlation, None);
        assert!(markdown_table(&[a]).contains("| jawOpen | 1.00 |"));
    }
}
