//! Subject plans: `plan_subjects` lays out what `generate` writes, and `generate_plan` writes
//! caller-made plans (the experiment's held-out sentences and second head shapes) with the
//! names, texts and identity shapes asked for. The writing test needs espeak-ng (skips
//! loudly without; fails under HAVA_REQUIRE_TOOLS).

use std::path::{Path, PathBuf};

mod common;

use common::espeak_ok;
use hava_synth::{SubjectPlan, SynthOptions, corpus, generate_plan, plan_subjects};

fn face() -> (PathBuf, PathBuf) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/face");
    (dir.join("canonical_face.obj"), dir.join("rig.toml"))
}

fn options(out: &Path) -> SynthOptions {
    let (template, rig) = face();
    SynthOptions::new(template, rig, out)
}

#[test]
fn the_default_plan_draws_each_subjects_sentences_from_its_language() {
    let mut o = options(Path::new("unused"));
    o.voices = vec!["en-us".into(), "fr-fr+m1".into()];
    o.subjects_per_voice = 2;
    o.sentences = 3;
    o.seed = 5;
    let plan = plan_subjects(&o).unwrap();
    let names: Vec<&str> = plan.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "Synth_01_en-us",
            "Synth_02_en-us",
            "Synth_03_fr-fr-m1",
            "Synth_04_fr-fr-m1"
        ]
    );
    let en = corpus::builtin("en").unwrap();
    let fr = corpus::builtin("fr").unwrap();
    for (i, s) in plan.iter().enumerate() {
        assert_eq!(s.identity_index, i);
        assert_eq!(s.sentences.len(), 3);
        let pool = if i < 2 { &en } else { &fr };
        assert!(s.sentences.iter().all(|t| pool.contains(t)), "{s:?}");
    }
    // Two subjects of one voice read different draws and speak with different prosody.
    assert_ne!(plan[0].sentences, plan[1].sentences);
    assert_ne!(plan[0].voice, plan[1].voice);
    assert_eq!(plan, plan_subjects(&o).unwrap(), "seeded");
}

#[test]
fn a_corpus_folder_replaces_the_built_in_sentences() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("en.txt"),
        "# my own lines\nThe first one.\n\nThe second one.\n",
    )
    .unwrap();
    let mut o = options(Path::new("unused"));
    o.voices = vec!["en-us".into()];
    o.sentences = 2;
    o.corpus_dir = Some(dir.path().to_path_buf());
    let plan = plan_subjects(&o).unwrap();
    let mut read = plan[0].sentences.clone();
    read.sort();
    assert_eq!(read, ["The first one.", "The second one."]);

    // A language the folder lacks is an error naming the file, not the built-in corpus.
    o.voices = vec!["fr-fr".into()];
    let err = plan_subjects(&o).unwrap_err().to_string();
    assert!(err.contains("fr.txt"), "{err}");
    std::fs::write(dir.path().join("fr.txt"), "# only a comment\n").unwrap();
    let err = plan_subjects(&o).unwrap_err().to_string();
    assert!(
        err.contains("fr.txt") && err.contains("no sentences"),
        "{err}"
    );
}

#[test]
fn bad_plans_are_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = options(&out);
    let subject = |name: &str, sentences: Vec<String>| SubjectPlan {
        name: name.into(),
        voice: hava_synth::subject_voice("en-us", 0, 0),
        identity_index: 0,
        sentences,
    };
    let one = vec!["Hello there.".to_string()];
    let cases = [
        (vec![], "no subject"),
        (
            vec![subject("A", one.clone()), subject("A", one.clone())],
            "twice",
        ),
        (vec![subject("A", vec![])], "no sentence"),
        (vec![subject("a/b", one.clone())], "must be non-empty"),
    ];
    for (plan, want) in cases {
        let err = generate_plan(&o, &plan, &()).unwrap_err();
        assert!(err.to_string().contains(want), "{err}");
    }
    assert!(!out.exists(), "nothing may be written for a bad plan");
}

fn read_template(path: &Path, subject: &str) -> Vec<f32> {
    let pickle = hava_io::pickle::read(path).unwrap();
    pickle
        .get(subject)
        .and_then(|v| v.as_array())
        .unwrap()
        .to_f32_vec()
        .unwrap()
}

