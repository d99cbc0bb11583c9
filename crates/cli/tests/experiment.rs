//! `hava experiment synth --quick` end to end: the report folder exists, holds every table
//! and figure it names, and every number in it is finite (LG-GCN's included). The quick
//! size says nothing about which variant wins, so that is not asserted.
//!
//! Needs espeak-ng (skips loudly without; fails under HAVA_REQUIRE_TOOLS, where the Whisper
//! weights must be installed too, so CI runs the default speech backend).

use std::path::Path;
use std::process::Command;

use serde_json::Value;

use hava_testkit::{repo, tools_required};

fn finite(v: &Value, what: &str) -> f64 {
    let x = v
        .as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {v}"));
    assert!(x.is_finite(), "{what} = {x}");
    x
}

#[test]
fn quick_synth_experiment_writes_a_complete_report() {
    if !hava::synth::espeak::is_available() {
        hava_testkit::skip("espeak-ng not available; install the Debian package espeak-ng");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    let face = repo().join("assets/face");
    let started = std::time::Instant::now();
    let output = Command::new(env!("CARGO_BIN_EXE_hava"))
        .args(["experiment", "synth", "--quick", "--out"])
        .arg(&out)
        .arg("--template")
        .arg(face.join("canonical_face.obj"))
        .arg("--rig")
        .arg(face.join("rig.toml"))
        .output()
        .expect("run hava");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stdout}\n{stderr}");
    eprintln!(
        "quick experiment: {:.0} s\n{stdout}",
        started.elapsed().as_secs_f64()
    );

    // The corpus is read at the rate it was written at (not the layout's default).
    assert!(!stderr.contains("the dataset is read at"), "{stderr}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for heading in [
        "## Summary",
        "## Corpus",
        "## Training",
        "### Noiseless audio",
        "### Noisy audio",
        "### Feature ablation",
        "### Head pose (stage 2)",
        "## Cross-language voices",
        "## Unseen templates",
        "## Head pose, every condition",
        "## Figures",
        "Command: `",
    ] {
        assert!(md.contains(heading), "{heading} missing from report.md");
    }
    for bad in ["NaN", "| inf", "inf |"] {
        assert!(!md.contains(bad), "non-finite number ({bad}) in report.md");
    }
    // Every figure the report shows is there.
    let mut figures = 0;
    for part in md.split("](").skip(1) {
        let link = &part[..part.find(')').unwrap()];
        if link.ends_with(".png") {
            assert!(out.join(link).is_file(), "figure {link} missing");
            figures += 1;
        }
    }
    assert!(md.contains("loss.png") && md.contains("heatmap_") && md.contains("pose_"));
    assert!(figures >= 5 + 4 * 6, "{figures} figures");

    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["format"], "hava-experiment/1");
    assert_eq!(json["quick"], true);
    let backend = json["features"]["backend"].as_str().unwrap();
    if tools_required() {
        assert_eq!(backend, "whisper-base", "CI has the Whisper weights");
    }
    if backend != "whisper-base" {
        assert!(
            md.contains("log-mel") && md.contains("Note:"),
            "the fallback must be stated"
        );
    }
    let training = json["training"].as_array().unwrap();
    let names: Vec<&str> = training
        .iter()
        .map(|t| t["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["lg-gcn", "l-gcn", "g-gcn", "lg-mlp", "pose"]);
    for t in training {
        finite(&t["best_val"]["total"], "best validation loss");
    }
    let evaluations = json["evaluations"].as_array().unwrap();
    let mut settings = Vec::new();
    for e in evaluations {
        let split = e["split"].as_str().unwrap();
        assert_eq!(
            e["fps"], json["sizes"]["fps"],
            "{split}: evaluated at the corpus's rate"
        );
        settings.push((split.to_string(), e["noise_snr_db"].as_f64()));
        let results = e["results"].as_array().unwrap();
        let models: Vec<&str> = results
            .iter()
            .map(|r| r["model"].as_str().unwrap())
            .collect();
        assert_eq!(
            models,
            [
                "lg-gcn",
                "l-gcn",
                "g-gcn",
                "lg-mlp",
                "static template",
                "mean training offset"
            ],
            "{split}"
        );
        for r in results {
            for metric in ["e_vl_mm", "e_ve_mm", "lve", "fdd", "mve_mm"] {
                finite(&r[metric], &format!("{split} {} {metric}", r["model"]));
            }
            assert!(r["frames"].as_u64().unwrap() > 0);
        }
        // The full model: stage 1 and the pose module, against the corpus's head tracks.
        let lg = &results[0];
        assert!(finite(&lg["e_vl_mm"], "lg-gcn E_vl") > 0.0);
        for metric in ["mean_angle_rad", "mean_abs_change_rad", "mean_error_rad"] {
            finite(
                &lg["pose"][metric],
                &format!("{split} lg-gcn pose {metric}"),
            );
        }
    }
    for split in [
        "test_voices",
        "test_sentences",
        "test_languages",
        "test_templates",
    ] {
        for snr in [None, Some(20.0), Some(10.0)] {
            assert!(
                settings.contains(&(split.to_string(), snr)),
                "{split} at {snr:?} missing"
            );
        }
    }
    assert_eq!(settings.len(), 12);
    resume_keeps_the_work_and_refuses_other_settings(&out, &face, &json);
    // The split file the libraries read, and the corpus's cross-language voices.
    let split = std::fs::read_to_string(out.join("split.txt")).unwrap();
    for lang in ["fr-be", "de+m5", "ja+m3", "es-419"] {
        let subject = json["corpus"]["subjects"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["voice"]["name"].as_str().unwrap().starts_with(lang))
            .unwrap_or_else(|| panic!("no {lang} voice"));
        assert!(split.contains(&format!(
            "test_languages: {}:",
            subject["name"].as_str().unwrap()
        )));
    }
}

/// `--resume` on the finished folder: the corpus and the trainings are kept (identical
/// losses), evaluation and the report are redone; other settings, or no `--resume`, are
/// refused without touching the folder.
fn resume_keeps_the_work_and_refuses_other_settings(out: &Path, face: &Path, first: &Value) {
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_hava"))
            .args(["experiment", "synth", "--quick", "--out"])
            .arg(out)
            .arg("--template")
            .arg(face.join("canonical_face.obj"))
            .arg("--rig")
            .arg(face.join("rig.toml"))
            .args(extra)
            .output()
            .expect("run hava")
    };
    let refused = run(&[]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success() && stderr.contains("--resume"),
        "{stderr}"
    );
    let refused = run(&["--resume", "--seed", "5"]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success() && stderr.contains("other settings"),
        "{stderr}"
    );

    let started = std::time::Instant::now();
    let resumed = run(&["--resume"]);
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{stderr}");
    assert!(stderr.contains("corpus: kept"), "{stderr}");
    eprintln!("resumed: {:.0} s", started.elapsed().as_secs_f64());
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let losses = |j: &Value| -> Vec<(String, f64, u64)> {
        j["training"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| {
                (
                    t["name"].as_str().unwrap().to_string(),
                    t["best_val"]["total"].as_f64().unwrap(),
                    t["steps"].as_u64().unwrap(),
                )
            })
            .collect()
    };
    assert_eq!(losses(&json), losses(first), "trainings were not kept");
    assert_eq!(json["corpus"], first["corpus"]);
}
