//! `hava eval --table RUN...`: several runs' `results.json` laid out as the paper's tables
//! (noiseless, noisy, feature ablation, pose), with the paper's VOCASET numbers beside ours,
//! each paper row labelled "(paper)".
//!
//! A run goes to the noisy table when it was evaluated with noise, else to the noiseless
//! one; checkpoint results of noiseless runs also go to the ablation table by their variant.
//! The paper reports no pose numbers (its pose results are figures), so the pose table holds
//! ours only.

use std::path::PathBuf;

use crate::error::Result;
use crate::report::{markdown_table, read_report};
use crate::results::{EvalReport, ModelResult};

/// One of the paper's rows: method, E_vl (mm), E_ve (mm).
pub type PaperRow = (&'static str, f64, f64);

/// The paper's Table "noiseless audio", VOCASET columns.
pub const PAPER_NOISELESS: [PaperRow; 4] = [
    ("VOCA", 6.384, 1.993),
    ("GDPnet", 6.062, 1.986),
    ("MeshTalk", 6.449, 2.097),
    ("Ours (LG-GCN)", 5.261, 1.814),
];
/// The paper's Table "noisy audio", VOCASET columns (the SNR is not stated in the paper).
pub const PAPER_NOISY: [PaperRow; 4] = [
    ("VOCA", 6.659, 2.014),
    ("GDPnet", 6.480, 2.014),
    ("MeshTalk", 6.621, 2.104),
    ("Ours (LG-GCN)", 6.051, 1.810),
];
/// The paper's feature-ablation table (VOCASET).
pub const PAPER_ABLATION: [PaperRow; 4] = [
    ("L-GCN", 5.300, 1.807),
    ("G-GCN", 5.333, 1.824),
    ("LG-MLP", 5.414, 1.819),
    ("LG-GCN", 5.261, 1.814),
];

/// A run read from disk: where it came from and what it holds.
#[derive(Debug, Clone)]
pub struct Run {
    pub path: PathBuf,
    pub report: EvalReport,
}

/// Reads each `results.json` (or a run folder holding one).
pub fn read_runs(paths: &[PathBuf]) -> Result<Vec<Run>> {
    paths
        .iter()
        .map(|p| {
            let file = if p.is_dir() {
                p.join(crate::report::JSON_FILE)
            } else {
                p.clone()
            };
            Ok(Run {
                report: read_report(&file)?,
                path: file,
            })
        })
        .collect()
}

fn header() -> Vec<String> {
    [
        "method",
        "source",
        "E_vl (mm)",
        "E_ve (mm)",
        "LVE",
        "FDD",
        "MVE (mm)",
    ]
    .map(String::from)
    .to_vec()
}

fn paper_rows(rows: &[PaperRow]) -> Vec<Vec<String>> {
    rows.iter()
        .map(|(name, vl, ve)| {
            vec![
                format!("{name} (paper)"),
                "paper, VOCASET".into(),
                format!("{vl:.3}"),
                format!("{ve:.3}"),
                "-".into(),
                "-".into(),
                "-".into(),
            ]
        })
        .collect()
}

fn source(run: &Run) -> String {
    let noise = run
        .report
        .noise
        .as_ref()
        .map_or_else(String::new, |n| format!(", {} dB SNR", n.snr_db));
    format!(
        "ours, {} ({}){noise}",
        run.report.layout,
        run.path.display()
    )
}

fn our_row(name: String, run: &Run, r: &ModelResult) -> Vec<String> {
    vec![
        name,
        source(run),
        format!("{:.3}", r.mesh.e_vl_mm),
        format!("{:.3}", r.mesh.e_ve_mm),
        format!("{:.4e} {}^2", r.mesh.lve, r.mesh.dataset_unit),
        format!("{:.4e} {}^2", r.mesh.fdd, r.mesh.dataset_unit),
        format!("{:.3}", r.mesh.mve_mm),
    ]
}

fn variant_label(variant: &str) -> String {
    variant.to_ascii_uppercase()
}

/// The paper's tables in Markdown with our runs beside the paper's numbers.
pub fn paper_tables(runs: &[Run]) -> String {
    let mut out = String::from(
        "# Results beside the paper's\n\nRows marked \"(paper)\" are the numbers published in the paper \
         (VOCASET, mm), not measured here. LVE and FDD follow CodeTalker's published code, in dataset \
         units squared; the paper does not report them.\n",
    );
    let mut noiseless = paper_rows(&PAPER_NOISELESS);
    let mut noisy = paper_rows(&PAPER_NOISY);
    let mut ablation = paper_rows(&PAPER_ABLATION);
    let mut pose = Vec::new();
    for run in runs {
        for r in &run.report.results {
            let name = match &r.variant {
                Some(v) => format!("{} [{}]", r.model, variant_label(v)),
                None => r.model.clone(),
            };
            let row = our_row(name.clone(), run, r);
            if run.report.noise.is_some() {
                noisy.push(row);
            } else {
                if let Some(v) = &r.variant {
                    let mut ablation_row = row.clone();
                    ablation_row[0] = format!("{} ({})", variant_label(v), r.model);
                    ablation.push(ablation_row);
                }
                noiseless.push(row);
            }
            if let Some(p) = &r.pose {
                pose.push(vec![
                    name,
                    source(run),
                    format!("{:.4}", p.mean_angle_rad),
                    format!("{:.5}", p.mean_abs_change_rad),
                    format!("{:.4}", p.mean_max_change_rad),
                    p.mean_error_rad
                        .map_or_else(|| "-".into(), |v| format!("{v:.4}")),
                    p.mean_magnitude_error_rad
                        .map_or_else(|| "-".into(), |v| format!("{v:.4}")),
                ]);
            }
        }
    }
    out += "\n## Noiseless audio\n\n";
    out += &markdown_table(&header(), &noiseless);
    out += "\n## Noisy audio\n\n";
    out += &markdown_table(&header(), &noisy);
    out += "\n## Feature ablation\n\n";
    out += &markdown_table(&header(), &ablation);
    out += "\n## Head pose (stage 2)\n\nThe paper shows pose only in figures; these rows are ours.\n\n";
    let pose_header = [
        "model",
        "source",
        "mean |r| (rad)",
        "mean change (rad/frame)",
        "mean max change per sentence (rad)",
        "error to truth (rad)",
        "|r| error (rad)",
    ]
    .map(String::from)
    .to_vec();
    out += &markdown_table(&pose_header, &pose);
    out
}