#[test]
fn a_written_plan_has_the_names_texts_and_shapes_asked_for() {
    if !espeak_ok() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("corpus");
    let o = options(&out);
    let voice = hava_synth::subject_voice("en-us", 0, 0);
    let plan = vec![
        SubjectPlan {
            name: "Train_A".into(),
            voice: voice.clone(),
            identity_index: 0,
            sentences: vec!["Bob ate a big plum.".into(), "We saw two owls.".into()],
        },
        // Same voice and shape, other text; then the same voice on a new head.
        SubjectPlan {
            name: "Same_Head".into(),
            voice: voice.clone(),
            identity_index: 0,
            sentences: vec!["Fish swim far.".into()],
        },
        SubjectPlan {
            name: "New_Head".into(),
            voice,
            identity_index: 7,
            sentences: vec!["Fish swim far.".into()],
        },
    ];
    let progress = hava_progress::Recorder::new();
    let summary = generate_plan(&o, &plan, &progress).unwrap();
    let seen = progress.steps();
    assert_eq!(summary.sequences, 4);
    assert_eq!(
        seen.last().unwrap(),
        &(4, 4, "New_Head_sentence01".to_string())
    );
    for id in [
        "Train_A_sentence01",
        "Train_A_sentence02",
        "Same_Head_sentence01",
        "New_Head_sentence01",
    ] {
        assert!(out.join("wav").join(format!("{id}.wav")).is_file(), "{id}");
        assert!(out.join("vertices_npy").join(format!("{id}.npy")).is_file());
    }
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("synth.json")).unwrap()).unwrap();
    assert_eq!(
        manifest["subjects"][0]["sequences"][1]["text"],
        "We saw two owls."
    );
    let templates = out.join("templates.pkl");
    let a = read_template(&templates, "Train_A");
    let same = read_template(&templates, "Same_Head");
    let new = read_template(&templates, "New_Head");
    assert_eq!(a, same, "one identity index, one head");
    let max_mm = a
        .iter()
        .zip(&new)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max)
        * 1000.0; // the default face is in metres (its rig: units_per_mm = 0.001)
    assert!(
        max_mm > 0.5,
        "a new identity must change the head: {max_mm} mm"
    );
}

/// A run into an earlier corpus's folder that fails half-way leaves a folder no loader takes
/// for a whole dataset: the earlier `templates.pkl` and `synth.json` are gone (they are
/// written last), so old and new sequences are never read together under old templates.
#[test]
fn a_run_that_fails_over_an_earlier_corpus_leaves_no_dataset_that_looks_whole() {
    if !espeak_ok() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("corpus");
    let o = options(&out);
    let voice = hava_synth::subject_voice("en-us", 0, 0);
    let plan = vec![
        SubjectPlan {
            name: "First".into(),
            voice: voice.clone(),
            identity_index: 0,
            sentences: vec!["Bob ate a big plum.".into()],
        },
        SubjectPlan {
            name: "Second".into(),
            voice,
            identity_index: 1,
            sentences: vec!["We saw two owls.".into()],
        },
    ];
    let progress = hava_progress::Recorder::new();
    generate_plan(&o, &plan, &progress).unwrap();
    assert!(out.join("templates.pkl").is_file() && out.join("synth.json").is_file());

    // The second subject's audio cannot be written (a folder holds its name).
    let blocked = out.join("wav/Second_sentence01.wav");
    std::fs::remove_file(&blocked).unwrap();
    std::fs::create_dir(&blocked).unwrap();
    let e = generate_plan(&o, &plan, &progress).unwrap_err().to_string();
    assert!(e.contains("Second_sentence01.wav"), "{e}");
    assert!(!e.contains('\n'), "{e}");
    assert!(
        out.join("wav/First_sentence01.wav").is_file(),
        "the first sequence was rewritten"
    );
    for marker in ["templates.pkl", "synth.json"] {
        assert!(
            !out.join(marker).exists(),
            "{marker} of the earlier corpus survived a failed run"
        );
    }
}
