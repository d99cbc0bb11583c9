//! `hava serve`'s viewer in a real browser (issue 17): `hava serve` with the default model,
//! and headless Chromium (Debian's) driven by puppeteer-core through
//! `scripts/serve/browser_test.mjs`, its fake microphone saying the committed ARCTIC
//! sentence, a 1.5 s pause and the sentence again. The page must connect, frames must
//! arrive while the audio does, the mouth's weights must move in the speech and rest in
//! the pause, the head pose must arrive, the screenshot must show the head; a dropped
//! file streams and plays in sync, and an offline `hava animate` GLB plays with its audio.
//!
//! Needs node, puppeteer-core and three (HAVA_BROWSER_TOOLS, default /opt/hava-tools),
//! chromium (HAVA_CHROMIUM, default /usr/bin/chromium) and the Whisper weights (`hava
//! setup`); skips loudly without them (a failure under HAVA_REQUIRE_TOOLS, i.e. in CI).
//! The screenshots and the script's JSON stay in `$CARGO_TARGET_TMPDIR/serve_browser/`.

mod common;

use std::io::{BufRead, BufReader, Read};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use hava_testkit::{repo, require, runs, write_wav};

/// Whisper encoder windows of 2 s (100 frames, overlapping by half) so frames leave while
/// the speech is still arriving (the look-ahead is then about 2.2 s); the default
/// definition (30 s windows) would hold every frame of this 11 s clip until its end, and
/// with 1 s windows the default model puckers in silence.
const FEATURE_WINDOW: &str = "100";

/// The viewer's playout margin beyond the look-ahead (ms), see below.
const MARGIN_MS: u32 = 700;

/// `seconds` of quiet room noise at 16 kHz (uniform, RMS 0.001, i.e. -60 dBFS; a fixed
/// xorshift seed): what a microphone hears in a pause.
fn room_noise(seconds: f64, seed: &mut u64) -> Vec<f32> {
    (0..(seconds * 16_000.0) as usize)
        .map(|_| {
            *seed ^= *seed << 13;
            *seed ^= *seed >> 7;
            *seed ^= *seed << 17;
            let unit = (*seed >> 11) as f64 / (1u64 << 53) as f64;
            ((unit * 2.0 - 1.0) * 0.001 * 3f64.sqrt()) as f32
        })
        .collect()
}

/// Kills the server when the test ends, passing or not.
struct Running(Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Forwards `reader`'s lines to `lines` (and the test's log).
fn forward(reader: impl Read + Send + 'static, lines: mpsc::Sender<String>) {
    std::thread::spawn(move || {
        for line in BufReader::new(reader).lines().map_while(Result::ok) {
            eprintln!("hava serve: {line}");
            if lines.send(line).is_err() {
                break;
            }
        }
    });
}

