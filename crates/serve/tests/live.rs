//! The real engine end to end (needs hava-animate's `Live` with real frames): a tiny seeded
//! checkpoint of the default face (log-mel features, no downloaded weights) served
//! in-process; the streamed frames equal the offline run's, for both encodings; other input
//! rates give the frame count of their 16 kHz audio; `/head.glb` and `/info` describe the
//! shown head.

mod common;

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use common::*;
use hava_animate::{AnimateOptions, Finished, Frame, FrameSink, Output, Speech};
use hava_serve::bench::random_chunks;
use hava_serve::protocol::decode_binary_frame;
use hava_serve::{AnimatorEngine, Engine, ServeOptions};

fn default_face() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/face/canonical_face.obj")
}

/// A tiny checkpoint with both stages, its weights redrawn so the head moves (as
/// hava-animate's tests make it).
fn make_checkpoint(path: &Path) {
    let template = hava_mesh::Mesh::load(default_face()).unwrap();
    let provenance = serde_json::json!({"tool": "hava-serve tests", "mesh_fps": 60.0});
    hava_bench::reference::save_seeded_checkpoint(
        path,
        &template,
        &hava_testkit::tiny_config(""),
        7,
        true,
        provenance,
    )
    .unwrap();
}

/// The options every test's server and offline run use.
fn options() -> &'static AnimateOptions {
    static OPTIONS: OnceLock<AnimateOptions> = OnceLock::new();
    OPTIONS.get_or_init(|| {
        let dir = Box::leak(Box::new(tempfile::tempdir().unwrap()));
        let ckpt = dir.path().join("tiny.safetensors");
        make_checkpoint(&ckpt);
        let mut o = hava_serve::serve_options();
        o.model = Some(ckpt);
        o
    })
}

/// One engine for the whole test binary (loading the ICT head and fitting its solver).
fn engine() -> Arc<AnimatorEngine> {
    static ENGINE: OnceLock<Arc<AnimatorEngine>> = OnceLock::new();
    ENGINE
        .get_or_init(|| Arc::new(AnimatorEngine::new(options().clone()).unwrap()))
        .clone()
}

#[derive(Default)]
struct Collect {
    arkit: Vec<Vec<f32>>,
    pose: Vec<Vec<f32>>,
    face: Vec<Vec<f32>>,
}

impl FrameSink for Collect {
    fn frame(&mut self, frame: &Frame) -> hava_animate::Result<()> {
        assert_eq!(frame.index, self.face.len());
        self.arkit
            .push(frame.arkit.map(|a| a.to_vec()).unwrap_or_default());
        self.pose.push(
            frame
                .pose
                .map(|p| p.map(|x| x as f32).to_vec())
                .unwrap_or_default(),
        );
        self.face.push(frame.face.to_vec());
        Ok(())
    }

    fn finish(self: Box<Self>, _: &mut Finished) -> hava_animate::Result<Vec<Output>> {
        Ok(Vec::new())
    }
}

/// The offline run of 16 kHz `samples` through the same animator.
fn offline(samples: &[f32]) -> Collect {
    let engine = engine();
    let speech = Speech {
        path: PathBuf::from("offline.wav"),
        samples: samples.to_vec(),
        decode_time: Duration::ZERO,
    };
    let mut take = engine.animator().start(&speech, &()).unwrap();
    let mut sink = Collect::default();
    take.play(&mut [&mut sink], &()).unwrap();
    sink
}

fn max_diff(a: &[Vec<f32>], b: &[Vec<f32>]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            assert_eq!(x.len(), y.len());
            hava_testkit::max_abs_diff(x, y)
        })
        .fold(0.0, f32::max)
}

fn as_f32s(v: &serde_json::Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

/// Streams 16 kHz f32 `samples` in random 20-100 ms chunks; returns the frames received.
async fn stream(samples: &[f32], encoding: &str, seed: u64) -> (Collect, serde_json::Value) {
    let engine: Arc<dyn Engine> = engine();
    let addr = start(engine, None, ServeOptions::default()).await;
    let mut ws = connect(addr, "").await;
    let header = format!(
        r#"{{"type":"start","sample_rate":16000,"format":"f32le",
            "outputs":["arkit","pose","vertices"],"encoding":"{encoding}"}}"#
    );
    send_text(&mut ws, &header).await;
    let ready = recv_json(&mut ws).await;
    assert_eq!(ready["type"], "ready", "{ready}");
    assert!(ready["lookahead_ms"].as_f64().unwrap() > 0.0);
    for range in random_chunks(samples.len(), SR, seed) {
        send_binary(&mut ws, f32le(&samples[range])).await;
    }
    send_text(&mut ws, r#"{"type":"end"}"#).await;
    let t = read_to_close(&mut ws, Duration::from_secs(120)).await;
    assert_eq!(t.close_code(), 1000);
    let mut got = Collect::default();
    for f in t.frames() {
        assert_eq!(f["index"], got.face.len());
        got.arkit.push(as_f32s(&f["arkit"]));
        got.pose.push(as_f32s(&f["pose"]));
        got.face.push(as_f32s(&f["vertices"]));
    }
    for b in &t.binaries {
        let f = decode_binary_frame(b).expect("a binary frame");
        assert_eq!(f.index as usize, got.face.len());
        got.arkit.push(f.arkit);
        got.pose.push(f.pose);
        got.face.push(f.vertices);
    }
    (got, t.texts.last().unwrap().clone())
}

