//! A run's outputs: the terminal table, `results.json` (the whole [`EvalReport`]),
//! `results.csv` (one row per model and sequence plus an `ALL` row per model),
//! `results.md`, per-vertex mean-error heatmaps on the mesh (`heatmap_<model>.png`, one
//! colour range for all models of the run) and pose curves, predicted against ground truth
//! (`pose_<model>_<sequence>.png`). Every file is written atomically.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use hava_mesh::Mesh;
use hava_render::{Chart, Colormap, ColourScale, HeatmapOptions, Series, save_heatmap};

use crate::articulation::Articulation;
use crate::error::{EvalError, Result};
use crate::options::EvalOptions;
use crate::results::{Artefacts, EvalReport, REPORT_FORMAT};

pub const JSON_FILE: &str = "results.json";
pub const CSV_FILE: &str = "results.csv";
pub const MARKDOWN_FILE: &str = "results.md";

fn write_text(path: &Path, text: &str) -> Result<()> {
    hava_io::atomic::write_atomically(path, |w| w.write_all(text.as_bytes()))
        .map_err(|e| EvalError::io(path, "cannot write", e))
}

/// A file-name-safe form of a label.
fn slug(text: &str) -> String {
    let s: String = text
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    s.trim_matches('_').to_string()
}

pub(crate) fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.digits$}"))
}

/// Writes every output of `report` into `out` (created if needed) and records the picture
/// file names in the report before it is written as JSON.
pub(crate) fn write_outputs(
    report: &mut EvalReport,
    artefacts: &[Artefacts],
    mesh: Option<&Mesh>,
    options: &EvalOptions,
    out: &Path,
) -> Result<()> {
    std::fs::create_dir_all(out)
        .map_err(|e| EvalError::io(out, "cannot create output folder", e))?;
    if options.heatmaps
        && let Some(mesh) = mesh
    {
        let max = artefacts
            .iter()
            .flat_map(|a| a.per_vertex_mm.iter().copied())
            .fold(0.0f64, f64::max);
        let scale = ColourScale::new(Colormap::Viridis, 0.0, (max as f32).max(1e-6))?;
        for (result, art) in report.results.iter_mut().zip(artefacts) {
            let name = format!("heatmap_{}.png", slug(&result.model));
            let values: Vec<f32> = art.per_vertex_mm.iter().map(|&v| v as f32).collect();
            let title = format!("{}: mean vertex error", result.model);
            save_heatmap(
                out.join(&name),
                mesh,
                &values,
                &HeatmapOptions::new(scale.clone(), &title, "mm"),
            )?;
            result.heatmap = Some(name);
        }
    }
    for (result, art) in report.results.iter_mut().zip(artefacts) {
        for (key, predicted, truth) in &art.pose_tracks {
            let name = format!("pose_{}_{}.png", slug(&result.model), slug(key));
            let dt = 1.0 / predicted.fps();
            let mut chart = Chart::new(&format!("{key}: head rotation, {}", result.model))
                .x_label("time (s)")
                .y_label("|rotation| (rad)")
                .with_series(Series::from_values(
                    "predicted",
                    &predicted.magnitudes(),
                    0.0,
                    dt,
                ));
            if let Some(truth) = truth {
                chart = chart.with_series(
                    Series::from_values("ground truth", &truth.magnitudes(), 0.0, dt).dashed(),
                );
            }
            chart.save_png(out.join(&name))?;
            result.pose_plots.push(name);
        }
    }
    let json = serde_json::to_string_pretty(report)
        .map_err(|e| EvalError::Input(format!("cannot serialise the report: {e}")))?;
    write_text(&out.join(JSON_FILE), &(json + "\n"))?;
    write_text(&out.join(CSV_FILE), &csv(report))?;
    write_text(&out.join(MARKDOWN_FILE), &markdown(report))?;
    Ok(())
}

/// Reads a `results.json` a run wrote.
pub fn read_report(path: &Path) -> Result<EvalReport> {
    let text =
        std::fs::read_to_string(path).map_err(|e| EvalError::io(path, "cannot read results", e))?;
    let report: EvalReport = serde_json::from_str(&text)
        .map_err(|e| EvalError::format(path, format!("not a hava-eval results file: {e}")))?;
    if report.format != REPORT_FORMAT {
        return Err(EvalError::format(
            path,
            format!(
                "format {:?}, this build reads {REPORT_FORMAT:?}",
                report.format
            ),
        ));
    }
    Ok(report)
}

