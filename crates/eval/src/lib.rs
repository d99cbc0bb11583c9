//! hava's evaluation: the paper's metrics and the ones later papers quote ([`metrics`]:
//! E_vl, E_ve, LVE, FDD, MVE, pose metrics, as streaming accumulators), the evaluator that
//! runs a checkpoint or a baseline over a dataset split ([`evaluate`]: `hava eval`), its
//! reports ([`report`]: terminal table, JSON, CSV, Markdown, heatmaps, pose curves), and the
//! paper's tables laid out from several runs ([`tables`]: `hava eval --table`).
//!
//! Region masks come from FLAME's `FLAME_masks.pkl` or a `regions.json` ([`regions`]).
//! This crate knows nothing of terminals beyond returning text; the CLI prints it.
//!
//! ```no_run
//! use hava_eval::{EvalOptions, ModelChoice};
//!
//! let mut options = EvalOptions::new(
//!     "vocaset",
//!     vec![ModelChoice::parse("run/best.safetensors"), ModelChoice::StaticTemplate],
//! );
//! options.regions = Some("FLAME_masks.pkl".into());
//! options.topology = Some("FLAME_sample.ply".into());
//! options.out = Some("eval-out".into());
//! let report = hava_eval::run(&options, &())?;
//! println!("{}", hava_eval::report::terminal_table(&report));
//! # Ok::<(), hava_eval::EvalError>(())
//! ```

pub mod articulation;
pub mod blendshapes;
mod error;
pub mod evaluate;
pub mod metrics;
pub mod options;
pub mod regions;
pub mod report;
pub mod results;
pub mod tables;
pub mod tracked;

pub use articulation::{Articulation, ArticulationAccumulator, Landmarks};
pub use error::{EvalError, Result};
pub use evaluate::run;
pub use metrics::{
    MeshMetrics, MeshMetricsAccumulator, MetricRegions, PoseMetrics, PoseMetricsAccumulator,
    SequenceMeshMetrics, SequencePoseMetrics,
};
pub use options::{EvalOptions, ModelChoice};
pub use results::{
    EvalReport, LandmarkSummary, ModelResult, NoiseSetting, RegionSummary, SequenceResult,
};
