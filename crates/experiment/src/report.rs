//! The experiment's report: `report.md` (tables, figures, how it was made) and
//! `report.json` (the same numbers, for machines), both from an [`Outcome`].

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use hava_eval::report::markdown_table;
use hava_eval::tables::{Run, paper_tables};
use hava_eval::{EvalReport, ModelResult};
use serde_json::{Value, json};

use crate::options::{VARIANTS, noise_slug};
use crate::outcome::{EvaluationRecord, Outcome};
use crate::plan::{Condition, CorpusPlan};

/// Format tag of `report.json`.
pub const REPORT_FORMAT: &str = "hava-experiment/1";

fn noise_label(snr: Option<f64>) -> String {
    snr.map_or_else(|| "none".into(), |db| format!("{db:.0} dB SNR"))
}

fn f(v: f64, digits: usize) -> String {
    format!("{v:.digits$}")
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.digits$}"))
}

fn strings(cells: &[&str]) -> Vec<String> {
    cells.iter().map(|s| s.to_string()).collect()
}

/// Turns the `# `/`## ` headings of embedded Markdown into `## `/`### `.
fn demote(markdown: &str) -> String {
    markdown
        .lines()
        .map(|l| {
            if l.starts_with('#') {
                format!("#{l}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn records(o: &Outcome, c: Condition) -> impl Iterator<Item = &EvaluationRecord> {
    o.evaluations.iter().filter(move |e| e.condition == c)
}

fn record(o: &Outcome, c: Condition, snr: Option<f64>) -> Option<&EvaluationRecord> {
    records(o, c).find(|e| e.noise_snr_db == snr)
}

fn result<'a>(r: &'a EvalReport, model: &str) -> Option<&'a ModelResult> {
    r.results.iter().find(|m| m.model == model)
}

/// Model names in report order: the variants, then the baselines.
fn model_names(o: &Outcome) -> Vec<String> {
    o.evaluations
        .first()
        .map(|e| e.report.results.iter().map(|r| r.model.clone()).collect())
        .unwrap_or_default()
}

fn mesh_cells(r: &ModelResult) -> Vec<String> {
    vec![
        f(r.mesh.e_vl_mm, 3),
        f(r.mesh.e_ve_mm, 3),
        f(r.mesh.mve_mm, 3),
        format!("{:.4e}", r.mesh.lve),
        format!("{:.4e}", r.mesh.fdd),
        opt(
            r.articulation.as_ref().and_then(|a| a.lip_gap.correlation),
            3,
        ),
        opt(
            r.articulation
                .as_ref()
                .and_then(|a| a.lip_gap.amplitude_ratio),
            2,
        ),
        opt(
            r.articulation
                .as_ref()
                .and_then(|a| a.mouth_width.correlation),
            3,
        ),
        opt(
            r.articulation
                .as_ref()
                .and_then(|a| a.mouth_width.amplitude_ratio),
            2,
        ),
        opt(r.articulation.as_ref().and_then(|a| a.closure.recall), 2),
    ]
}

fn mesh_header(first: &[&str]) -> Vec<String> {
    let mut h = strings(first);
    h.extend(strings(&[
        "E_vl (mm)",
        "E_ve (mm)",
        "MVE (mm)",
        "LVE (m^2)",
        "FDD (m^2)",
        "gap r",
        "gap amp.",
        "width r",
        "width amp.",
        "closure recall",
    ]));
    h
}

/// Every model under every noise setting of one condition.
fn condition_table(o: &Outcome, c: Condition) -> String {
    let mut rows = Vec::new();
    for e in records(o, c) {
        for r in &e.report.results {
            let mut row = vec![r.model.clone(), noise_label(e.noise_snr_db)];
            row.extend(mesh_cells(r));
            rows.push(row);
        }
    }
    markdown_table(&mesh_header(&["model", "noise"]), &rows)
}

/// The language of a sequence key, from the plan's subjects.
fn language_of(plan: &CorpusPlan, key: &str) -> Option<String> {
    plan.subjects
        .iter()
        .filter(|s| key.starts_with(&format!("{}_", s.plan.name)))
        .max_by_key(|s| s.plan.name.len())
        .map(|s| s.language.clone())
}

/// Frame-weighted E_vl per language (the pooled per-frame mean, as the metric is).
fn per_language(plan: &CorpusPlan, r: &ModelResult) -> BTreeMap<String, f64> {
    let mut sums: BTreeMap<String, (f64, f64)> = BTreeMap::new();
    for s in &r.sequences {
        if let Some(lang) = language_of(plan, &s.mesh.key) {
            let e = sums.entry(lang).or_default();
            e.0 += s.mesh.e_vl_mm * s.mesh.frames as f64;
            e.1 += s.mesh.frames as f64;
        }
    }
    sums.into_iter()
        .map(|(l, (s, n))| (l, if n > 0.0 { s / n } else { f64::NAN }))
        .collect()
}

fn cross_language(o: &Outcome) -> String {
    let mut out = condition_table(o, Condition::CrossLanguage);
    if let Some(e) = record(o, Condition::CrossLanguage, None) {
        let langs: Vec<String> = e
            .report
            .results
            .first()
            .map(|r| per_language(&o.plan, r).into_keys().collect())
            .unwrap_or_default();
        let mut header = vec!["model (noiseless), E_vl (mm) by language".to_string()];
        header.extend(langs.iter().cloned());
        let rows: Vec<Vec<String>> = e
            .report
            .results
            .iter()
            .map(|r| {
                let by = per_language(&o.plan, r);
                let mut row = vec![r.model.clone()];
                row.extend(langs.iter().map(|l| opt(by.get(l).copied(), 3)));
                row
            })
            .collect();
        out += "\n";
        out += &markdown_table(&header, &rows);
    }
    out
}

fn unseen_template(o: &Outcome) -> String {
    let mut header = mesh_header(&["model", "noise"]);
    header.truncate(5);
    header[2] = "E_vl unseen heads (mm)".into();
    header[3] = "E_ve unseen heads (mm)".into();
    header[4] = "MVE unseen heads (mm)".into();
    header.extend(strings(&[
        "E_vl seen heads (mm)",
        "E_ve seen heads (mm)",
        "MVE seen heads (mm)",
    ]));
    let mut rows = Vec::new();
    for e in records(o, Condition::UnseenTemplate) {
        let seen = record(o, Condition::HeldOutSentences, e.noise_snr_db);
        for r in &e.report.results {
            let s = seen.and_then(|s| result(&s.report, &r.model));
            rows.push(vec![
                r.model.clone(),
                noise_label(e.noise_snr_db),
                f(r.mesh.e_vl_mm, 3),
                f(r.mesh.e_ve_mm, 3),
                f(r.mesh.mve_mm, 3),
                opt(s.map(|s| s.mesh.e_vl_mm), 3),
                opt(s.map(|s| s.mesh.e_ve_mm), 3),
                opt(s.map(|s| s.mesh.mve_mm), 3),
            ]);
        }
    }
    markdown_table(&header, &rows)
}

fn pose_table(o: &Outcome) -> String {
    let header = strings(&[
        "condition",
        "noise",
        "model",
        "mean |r| pred / truth (rad)",
        "mean change pred / truth (rad/frame)",
        "mean max change pred / truth (rad)",
        "error to truth (rad)",
        "zero-pose error (rad)",
        "|r| error (rad)",
    ]);
    let mut rows = Vec::new();
    for e in &o.evaluations {
        for r in &e.report.results {
            let Some(p) = &r.pose else { continue };
            let t = r.ground_truth_pose.as_ref();
            rows.push(vec![
                e.condition.slug().to_string(),
                noise_label(e.noise_snr_db),
                r.model.clone(),
                format!(
                    "{:.4} / {}",
                    p.mean_angle_rad,
                    opt(t.map(|t| t.mean_angle_rad), 4)
                ),
                format!(
                    "{:.5} / {}",
                    p.mean_abs_change_rad,
                    opt(t.map(|t| t.mean_abs_change_rad), 5)
                ),
                format!(
                    "{:.4} / {}",
                    p.mean_max_change_rad,
                    opt(t.map(|t| t.mean_max_change_rad), 4)
                ),
                opt(p.mean_error_rad, 4),
                // The zero pose's geodesic error is the truth's own angle.
                opt(t.map(|t| t.mean_angle_rad), 4),
                opt(p.mean_magnitude_error_rad, 4),
            ]);
        }
    }
    markdown_table(&header, &rows)
}

/// Per condition and noise: the variant with the lowest E_vl, and how LG-GCN fared.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Verdict {
    pub settings: usize,
    /// Settings where LG-GCN had the lowest E_vl of the four variants.
    pub lg_gcn_best_e_vl: usize,
    /// Settings where LG-GCN's E_vl was below the static template's.
    pub lg_gcn_beats_template_e_vl: usize,
    /// (condition, noise, best variant by E_vl).
    pub best: Vec<(String, String, String)>,
}

pub fn verdict(evaluations: &[EvaluationRecord]) -> Verdict {
    let variants: Vec<&str> = VARIANTS.iter().map(|v| v.name()).collect();
    let mut v = Verdict {
        settings: 0,
        lg_gcn_best_e_vl: 0,
        lg_gcn_beats_template_e_vl: 0,
        best: Vec::new(),
    };
    for e in evaluations {
        let Some(best) = e
            .report
            .results
            .iter()
            .filter(|r| r.variant.as_deref().is_some_and(|x| variants.contains(&x)))
            .min_by(|a, b| a.mesh.e_vl_mm.total_cmp(&b.mesh.e_vl_mm))
        else {
            continue;
        };
        v.settings += 1;
        let name = best.variant.clone().unwrap_or_default();
        if name == "lg-gcn" {
            v.lg_gcn_best_e_vl += 1;
        }
        let lg = e
            .report
            .results
            .iter()
            .find(|r| r.variant.as_deref() == Some("lg-gcn"));
        let template = e
            .report
            .results
            .iter()
            .find(|r| r.kind == "static-template");
        if let (Some(lg), Some(t)) = (lg, template)
            && lg.mesh.e_vl_mm < t.mesh.e_vl_mm
        {
            v.lg_gcn_beats_template_e_vl += 1;
        }
        v.best
            .push((e.condition.slug().into(), noise_slug(e.noise_snr_db), name));
    }
    v
}

fn corpus_section(o: &Outcome, out: &mut String) {
    let total_frames = o.corpus.frames;
    let _ = writeln!(
        out,
        "Template `{}` ({} vertices), {} fps, seed {}; {} subjects, {} sequences, {} frames, {:.1} s of espeak-ng speech ({} Hz), generated in {:.1} s.\n",
        o.template.display(),
        o.evaluations.first().map_or(0, |e| e.report.vertices),
        o.sizes.fps,
        o.seed,
        o.corpus.subjects.len(),
        o.corpus.sequences,
        total_frames,
        o.corpus.audio_seconds,
        o.corpus.sample_rate,
        o.corpus.elapsed_seconds,
    );
    *out += &split_table(o);
    held_out_note(o, out);
    let _ = writeln!(
        out,
        "Speech-content features: **{}** ({} values per frame), precomputed in {:.1} s.{}\n",
        o.features.backend,
        o.features.dim,
        o.feature_seconds,
        o.features
            .note
            .as_ref()
            .map_or_else(String::new, |n| format!(" **Note:** {n}."))
    );
}

/// Sequences, frames, seconds and voices per split.
fn split_table(o: &Outcome) -> String {
    let mut counts: BTreeMap<String, (usize, usize, f64, Vec<String>)> = BTreeMap::new();
    for s in &o.corpus.subjects {
        let planned = o.plan.subjects.iter().find(|p| p.plan.name == s.name);
        for (i, q) in s.sequences.iter().enumerate() {
            let n = i + 1;
            let split = planned
                .and_then(|p| p.ranges.iter().find(|(_, a, b)| n >= *a && n <= *b))
                .map_or("?".to_string(), |r| r.0.clone());
            let e = counts.entry(split).or_default();
            e.0 += 1;
            e.1 += q.frames;
            e.2 += q.duration_s;
            let voice = format!("{} ({})", s.voice.name, s.name);
            if !e.3.contains(&voice) {
                e.3.push(voice);
            }
        }
    }
    let order = ["train", "val"]
        .into_iter()
        .chain(Condition::ALL.iter().map(|c| c.split()));
    let rows: Vec<Vec<String>> = order
        .filter_map(|split| {
            counts.get(split).map(|(n, fr, sec, voices)| {
                vec![
                    split.to_string(),
                    n.to_string(),
                    fr.to_string(),
                    f(*sec, 1),
                    voices.join(", "),
                ]
            })
        })
        .collect();
    markdown_table(
        &strings(&[
            "split",
            "sequences",
            "frames",
            "seconds",
            "voices (subjects)",
        ]),
        &rows,
    )
}

/// What the test splits hold out: sentences, voices, languages.
fn held_out_note(o: &Outcome, out: &mut String) {
    let trained: std::collections::BTreeSet<&str> = o
        .plan
        .texts("train")
        .union(&o.plan.texts("val"))
        .copied()
        .collect();
    let overlap: usize = Condition::ALL
        .iter()
        .map(|c| o.plan.texts(c.split()).intersection(&trained).count())
        .sum();
    let pools: Vec<String> = o
        .plan
        .held_out_pool
        .iter()
        .map(|(l, n)| format!("{l} {n}"))
        .collect();
    let trained_languages: std::collections::BTreeSet<&str> = o
        .plan
        .subjects_in("train")
        .iter()
        .map(|s| s.language.as_str())
        .collect();
    let (seen, unseen): (Vec<&str>, Vec<&str>) = o
        .plan
        .subjects_in(Condition::CrossLanguage.split())
        .iter()
        .map(|s| s.language.as_str())
        .partition(|l| trained_languages.contains(l));
    let list = |v: &[&str]| {
        if v.is_empty() {
            "none".to_string()
        } else {
            v.join(", ")
        }
    };
    let _ = writeln!(
        out,
        "\nEvery test split reads sentences from a held-out pool per language ({}), never read in training or validation (test sentences also read in training: {overlap}). Each subject has its own head shape (hava-synth identities, {} mm typical displacement); `test_templates` re-uses training voices with their exact prosody settings on new heads. Training voices speak {}. The cross-language voices are French, German, Japanese and Spanish voices never trained on: for {} (spoken by other training voices) that condition tests unseen voices and accents, for {} unseen languages.\n",
        pools.join(", "),
        o.identity_mm,
        list(&trained_languages.iter().copied().collect::<Vec<_>>()),
        list(&seen),
        list(&unseen),
    );
}

fn training_section(o: &Outcome, out: &mut String) {
    let header = strings(&[
        "run",
        "epochs",
        "steps",
        "best epoch",
        "best val loss",
        "trivial prediction val loss",
        "best val MVE (mm) / angle (deg)",
        "frames/s",
        "seconds",
    ]);
    let rows: Vec<Vec<String>> = o
        .training
        .iter()
        .map(|t| {
            let s = &t.summary;
            let best = s.best_val.as_ref();
            let part = best
                .and_then(|b| b.part("mve_mm").or_else(|| b.part("angle_deg")))
                .map(|v| f(v, 3))
                .unwrap_or_else(|| "-".into());
            vec![
                t.name.clone(),
                s.epochs_completed.to_string(),
                s.steps.to_string(),
                s.best_epoch.map_or("-".into(), |e| (e + 1).to_string()),
                best.map_or("-".into(), |b| format!("{:.6}", b.total)),
                format!("{:.6}", s.baseline_val.total),
                part,
                f(s.frames_per_second, 0),
                f(t.seconds, 0),
            ]
        })
        .collect();
    *out += &markdown_table(&header, &rows);
    *out += "\nThe trivial prediction is the static template (stage 1) or the zero pose (stage 2). Loss curves:\n\n";
    for t in &o.training {
        if t.summary.loss_plot.is_some() {
            let _ = writeln!(out, "![{} loss](runs/{}/loss.png)", t.name, t.name);
        }
    }
}

fn figures_section(o: &Outcome, out: &mut String) {
    for c in Condition::ALL {
        let Some(e) = record(o, c, None) else {
            continue;
        };
        let _ = writeln!(out, "\n### {} (noiseless)\n", c.title());
        for r in &e.report.results {
            if let Some(h) = &r.heatmap {
                let _ = writeln!(out, "![{} heatmap]({}/{h})", r.model, e.dir);
            }
        }
        for r in &e.report.results {
            for p in &r.pose_plots {
                let _ = writeln!(out, "![{} pose]({}/{p})", r.model, e.dir);
            }
        }
    }
    let _ = writeln!(
        out,
        "\nEvery setting's heatmaps, pose curves and results (JSON, CSV, Markdown) are in `eval/<condition>/<noise>/`."
    );
}

/// `report.md`.
pub fn markdown(o: &Outcome) -> String {
    let mut out =
        String::from("# hava experiment synth: the paper's protocol on the synthetic corpus\n\n");
    if o.quick {
        out += "**Quick run** (`--quick`): every condition, on a tiny corpus with few epochs. Its numbers show the pipeline works end to end; they say nothing about which variant is better.\n\n";
    }
    let _ = writeln!(out, "Command: `{}`\n", o.command_line.join(" "));
    let _ = writeln!(
        out,
        "Total time {:.1} min. Stage 1: {} epochs per variant (Adam, lr {}, batch {} frames; the paper: lr 1e-4, batch 64, 50 epochs); stage 2: {} epoch(s) (lr {}; the paper: 1e-4, 1 epoch). Sizes: `{}`.\n",
        o.total_seconds / 60.0,
        o.sizes.stage1_epochs,
        o.sizes.stage1_lr,
        o.sizes.stage1_batch,
        o.sizes.stage2_epochs,
        o.sizes.stage2_lr,
        serde_json::to_string(&o.sizes).unwrap_or_default()
    );
    let v = verdict(&o.evaluations);
    out += "## Summary\n\n";
    let _ = writeln!(
        out,
        "LG-GCN had the lowest lip error (E_vl) of the four stage-1 variants in {} of {} condition/noise settings, and a lower E_vl than the static template in {} of {}. Lowest E_vl per setting: {}.\n",
        v.lg_gcn_best_e_vl,
        v.settings,
        v.lg_gcn_beats_template_e_vl,
        v.settings,
        v.best
            .iter()
            .map(|(c, n, b)| format!("{c}/{n}: {b}"))
            .collect::<Vec<_>>()
            .join("; ")
    );
    out += "## Corpus\n\n";
    corpus_section(o, &mut out);
    out += "## Training\n\n";
    training_section(o, &mut out);

    // The paper's tables from the two conditions closest to its test set.
    let runs: Vec<Run> = o
        .evaluations
        .iter()
        .filter(|e| {
            matches!(
                e.condition,
                Condition::HeldOutVoices | Condition::HeldOutSentences
            )
        })
        .map(|e| Run {
            path: PathBuf::from(format!(
                "{}/{}",
                e.condition.slug(),
                noise_slug(e.noise_snr_db)
            )),
            report: e.report.clone(),
        })
        .collect();
    out += "\n";
    out += &demote(&paper_tables(&runs));
    out += "\n\nThe tables above hold the held-out-voice and held-out-sentence conditions (the source column names which); our numbers are on the synthetic corpus of this template, the paper's on VOCASET, so they are placed side by side, not compared.\n";
    out += "\n## Cross-language voices\n\n";
    out += &cross_language(o);
    out += "\n## Unseen templates\n\nSeen heads: the training subjects on held-out sentences (`test_sentences`), the same voices' sentence pool.\n\n";
    out += &unseen_template(o);
    out += "\n## Head pose, every condition\n\n";
    out += &pose_table(o);
    out += "\n## Every condition\n";
    for c in Condition::ALL {
        let _ = writeln!(out, "\n### {} (`{}`)\n", c.title(), c.split());
        out += &condition_table(o, c);
    }
    out += "\n## Figures\n";
    figures_section(o, &mut out);
    out += "\n## Time per phase\n\n";
    let rows: Vec<Vec<String>> = o
        .timings
        .iter()
        .map(|(p, s)| vec![p.clone(), f(*s, 1)])
        .collect();
    out += &markdown_table(&strings(&["phase", "seconds"]), &rows);
    let names = model_names(o);
    let _ = writeln!(out, "\nModels evaluated: {}.", names.join(", "));
    out
}

fn result_json(r: &ModelResult) -> Value {
    json!({
        "model": r.model,
        "kind": r.kind,
        "variant": r.variant,
        "feature_backend": r.feature_backend,
        "e_vl_mm": r.mesh.e_vl_mm,
        "e_ve_mm": r.mesh.e_ve_mm,
        "lve": r.mesh.lve,
        "fdd": r.mesh.fdd,
        "mve_mm": r.mesh.mve_mm,
        "articulation": r.articulation,
        "dataset_unit": r.mesh.dataset_unit,
        "frames": r.mesh.frames,
        "sequences": r.mesh.sequences,
        "pose": r.pose,
        "ground_truth_pose": r.ground_truth_pose,
        "notes": r.notes,
    })
}

/// `report.json`.
pub fn json(o: &Outcome) -> Value {
    json!({
        "format": REPORT_FORMAT,
        "command_line": o.command_line,
        "quick": o.quick,
        "seed": o.seed,
        "template": o.template,
        "sizes": o.sizes,
        "features": o.features,
        "corpus": {
            "subjects": o.plan.subjects.iter().map(|s| json!({
                "name": s.plan.name,
                "voice": s.plan.voice,
                "language": s.language,
                "identity_index": s.plan.identity_index,
                "splits": s.ranges,
            })).collect::<Vec<_>>(),
            "sequences": o.corpus.sequences,
            "frames": o.corpus.frames,
            "audio_seconds": o.corpus.audio_seconds,
            "held_out_pool": o.plan.held_out_pool,
        },
        "training": o.training.iter().map(|t| json!({
            "name": t.name,
            "epochs": t.summary.epochs_completed,
            "steps": t.summary.steps,
            "best_epoch": t.summary.best_epoch,
            "best_val": t.summary.best_val,
            "baseline_val": t.summary.baseline_val,
            "frames_per_second": t.summary.frames_per_second,
            "seconds": t.seconds,
        })).collect::<Vec<_>>(),
        "evaluations": o.evaluations.iter().map(|e| json!({
            "condition": e.condition,
            "split": e.condition.split(),
            "noise_snr_db": e.noise_snr_db,
            "dir": e.dir,
            "fps": e.report.fps,
            "sequences": e.report.sequences.len(),
            "frames": e.report.frames,
            "results": e.report.results.iter().map(result_json).collect::<Vec<_>>(),
            "seconds": e.seconds,
        })).collect::<Vec<_>>(),
        "verdict": verdict(&o.evaluations),
        "timings": o.timings,
        "total_seconds": o.total_seconds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Sizes;

    /// A model's result with the given E_vl, and per-sequence (key, frames, E_vl).
    fn model(
        name: &str,
        variant: Option<&str>,
        kind: &str,
        e_vl: f64,
        seqs: &[(&str, usize, f64)],
    ) -> Value {
        json!({
            "model": name, "kind": kind, "checkpoint": null, "variant": variant,
            "feature_backend": null,
            "mesh": {"sequences": seqs.len(), "frames": seqs.iter().map(|s| s.1).sum::<usize>(),
                     "e_vl_mm": e_vl, "e_ve_mm": 1.0, "lve": 1e-5, "fdd": 1e-7, "mve_mm": 0.5,
                     "dataset_unit": "m"},
            "pose": null, "ground_truth_pose": null,
            "sequences": seqs.iter().map(|(k, f, e)| json!({"mesh": {"key": k, "frames": f,
                "e_vl_mm": e, "e_ve_mm": 1.0, "lve": 1e-5, "mve_mm": 0.5, "fdd": 1e-7}, "pose": null}))
                .collect::<Vec<_>>(),
            "heatmap": null, "pose_plots": [], "notes": [],
        })
    }

    fn record(condition: Condition, snr: Option<f64>, results: Vec<Value>) -> EvaluationRecord {
        let report = json!({
            "format": "hava-eval/1", "dataset": "d", "layout": "faceformer", "split": condition.split(),
            "fps": 30.0, "mm_per_unit": 1000.0, "vertices": 468, "sequences": [], "frames": 1,
            "noise": snr.map(|s| json!({"snr_db": s, "seed": 0})),
            "regions": {"source": "built-in", "lips": 1, "eyes": 1, "upper_face": 1},
            "results": results,
        });
        EvaluationRecord {
            condition,
            noise_snr_db: snr,
            dir: String::new(),
            report: serde_json::from_value(report).unwrap(),
            seconds: 0.0,
        }
    }

    #[test]
    fn the_verdict_counts_where_lg_gcn_is_lowest_and_beats_the_template() {
        let row = |lg: f64, l: f64, t: f64| {
            vec![
                model("lg-gcn", Some("lg-gcn"), "checkpoint", lg, &[]),
                model("l-gcn", Some("l-gcn"), "checkpoint", l, &[]),
                model("g-gcn", Some("g-gcn"), "checkpoint", 9.0, &[]),
                model("lg-mlp", Some("lg-mlp"), "checkpoint", 9.0, &[]),
                // A baseline below every variant is not a variant: it cannot be "best".
                model("mean training offset", None, "mean-offset", 0.1, &[]),
                model("static template", None, "static-template", t, &[]),
            ]
        };
        let evaluations = vec![
            record(Condition::HeldOutVoices, None, row(1.0, 2.0, 3.0)),
            record(Condition::HeldOutVoices, Some(20.0), row(2.5, 2.0, 3.0)),
            record(Condition::CrossLanguage, None, row(4.0, 5.0, 3.0)),
        ];
        let v = verdict(&evaluations);
        assert_eq!(v.settings, 3);
        assert_eq!(v.lg_gcn_best_e_vl, 2);
        assert_eq!(v.lg_gcn_beats_template_e_vl, 2);
        assert_eq!(
            v.best[1],
            ("held-out-voices".into(), "snr20db".into(), "l-gcn".into())
        );
    }

    #[test]
    fn per_language_errors_are_frame_weighted_over_each_languages_sequences() {
        let plan = CorpusPlan::new(&Sizes::quick(), 0).unwrap();
        let name = |lang: &str| {
            plan.subjects_in(Condition::CrossLanguage.split())
                .into_iter()
                .find(|s| s.language == lang)
                .unwrap()
                .plan
                .name
                .clone()
        };
        let (fr, ja) = (name("fr"), name("ja"));
        let keys = [
            format!("{fr}_sentence01"),
            format!("{fr}_sentence02"),
            format!("{ja}_sentence01"),
        ];
        let r: ModelResult = serde_json::from_value(model(
            "lg-gcn",
            Some("lg-gcn"),
            "checkpoint",
            0.0,
            &[(&keys[0], 10, 1.0), (&keys[1], 30, 3.0), (&keys[2], 5, 7.0)],
        ))
        .unwrap();
        let by = per_language(&plan, &r);
        assert_eq!(by.len(), 2);
        assert!((by["fr"] - (10.0 * 1.0 + 30.0 * 3.0) / 40.0).abs() < 1e-12);
        assert!((by["ja"] - 7.0).abs() < 1e-12);
    }
}