/// CSV header of [`csv`].
pub const CSV_COLUMNS: [&str; 19] = [
    "model",
    "sequence",
    "frames",
    "e_vl_mm",
    "e_ve_mm",
    "lve",
    "fdd",
    "mve_mm",
    "pose_mean_angle_rad",
    "pose_mean_abs_change_rad",
    "pose_max_change_rad",
    "pose_mean_error_rad",
    "pose_mean_magnitude_error_rad",
    "lip_gap_corr",
    "lip_gap_amplitude",
    "mouth_width_corr",
    "mouth_width_amplitude",
    "closure_recall",
    "closure_precision",
];

fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// One row per model and sequence, then an `ALL` row per model (LVE and FDD in dataset
/// units squared, full precision).
pub fn csv(report: &EvalReport) -> String {
    let mut out = CSV_COLUMNS.join(",") + "\n";
    let num = |v: Option<f64>| v.map_or_else(String::new, |v| format!("{v:e}"));
    for r in &report.results {
        let model = csv_field(&r.model);
        for s in &r.sequences {
            let p = s.pose.as_ref();
            let _ = writeln!(
                out,
                "{model},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                csv_field(&s.mesh.key),
                s.mesh.frames,
                num(Some(s.mesh.e_vl_mm)),
                num(Some(s.mesh.e_ve_mm)),
                num(Some(s.mesh.lve)),
                num(Some(s.mesh.fdd)),
                num(Some(s.mesh.mve_mm)),
                num(p.map(|p| p.mean_angle_rad)),
                num(p.map(|p| p.mean_abs_change_rad)),
                num(p.map(|p| p.max_change_rad)),
                num(p.and_then(|p| p.mean_error_rad)),
                num(p.and_then(|p| p.mean_magnitude_error_rad)),
                articulation_csv(s.articulation.as_ref()),
            );
        }
        let m = &r.mesh;
        let p = r.pose.as_ref();
        let _ = writeln!(
            out,
            "{model},ALL,{},{},{},{},{},{},{},{},{},{},{},{}",
            m.frames,
            num(Some(m.e_vl_mm)),
            num(Some(m.e_ve_mm)),
            num(Some(m.lve)),
            num(Some(m.fdd)),
            num(Some(m.mve_mm)),
            num(p.map(|p| p.mean_angle_rad)),
            num(p.map(|p| p.mean_abs_change_rad)),
            num(p.map(|p| p.max_change_rad)),
            num(p.and_then(|p| p.mean_error_rad)),
            num(p.and_then(|p| p.mean_magnitude_error_rad)),
            articulation_csv(r.articulation.as_ref()),
        );
    }
    out
}

/// The six articulation CSV cells (empty where not measured or undefined).
fn articulation_csv(a: Option<&Articulation>) -> String {
    let num = |v: Option<f64>| v.map_or_else(String::new, |v| format!("{v:e}"));
    let cells = match a {
        None => vec![String::new(); 6],
        Some(a) => vec![
            num(a.lip_gap.correlation),
            num(a.lip_gap.amplitude_ratio),
            num(a.mouth_width.correlation),
            num(a.mouth_width.amplitude_ratio),
            num(a.closure.recall),
            num(a.closure.precision),
        ],
    };
    cells.join(",")
}

/// Header and rows of the per-phoneme-class articulation table (synthetic corpora):
/// mean gap and width change from the template, truth and each model.
pub fn articulation_class_rows(report: &EvalReport) -> (Vec<String>, Vec<Vec<String>>) {
    let measured: Vec<_> = report
        .results
        .iter()
        .filter_map(|r| r.articulation.as_ref().map(|a| (r, a)))
        .filter(|(_, a)| !a.per_class.is_empty())
        .collect();
    let mut header = strings(&["phoneme class", "frames", "truth gap / width (mm)"]);
    for (r, _) in &measured {
        header.push(format!("{} gap / width (mm)", r.model));
        header.push(format!("{} closure recall", r.model));
    }
    let Some((_, first)) = measured.first() else {
        return (header, Vec::new());
    };
    let rows = first
        .per_class
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let mut row = vec![
                c.class.clone(),
                c.frames.to_string(),
                format!("{:+.2} / {:+.2}", c.truth_gap_mm, c.truth_width_mm),
            ];
            for (_, a) in &measured {
                match a.per_class.get(i) {
                    Some(m) => {
                        row.push(format!(
                            "{:+.2} / {:+.2}",
                            m.predicted_gap_mm, m.predicted_width_mm
                        ));
                        row.push(opt(m.closure_recall, 2));
                    }
                    None => row.extend(["-".to_string(), "-".to_string()]),
                }
            }
            row
        })
        .collect();
    (header, rows)
}

