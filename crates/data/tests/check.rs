//! `check` on the clean fixtures (they pass, totals match the manifest) and on the broken
//! ones (every injected problem is found, the verdict fails), its JSON and its text.

mod common;

use common::{fixture, manifest, strings};
use hava_data::{CheckOptions, CheckReport, OpenOptions, ProblemKind, Verdict, check, check_with};
use serde_json::Value;

fn assert_clean(report: &CheckReport, expected: &Value) {
    assert_eq!(report.verdict, Verdict::Pass, "{report}");
    assert!(report.problems.is_empty(), "{report}");
    let sequences = expected["sequences"].as_array().unwrap();
    assert_eq!(report.sequences, sequences.len());
    let frames: u64 = sequences
        .iter()
        .map(|s| s["frames"].as_u64().unwrap())
        .sum();
    assert_eq!(report.frames as u64, frames);
    let fps = expected["fps"].as_f64().unwrap();
    assert!((report.duration_s - frames as f64 / fps).abs() < 1e-9);
    let audio: f64 = sequences
        .iter()
        .map(|s| s["audio_samples"].as_f64().unwrap() / s["audio_rate"].as_f64().unwrap())
        .sum();
    assert!((report.audio_duration_s - audio).abs() < 1e-9);
    assert_eq!(
        report.layout.unwrap().name(),
        expected["layout"].as_str().unwrap()
    );
    assert_eq!(
        report.subjects.len(),
        expected["templates"].as_object().unwrap().len()
    );
    assert!(report.to_string().ends_with("verdict: PASS"), "{report}");
}

#[test]
fn clean_datasets_pass() {
    let m = manifest();
    for name in ["vocaset", "faceformer", "meshtalk"] {
        assert_clean(&check(fixture(name)), &m[name]);
    }
    let options = CheckOptions {
        open: OpenOptions {
            fps: Some(25.0),
            ..OpenOptions::default()
        },
        ..CheckOptions::default()
    };
    assert_clean(
        &check_with(fixture("faceformer_25fps"), &options),
        &m["faceformer_25fps"],
    );
}

#[test]
fn a_wrong_frame_rate_shows_as_warnings() {
    let report = check(fixture("faceformer_25fps"));
    assert_eq!(report.verdict, Verdict::PassWithWarnings, "{report}");
    assert_eq!(report.problems_of(ProblemKind::FrameRate).count(), 1);
    assert_eq!(report.problems_of(ProblemKind::DurationMismatch).count(), 1);
}

/// Whether `report` holds a problem of the manifest's kind about its sequence / subject /
/// file.
fn found(report: &CheckReport, expected: &Value) -> bool {
    let kind = expected["kind"].as_str().unwrap();
    report.problems.iter().any(|p| {
        p.kind.name() == kind
            && expected
                .get("sequence")
                .is_none_or(|s| p.sequence.as_deref() == s.as_str())
            && expected
                .get("subject")
                .is_none_or(|s| p.subject.as_deref() == s.as_str())
            && expected.get("file").is_none_or(|f| {
                p.path
                    .as_deref()
                    .is_some_and(|p| p.ends_with(f.as_str().unwrap()))
            })
    })
}

#[test]
fn broken_datasets_fail_with_every_injected_problem() {
    let m = manifest();
    for name in ["faceformer_broken", "vocaset_broken", "meshtalk_broken"] {
        let report = check(fixture(name));
        assert_eq!(report.verdict, Verdict::Fail, "{report}");
        assert!(!report.is_ok());
        let expected = m[name]["expected_problems"].as_array().unwrap();
        for e in expected {
            assert!(found(&report, e), "{name}: {e} not found in\n{report}");
        }
        // Nothing is reported that was not injected (each problem once).
        assert_eq!(report.problems.len(), expected.len(), "{name}:\n{report}");
        if let Some(good) = m[name].get("good_sequences") {
            assert_eq!(report.sequences, strings(good).len(), "{report}");
        }
        let text = report.to_string();
        assert!(text.contains("verdict: FAIL"), "{text}");
        for p in &report.problems {
            assert!(text.contains(&p.message), "{text}");
        }
        let json: Value = serde_json::from_str(&report.to_json()).unwrap();
        assert_eq!(json["verdict"], "fail");
        assert_eq!(
            json["problems"].as_array().unwrap().len(),
            report.problems.len()
        );
        assert_eq!(json["errors"].as_u64().unwrap() as usize, report.errors);
    }
}

#[test]
fn problem_messages_name_the_files() {
    let report = check(fixture("faceformer_broken"));
    let truncated = report
        .problems
        .iter()
        .find(|p| {
            p.kind == ProblemKind::Unreadable
                && p.sequence
                    .as_deref()
                    .is_some_and(|s| s.ends_with("sentence06"))
        })
        .unwrap();
    assert!(
        truncated.message.contains("sentence06.npy"),
        "{}",
        truncated.message
    );
    assert!(
        truncated.message.contains("truncated"),
        "{}",
        truncated.message
    );
    let nan = report
        .problems_of(ProblemKind::NonFinite)
        .find(|p| p.sequence.is_some())
        .unwrap();
    assert!(nan.message.contains("frame 4, vertex 2"), "{}", nan.message);
}

#[test]
fn missing_sequences_are_warnings() {
    let report = check(fixture("vocaset_missing"));
    assert_eq!(report.verdict, Verdict::PassWithWarnings, "{report}");
    assert_eq!(report.sequences, 1);
    assert_eq!(report.problems_of(ProblemKind::MissingAudio).count(), 1);
    assert_eq!(report.problems_of(ProblemKind::MissingVertices).count(), 1);
}

#[test]
fn a_folder_that_is_not_a_dataset_fails_cleanly() {
    for dir in [
        fixture("no_such_dataset"),
        tempfile::tempdir().unwrap().path().to_path_buf(),
    ] {
        let report = check(&dir);
        assert_eq!(report.verdict, Verdict::Fail);
        assert_eq!(report.problems.len(), 1);
        assert_eq!(report.problems[0].kind, ProblemKind::NoData);
        assert!(report.to_string().contains("verdict: FAIL"));
        let json: Value = serde_json::from_str(&report.to_json()).unwrap();
        assert_eq!(json["problems"][0]["kind"], "no_data");
    }
}