#[test]
fn serve_viewer_talks_in_headless_chromium() {
    if !common::whisper_installed() {
        return;
    }
    let tools = PathBuf::from(
        std::env::var("HAVA_BROWSER_TOOLS").unwrap_or_else(|_| "/opt/hava-tools".into()),
    );
    let browser = PathBuf::from(
        std::env::var("HAVA_CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into()),
    );
    if !require(
        tools.join("node_modules/three").is_dir()
            && tools.join("node_modules/puppeteer-core").is_dir()
            && browser.is_file()
            && runs("node", "--version"),
        "three.js, puppeteer-core or chromium not installed (see .ci/run)",
    ) {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();

    // The microphone: 1 s of room noise (the page's capture may start a little after the
    // fake device), speech, a 1.5 s pause (room noise), speech, 1 s of digital silence
    // (after the end of a `%noloop` file the fake device repeats its last buffer).
    let speech_path = repo().join("assets/speech/arctic_a0007.wav");
    let speech = hava::audio::load_mono(&speech_path, Some(16_000)).unwrap();
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut samples = room_noise(1.0, &mut seed);
    samples.extend_from_slice(&speech.samples);
    samples.extend(room_noise(1.5, &mut seed));
    samples.extend_from_slice(&speech.samples);
    samples.extend(vec![0.0f32; 16_000]);
    let mic = tmp.path().join("mic.wav");
    write_wav(&mic, &samples, 16_000);

    // An offline GLB of the same sentence, for the page's playback.
    let anim = tmp.path().join("anim");
    let run = Command::new(env!("CARGO_BIN_EXE_hava"))
        .arg("animate")
        .arg(&speech_path)
        .args(["--formats", "glb", "--out"])
        .arg(&anim)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    let glb = anim.join("arctic_a0007.glb");
    assert!(glb.is_file(), "{} not written", glb.display());

    // The server, on a free loopback port; three.js from the same npm prefix.
    let mut child = Command::new(env!("CARGO_BIN_EXE_hava"))
        .args([
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--feature-window",
            FEATURE_WINDOW,
        ])
        .env("HAVA_BROWSER_TOOLS", &tools)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (send, lines) = mpsc::channel();
    forward(child.stdout.take().unwrap(), send.clone());
    forward(child.stderr.take().unwrap(), send);
    let server = Running(child);
    let deadline = Instant::now() + Duration::from_secs(300);
    let url = loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match lines.recv_timeout(left) {
            Ok(line) => {
                if let Some(at) = line.find("listening on http://") {
                    let rest = &line[at + "listening on ".len()..];
                    break rest.split_whitespace().next().unwrap().to_string();
                }
            }
            Err(e) => panic!("hava serve printed no `listening on http://ADDR/` line: {e}"),
        }
    };
    eprintln!("server at {url}");

    // The page shows a frame `lookahead + margin` after its audio. This debug build on
    // two shared cores, beside Chromium's software rendering, sends frames up to ~0.5 s
    // after its look-ahead (the page's default margin is 150 ms).
    let page = format!("{url}?margin_ms={MARGIN_MS}");
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("serve_browser");
    let _ = std::fs::remove_dir_all(&out);
    let mut node = Command::new("node")
        .arg(repo().join("scripts/serve/browser_test.mjs"))
        .arg(&page)
        .arg(&mic)
        .arg(&out)
        .arg("--glb")
        .arg(&glb)
        .arg("--glb-audio")
        .arg(&speech_path)
        .env("HAVA_BROWSER_TOOLS", &tools)
        .env("HAVA_CHROMIUM", &browser)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Read while it runs (a full pipe would stall it); bounded: the script's own waits
    // end well before this.
    let read = |mut from: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut text = String::new();
            from.read_to_string(&mut text).unwrap();
            text
        })
    };
    let stdout = read(Box::new(node.stdout.take().unwrap()));
    let stderr = read(Box::new(node.stderr.take().unwrap()));
    let deadline = Instant::now() + Duration::from_secs(600);
    let status = loop {
        if let Some(status) = node.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            let _ = node.kill();
            panic!("browser_test.mjs ran for over 600 s");
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let (stdout, stderr) = (stdout.join().unwrap(), stderr.join().unwrap());
    drop(server);
    eprintln!("{stderr}");
    let seen: serde_json::Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("browser_test.mjs: no JSON ({e}): {stdout}\n{stderr}"));
    eprintln!(
        "browser test: {}",
        serde_json::to_string_pretty(&serde_json::json!({
            "checks": seen["checks"], "microphone": seen["microphone"], "file": seen["file"],
            "offline": seen["offline"], "screenshot": seen["screenshot"],
        }))
        .unwrap()
    );
    assert!(
        seen["error"].is_null(),
        "browser_test.mjs failed: {}",
        seen["error"]
    );
    for check in [
        "head_loaded",
        "connected",
        "ended_cleanly",
        "frames_arrived",
        "frames_live",
        "pause_found",
        "mouth_moves_in_speech",
        "mouth_rests_in_pause",
        "pose_arrived",
        "latency_reported",
        "shown_mouth_moved",
        "screenshot_shows_head",
        "file_streamed",
        "file_in_sync",
        "offline_plays",
        "no_page_errors",
    ] {
        assert_eq!(
            seen["checks"][check]["ok"],
            serde_json::Value::Bool(true),
            "{check}: {} (all: {}; screenshots in {})",
            seen["checks"][check],
            seen["checks"],
            out.display()
        );
    }
    assert!(status.success(), "browser_test.mjs exited with {status}");
    assert!(out.join("head.png").is_file());
}