fn strings(cells: &[&str]) -> Vec<String> {
    cells.iter().map(|c| c.to_string()).collect()
}

/// Header and rows of the articulation table (models with articulation measured).
pub fn articulation_rows(report: &EvalReport) -> (Vec<String>, Vec<Vec<String>>) {
    let header = [
        "model",
        "gap r",
        "gap amplitude",
        "width r",
        "width amplitude",
        "closure recall",
        "closure precision",
        "gap p5-p95 (mm)",
        "width p5-p95 (mm)",
    ]
    .map(String::from)
    .to_vec();
    let mut rows = Vec::new();
    let mut truth = None;
    for r in &report.results {
        let Some(a) = &r.articulation else { continue };
        let (g, w) = (&a.lip_gap, &a.mouth_width);
        rows.push(vec![
            r.model.clone(),
            opt(g.correlation, 3),
            opt(g.amplitude_ratio, 3),
            opt(w.correlation, 3),
            opt(w.amplitude_ratio, 3),
            opt(a.closure.recall, 3),
            opt(a.closure.precision, 3),
            format!("{:.2}-{:.2}", g.predicted_p5_mm, g.predicted_p95_mm),
            format!("{:.2}-{:.2}", w.predicted_p5_mm, w.predicted_p95_mm),
        ]);
        truth.get_or_insert_with(|| {
            vec![
                "ground truth".into(),
                "-".into(),
                "-".into(),
                "-".into(),
                "-".into(),
                format!("({} closed frames)", a.closure.truth_closed_frames),
                "-".into(),
                format!("{:.2}-{:.2}", g.truth_p5_mm, g.truth_p95_mm),
                format!("{:.2}-{:.2}", w.truth_p5_mm, w.truth_p95_mm),
            ]
        });
    }
    rows.extend(truth);
    (header, rows)
}

/// Header and rows of the mesh summary table.
fn mesh_rows(report: &EvalReport) -> (Vec<String>, Vec<Vec<String>>) {
    let unit = report
        .results
        .first()
        .map_or_else(|| "unit".into(), |r| r.mesh.dataset_unit.clone());
    let header = vec![
        "model".into(),
        "E_vl (mm)".into(),
        "E_ve (mm)".into(),
        format!("LVE (CodeTalker, {unit}^2)"),
        format!("FDD (CodeTalker, {unit}^2)"),
        "MVE (mm)".into(),
    ];
    let rows = report
        .results
        .iter()
        .map(|r| {
            vec![
                r.model.clone(),
                format!("{:.3}", r.mesh.e_vl_mm),
                format!("{:.3}", r.mesh.e_ve_mm),
                format!("{:.4e}", r.mesh.lve),
                format!("{:.4e}", r.mesh.fdd),
                format!("{:.3}", r.mesh.mve_mm),
            ]
        })
        .collect();
    (header, rows)
}

/// Header and rows of the pose table (models with a stage-2 track, and the ground truth).
fn pose_rows(report: &EvalReport) -> (Vec<String>, Vec<Vec<String>>) {
    let header = [
        "model",
        "mean |r| (rad)",
        "max |r| (rad)",
        "mean change (rad/frame)",
        "mean max change per sentence (rad)",
        "error to truth (rad)",
        "|r| error (rad)",
    ]
    .map(String::from)
    .to_vec();
    let mut rows = Vec::new();
    let mut truth_row = None;
    for r in &report.results {
        if let Some(p) = &r.pose {
            rows.push(vec![
                r.model.clone(),
                format!("{:.4}", p.mean_angle_rad),
                format!("{:.4}", p.max_angle_rad),
                format!("{:.5}", p.mean_abs_change_rad),
                format!("{:.4}", p.mean_max_change_rad),
                opt(p.mean_error_rad, 4),
                opt(p.mean_magnitude_error_rad, 4),
            ]);
        }
        if truth_row.is_none()
            && let Some(t) = &r.ground_truth_pose
        {
            truth_row = Some(vec![
                "ground truth".into(),
                format!("{:.4}", t.mean_angle_rad),
                format!("{:.4}", t.max_angle_rad),
                format!("{:.5}", t.mean_abs_change_rad),
                format!("{:.4}", t.mean_max_change_rad),
                "-".into(),
                "-".into(),
            ]);
        }
    }
    rows.extend(truth_row);
    (header, rows)
}

