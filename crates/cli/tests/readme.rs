//! The README's first command, as a user runs it on a fresh clone after `hava setup`:
//! `hava animate assets/speech/arctic_a0007.wav --out out/` with the committed default
//! model, face and ICT head, every format. Every mesh output is the full ICT head; the GLB
//! must pass the Khronos validator and load in three.js, the mp4 must carry video and the
//! speech.

mod common;

use std::path::PathBuf;
use std::process::Command;

use hava_testkit::{repo, require, runs};

#[test]
fn readme_first_command_animates_real_speech_into_every_format() {
    // Committed with the repository (assets/speech/COPYING): no ../shared needed.
    let speech = repo().join("assets/speech/arctic_a0007.wav");
    if !common::whisper_installed() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // From another working directory: the default face and model are found all the same.
    let run = Command::new(env!("CARGO_BIN_EXE_hava"))
        .current_dir(tmp.path())
        .arg("animate")
        .arg(&speech)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stdout}\n{stderr}");
    eprintln!("{stdout}");
    assert!(stdout.contains("default.safetensors"), "{stdout}");

    // 4.0 s at 60 fps. The default formats: the head's GLB, the preview, the ARKit
    // weights; the full head's mesh sequences and arrays only when asked for.
    let frames = 240;
    for absent in ["obj", "ply", "vertices.npy"] {
        assert!(!out.join(absent).exists(), "{absent} written by default");
    }
    assert!(stdout.contains("head: ict_facekit_light"), "{stdout}");

    // ARKit weights: the jaw opens and closes, the mouth rounds and spreads.
    let arkit = hava::arkit::ArkitTrack::read_json(&out.join("arkit.json")).unwrap();
    assert_eq!(arkit.weights.len(), frames);
    let series = |name: &str| -> Vec<f32> {
        let a = hava::arkit::arkit_index(name).unwrap();
        arkit.weights.iter().map(|w| w[a]).collect()
    };
    let spread = |v: &[f32]| -> f32 {
        let mut s = v.to_vec();
        s.sort_by(f32::total_cmp);
        s[s.len() * 95 / 100] - s[s.len() * 5 / 100]
    };
    let peak = |v: &[f32]| v.iter().copied().fold(0.0f32, f32::max);
    assert!(spread(&series("jawOpen")) > 0.15, "jawOpen barely moves");
    assert!(peak(&series("mouthPucker")) > 0.1, "the mouth never rounds");
    assert!(
        peak(&series("mouthStretchLeft")) > 0.1,
        "the mouth never spreads"
    );

    let glb = out.join("arctic_a0007.glb");
    // The ICT head driven by the ARKit weights.
    hava_testkit::validate_gltf(&glb);

    // three.js in headless Chromium loads the ICT head with its 52 ARKit-named morph
    // targets, and playing the animation moves them.
    let tools = PathBuf::from(
        std::env::var("HAVA_BROWSER_TOOLS").unwrap_or_else(|_| "/opt/hava-tools".into()),
    );
    let browser = PathBuf::from(
        std::env::var("HAVA_CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into()),
    );
    if require(
        tools.join("node_modules/three").is_dir()
            && tools.join("node_modules/puppeteer-core").is_dir()
            && browser.is_file()
            && runs("node", "--version"),
        "three.js, puppeteer-core or chromium not installed (see .ci/run)",
    ) {
        let shot = tmp.path().join("three.png");
        let run = Command::new("node")
            .arg(repo().join("scripts/three_load_glb.mjs"))
            .arg(&glb)
            .arg(&shot)
            .env("HAVA_BROWSER_TOOLS", &tools)
            .env("HAVA_CHROMIUM", &browser)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&run.stdout);
        assert!(
            run.status.success(),
            "{stdout}\n{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let seen: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
        let meshes = seen["meshes"].as_array().unwrap();
        assert!(!meshes.is_empty(), "{seen}");
        let names: Vec<&str> = meshes[0]["targets"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap())
            .collect();
        assert_eq!(names, hava::arkit::ARKIT_NAMES);
        let jaw = meshes[0]["influences"][17].as_f64().unwrap();
        assert!(jaw > 0.05, "jawOpen at 1 s is {jaw}");
        let tracks = seen["animations"][0]["tracks"].to_string();
        assert!(
            tracks.contains("morphTargetInfluences") && tracks.contains("quaternion"),
            "{tracks}"
        );
        assert!(std::fs::metadata(&shot).unwrap().len() > 10_000);
    }

    if require(
        runs("ffprobe", "-version"),
        "ffmpeg not installed (mp4 check)",
    ) {
        let probe = Command::new("ffprobe")
            .args([
                "-v",
                "error",
                "-show_entries",
                "stream=codec_type",
                "-of",
                "csv=p=0",
            ])
            .arg(out.join("arctic_a0007.mp4"))
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&probe.stdout);
        assert!(text.contains("video") && text.contains("audio"), "{text}");
    }
}
