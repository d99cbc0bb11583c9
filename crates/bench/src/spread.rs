//! `hava bench --repeat N`: the ratios that decide the performance targets, over repeated
//! runs in one invocation, as min / median / max. The machine's speed drifts with load, so
//! one run's ratio can mislead; the spread shows how steady each is.

use std::fmt;

use crate::inference::BenchReport;
use crate::train_step::TrainStepReport;

/// Min, median and max of one ratio over the runs that measured it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    pub min: f64,
    pub median: f64,
    pub max: f64,
    pub runs: usize,
}

impl Spread {
    /// `None` when no run measured it (every value missing or not finite).
    pub fn of(values: impl IntoIterator<Item = Option<f64>>) -> Option<Self> {
        let mut v: Vec<f64> = values
            .into_iter()
            .flatten()
            .filter(|x| x.is_finite())
            .collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Some(Self {
            min: v[0],
            median,
            max: v[n - 1],
            runs: n,
        })
    }
}

/// One named ratio and its spread (`None`: not measured, e.g. PyTorch absent).
#[derive(Debug, Clone, PartialEq)]
pub struct RatioRow {
    pub what: String,
    /// The target the README states, for the eye (`None`: no target).
    pub target: Option<&'static str>,
    pub spread: Option<Spread>,
}

/// The spread of the deciding ratios over repeated runs.
#[derive(Debug, Clone, PartialEq)]
pub struct RepeatSummary {
    pub cpu_features: Vec<&'static str>,
    pub rows: Vec<RatioRow>,
}

impl RepeatSummary {
    /// Per mesh of the inference runs: stage 1 against PyTorch's best thread setting, and
    /// GraphConv's FLOP rate against the same run's GEMM rate; then the training step
    /// against PyTorch's. Meshes are matched by label across runs.
    pub fn new(inference: &[BenchReport], train: &[TrainStepReport]) -> Self {
        let mut cpu_features: Vec<&'static str> =
            inference.iter().map(|r| r.cpu_features).collect();
        cpu_features.dedup();
        let mut rows = Vec::new();
        let labels: Vec<String> = inference
            .first()
            .map(|r| r.meshes.iter().map(|m| m.label.clone()).collect())
            .unwrap_or_default();
        for label in &labels {
            let meshes = || {
                inference
                    .iter()
                    .map(move |r| (r, r.meshes.iter().find(|m| &m.label == label)))
            };
            rows.push(RatioRow {
                what: format!("{label}: fast stage 1 vs PyTorch's best (x faster)"),
                target: Some(">= 4"),
                spread: Spread::of(meshes().map(|(_, m)| {
                    let m = m?;
                    let torch = m.torch.as_ref().ok()?;
                    Some(torch.rtf_best / m.fast_rtf)
                })),
            });
            rows.push(RatioRow {
                what: format!("{label}: GraphConv rate / GEMM rate of the run (%)"),
                target: Some(">= 60"),
                spread: Spread::of(
                    meshes().map(|(r, m)| Some(100.0 * m?.graph_conv_gflops / r.gemm_gflops)),
                ),
            });
        }
        if !train.is_empty() {
            rows.push(RatioRow {
                what: "training step: fused FsM op vs PyTorch's best (x faster)".into(),
                target: Some(">= 1.3"),
                spread: Spread::of(train.iter().map(|t| {
                    let torch = t.torch.as_ref().ok()?;
                    Some(torch.seconds_best / t.fused.as_secs_f64())
                })),
            });
            rows.push(RatioRow {
                what: "training step: fused FsM op vs composite candle layers (x faster)".into(),
                target: None,
                spread: Spread::of(
                    train
                        .iter()
                        .map(|t| Some(t.composite.as_secs_f64() / t.fused.as_secs_f64())),
                ),
            });
        }
        Self { cpu_features, rows }
    }
}

impl fmt::Display for RepeatSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "spread over repeated runs (dispatch: {})",
            self.cpu_features.join(", ")
        )?;
        writeln!(
            f,
            "  {:<66} {:>7} {:>8} {:>7} {:>5} {:>7}",
            "ratio", "min", "median", "max", "runs", "target"
        )?;
        for row in &self.rows {
            match row.spread {
                Some(s) => writeln!(
                    f,
                    "  {:<66} {:>7.2} {:>8.2} {:>7.2} {:>5} {:>7}",
                    row.what,
                    s.min,
                    s.median,
                    s.max,
                    s.runs,
                    row.target.unwrap_or("-")
                )?,
                None => writeln!(f, "  {:<66} not measured", row.what)?,
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_takes_the_middle_and_skips_what_was_not_measured() {
        let s = Spread::of([Some(3.0), None, Some(1.0), Some(f64::NAN), Some(2.0)]).unwrap();
        assert_eq!((s.min, s.median, s.max, s.runs), (1.0, 2.0, 3.0, 3));
        let even = Spread::of([Some(4.0), Some(1.0), Some(2.0), Some(3.0)]).unwrap();
        assert_eq!(even.median, 2.5);
        assert_eq!(Spread::of([None, Some(f64::INFINITY)]), None);
    }
}