/// A Markdown table: the header row, the separator, one line per row.
pub fn markdown_table(header: &[String], rows: &[Vec<String>]) -> String {
    let mut out = format!(
        "| {} |\n|{}|\n",
        header.join(" | "),
        vec!["---"; header.len()].join("|")
    );
    for row in rows {
        let _ = writeln!(out, "| {} |", row.join(" | "));
    }
    out
}

/// Columns padded to their widest cell, for the terminal.
fn aligned_table(header: &[String], rows: &[Vec<String>]) -> String {
    let widths: Vec<usize> = (0..header.len())
        .map(|c| {
            rows.iter()
                .map(|r| r[c].chars().count())
                .chain([header[c].chars().count()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let line = |cells: &[String]| {
        cells
            .iter()
            .zip(&widths)
            .enumerate()
            .map(|(i, (c, w))| {
                if i == 0 {
                    format!("{c:<w$}")
                } else {
                    format!("{c:>w$}")
                }
            })
            .collect::<Vec<_>>()
            .join("  ")
    };
    let mut out = line(header) + "\n";
    out += &widths
        .iter()
        .map(|w| "-".repeat(*w))
        .collect::<Vec<_>>()
        .join("  ");
    out += "\n";
    for row in rows {
        out += &line(row);
        out += "\n";
    }
    out
}

fn describe(report: &EvalReport) -> String {
    let noise = report.noise.as_ref().map_or_else(
        || "noiseless audio".into(),
        |n| format!("white noise at {} dB SNR (seed {})", n.snr_db, n.seed),
    );
    format!(
        "{} ({}), split {}: {} sequences, {} frames at {} fps, {}; regions: {} (lips {}, eyes {}, upper face {})",
        report.dataset,
        report.layout,
        report.split,
        report.sequences.len(),
        report.frames,
        report.fps,
        noise,
        report.regions.source,
        report.regions.lips,
        report.regions.eyes,
        report.regions.upper_face,
    )
}

/// The run as plain text for the terminal.
pub fn terminal_table(report: &EvalReport) -> String {
    let mut out = describe(report) + "\n\n";
    let (header, rows) = mesh_rows(report);
    out += &aligned_table(&header, &rows);
    let (header, rows) = articulation_rows(report);
    if !rows.is_empty() {
        out += "\narticulation (pooled over sequences)\n";
        out += &aligned_table(&header, &rows);
    }
    let (header, rows) = pose_rows(report);
    if !rows.is_empty() {
        out += "\nhead pose\n";
        out += &aligned_table(&header, &rows);
    }
    for r in &report.results {
        for note in &r.notes {
            let _ = writeln!(out, "note ({}): {note}", r.model);
        }
    }
    out
}

/// The run as Markdown (`results.md`).
pub fn markdown(report: &EvalReport) -> String {
    let mut out = format!("# hava eval\n\n{}\n\n", describe(report));
    let (header, rows) = mesh_rows(report);
    out += &markdown_table(&header, &rows);
    let (header, rows) = articulation_rows(report);
    if !rows.is_empty() {
        out += "\n## Articulation\n\n";
        out += &markdown_table(&header, &rows);
        out += "\nLip gap (inner-lip midline) and mouth width (outer corners) over time: Pearson r \
                with the truth and the amplitude ratio (p95 - p5 of the prediction over the \
                truth's), pooled over sequences relative to each template; closure recall: of \
                the frames whose true gap is < 1 mm, the share where the predicted gap is < 1.5 \
                mm; precision the converse.\n";
        let (header, rows) = articulation_class_rows(report);
        if !rows.is_empty() {
            out += "\n### Per phoneme class\n\nMean change from the template over the frames of each \
                    phoneme class (the corpus's phoneme timings): inner-lip gap / mouth width.\n\n";
            out += &markdown_table(&header, &rows);
        }
    }
    let (header, rows) = pose_rows(report);
    if !rows.is_empty() {
        out += "\n## Head pose\n\n";
        out += &markdown_table(&header, &rows);
    }
    let notes: Vec<String> = report
        .results
        .iter()
        .flat_map(|r| r.notes.iter().map(move |n| format!("- {}: {n}", r.model)))
        .collect();
    if !notes.is_empty() {
        out += "\n## Notes\n\n";
        out += &notes.join("\n");
        out += "\n";
    }
    out += "\nE_vl / E_ve: per frame the max over the lip / eye region of the vertex error, \
            mean over all frames (the paper). LVE: per frame the max over lip vertices of the \
            squared error, mean over frames; FDD: mean over sequences of the upper face's \
            motion std of the truth minus the prediction's (CodeTalker's published code).\n";
    out
}