async fn streamed_equals_offline(encoding: &str, seed: u64) {
    let samples = synthetic_speech(3.0, SR, seed);
    let want = offline(&samples);
    let (got, end) = stream(&samples, encoding, seed).await;
    assert_eq!(end["type"], "end", "{end}");
    assert_eq!(end["frames"], want.face.len());
    assert_eq!(got.face.len(), 180);
    assert!(want.arkit[0].len() == 52 && want.pose[0].len() == 3);
    for (what, a, b) in [
        ("arkit", &got.arkit, &want.arkit),
        ("pose", &got.pose, &want.pose),
        ("vertices", &got.face, &want.face),
    ] {
        let d = max_diff(a, b);
        assert!(d <= 1e-5, "{encoding} {what}: max difference {d}");
    }
}

/// Needs real frames from `Live`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streamed_json_frames_equal_offline() {
    streamed_equals_offline("json", 11).await;
}

/// Needs real frames from `Live`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streamed_binary_frames_equal_offline() {
    streamed_equals_offline("binary", 12).await;
}

/// Needs real frames from `Live`: 48 kHz s16le in; the frame count of its 16 kHz audio,
/// and the frames of that audio (the resampler is the file decoder's).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn input_at_48k_gives_the_frames_of_its_16k_audio() {
    let engine: Arc<dyn Engine> = engine();
    let addr = start(engine, None, ServeOptions::default()).await;
    let n = 48_000 * 2 + 123;
    let input = synthetic_speech(n as f64 / 48_000.0, 48_000, 13);
    let bytes = s16le(&input);
    let mut ws = connect(addr, "").await;
    send_text(
        &mut ws,
        r#"{"type":"start","sample_rate":48000,"format":"s16le","outputs":["arkit"]}"#,
    )
    .await;
    assert_eq!(recv_json(&mut ws).await["type"], "ready");
    for range in random_chunks(input.len(), 48_000, 13) {
        send_binary(&mut ws, bytes[2 * range.start..2 * range.end].to_vec()).await;
    }
    send_text(&mut ws, r#"{"type":"end"}"#).await;
    let t = read_to_close(&mut ws, Duration::from_secs(120)).await;
    let decoded: Vec<f32> = bytes
        .chunks_exact(2)
        .map(|b| f32::from(i16::from_le_bytes([b[0], b[1]])) / 32768.0)
        .collect();
    let at_16k = hava_audio::resample::resample(&decoded, 48_000, 16_000).unwrap();
    let want = offline(&at_16k);
    assert_eq!(t.frames().len(), want.face.len());
    assert_eq!(
        want.face.len(),
        (at_16k.len() as f64 * 60.0 / 16_000.0) as usize
    );
    assert_eq!(t.texts.last().unwrap()["frames"], want.face.len());
    let got: Vec<Vec<f32>> = t.frames().iter().map(|f| as_f32s(&f["arkit"])).collect();
    let d = max_diff(&got, &want.arkit);
    assert!(d <= 1e-4, "arkit: max difference {d}");
}

/// Needs `Live::lookahead_s`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn head_glb_and_info_describe_the_head() {
    let glb = engine().head_glb().unwrap().expect("the ICT head");
    assert_eq!(&glb[..4], b"glTF");
    let json_len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    let json: serde_json::Value = serde_json::from_slice(&glb[20..20 + json_len]).unwrap();
    let names = json["meshes"][0]["extras"]["targetNames"].clone();
    for name in hava_arkit::ARKIT_NAMES {
        assert!(
            names
                .as_array()
                .is_some_and(|a| a.iter().any(|n| n == name)),
            "morph target {name} in {names}"
        );
    }
    let engine: Arc<dyn Engine> = engine();
    let addr = start(engine, Some(glb.clone()), ServeOptions::default()).await;
    let (status, _, body) = http_get(addr, "/head.glb", "").await;
    assert_eq!(status, 200);
    assert_eq!(body, glb);
    let (status, _, body) = http_get(addr, "/info", "").await;
    assert_eq!(status, 200);
    let info: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(info["fps"], 60.0);
    assert_eq!(info["vertex_count"], 468);
    assert_eq!(info["arkit"], true);
    assert!(info["lookahead_ms"].as_f64().unwrap() > 0.0, "{info}");
}
