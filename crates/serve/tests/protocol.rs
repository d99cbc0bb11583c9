//! The server's protocol, limits and HTTP side with a stand-in engine (no model): every
//! bad input is answered with an error message and a close, and the server goes on
//! serving new sessions afterwards.

mod common;

use std::time::Duration;

use common::*;
use hava_serve::protocol::{MAX_MESSAGE_BYTES, decode_binary_frame};
use hava_serve::{Limits, ServeOptions};
use tokio_tungstenite::tungstenite::Message;

fn options(limits: Limits) -> ServeOptions {
    ServeOptions {
        limits,
        ..ServeOptions::default()
    }
}

const HEADER: &str = r#"{"type":"start","sample_rate":16000,"format":"f32le"}"#;

/// A whole session: header, audio in chunks, end; the transcript to the close.
async fn session(
    addr: std::net::SocketAddr,
    header: &str,
    audio: &[u8],
    chunk: usize,
) -> Transcript {
    let mut ws = connect(addr, "").await;
    send_text(&mut ws, header).await;
    let ready = recv_json(&mut ws).await;
    assert_eq!(ready["type"], "ready", "{ready}");
    for piece in audio.chunks(chunk) {
        send_binary(&mut ws, piece.to_vec()).await;
    }
    send_text(&mut ws, r#"{"type":"end"}"#).await;
    read_to_close(&mut ws, Duration::from_secs(30)).await
}

/// The server still runs a full session after whatever came before.
async fn still_serves(addr: std::net::SocketAddr) {
    let audio = f32le(&synthetic_speech(0.5, SR, 1));
    let t = session(addr, HEADER, &audio, 3200).await;
    let end = t.texts.last().unwrap();
    assert_eq!(end["type"], "end", "{end}");
    assert_eq!(end["frames"], 30);
    assert_eq!(t.close_code(), 1000);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_ready_and_end_follow_the_protocol() {
    let addr = start(FakeEngine::shared(), None, ServeOptions::default()).await;
    let mut ws = connect(addr, "").await;
    send_text(&mut ws, HEADER).await;
    let ready = recv_json(&mut ws).await;
    assert_eq!(ready["type"], "ready");
    assert_eq!(ready["fps"], 60.0);
    assert_eq!(ready["vertex_count"], 468);
    assert_eq!(ready["arkit_names"].as_array().unwrap().len(), 52);
    assert_eq!(ready["arkit_names"][0], "eyeBlinkLeft");
    assert!((ready["lookahead_ms"].as_f64().unwrap() - 100.0).abs() < 1e-9);
    let audio = f32le(&synthetic_speech(1.0, SR, 2));
    for piece in audio.chunks(4 * 640) {
        send_binary(&mut ws, piece.to_vec()).await;
    }
    send_text(&mut ws, r#"{"type":"end"}"#).await;
    let t = read_to_close(&mut ws, Duration::from_secs(30)).await;
    let frames = t.frames();
    assert_eq!(frames.len(), 60);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f["index"], i);
        assert!((f["time"].as_f64().unwrap() - i as f64 / 60.0).abs() < 1e-12);
        assert_eq!(f["arkit"].as_array().unwrap().len(), 52);
        assert_eq!(f["pose"].as_array().unwrap().len(), 3);
        assert!(f.get("vertices").is_none(), "not asked for");
    }
    let end = t.texts.last().unwrap();
    assert_eq!(end["type"], "end");
    assert_eq!(end["frames"], 60);
    assert!((end["audio_seconds"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    assert!(end["max_lag_ms"].as_f64().unwrap() >= 0.0);
    assert_eq!(t.close_code(), 1000);
}

/// 48 kHz s16le in, binary frames out: the frame count of the resampled audio, every
/// frame decodes, and the asked outputs only.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn resampled_input_and_binary_frames() {
    let addr = start(FakeEngine::shared(), None, ServeOptions::default()).await;
    let n = 48_000 * 5 / 2 + 17;
    let audio = s16le(&synthetic_speech(n as f64 / 48_000.0, 48_000, 3));
    let header = r#"{"type":"start","sample_rate":48000,"format":"s16le","fps":30,
                     "outputs":["pose","vertices"],"encoding":"binary"}"#;
    let t = session(addr, header, &audio, 2 * 2400).await;
    let resampled = hava_audio::resample::output_len(n, 48_000, 16_000);
    let want = (resampled as f64 * 30.0 / 16_000.0).floor() as usize;
    assert_eq!(t.binaries.len(), want);
    for (i, b) in t.binaries.iter().enumerate() {
        let f = decode_binary_frame(b).expect("a binary frame");
        assert_eq!(f.index as usize, i);
        assert_eq!(f.time, i as f64 / 30.0);
        assert!(f.arkit.is_empty());
        assert_eq!(f.pose.len(), 3);
        assert_eq!(f.vertices.len(), 468 * 3);
    }
    let end = t.texts.last().unwrap();
    assert_eq!(end["frames"], want);
    assert!((end["audio_seconds"].as_f64().unwrap() - n as f64 / 48_000.0).abs() < 1e-9);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_messages_get_an_error_and_a_close() {
    let addr = start(FakeEngine::shared(), None, ServeOptions::default()).await;
    let text = |s: &str| Message::Text(s.into());
    let bin = |b: Vec<u8>| Message::Binary(b.into());
    let cases: Vec<(&str, Vec<Message>, &str, u16)> = vec![
        (
            "malformed json",
            vec![text("{not json")],
            "malformed header",
            1008,
        ),
        (
            "unknown field",
            vec![text(r#"{"type":"start","sample_rate":16000,"volume":3}"#)],
            "volume",
            1008,
        ),
        (
            "unknown type",
            vec![text(r#"{"type":"hello","sample_rate":16000}"#)],
            "first message",
            1008,
        ),
        (
            "unknown output",
            vec![text(
                r#"{"type":"start","sample_rate":16000,"outputs":["mesh"]}"#,
            )],
            "mesh",
            1008,
        ),
        (
            "rate out of range",
            vec![text(r#"{"type":"start","sample_rate":200000}"#)],
            "sample_rate",
            1008,
        ),
        (
            "binary before the header",
            vec![bin(vec![0; 64])],
            "before the header",
            1008,
        ),
        (
            "header too long",
            vec![text(&format!(
                r#"{{"type":"start","sample_rate":16000,"x":"{}"}}"#,
                "y".repeat(20_000)
            ))],
            "at most",
            1008,
        ),
        (
            "partial sample",
            vec![text(HEADER), bin(vec![0; 4 * 100 + 2])],
            "partial",
            1008,
        ),
        (
            "text other than end",
            vec![text(HEADER), text(r#"{"type":"pause"}"#)],
            "only binary audio",
            1008,
        ),
        (
            "second header",
            vec![text(HEADER), text(HEADER)],
            "only binary audio",
            1008,
        ),
        (
            "message too large",
            vec![text(HEADER), bin(vec![0; MAX_MESSAGE_BYTES + 4])],
            "at most",
            1009,
        ),
    ];
    for (what, messages, want, code) in cases {
        let t = error_for(addr, messages).await;
        let message = t.error();
        assert!(message.contains(want), "{what}: {message}");
        assert_eq!(t.close_code(), code, "{what}");
    }
    // Far past the limit: the WebSocket layer refuses the frame; still an error and a close.
    let t = error_for(
        addr,
        vec![text(HEADER), bin(vec![0; 4 * MAX_MESSAGE_BYTES])],
    )
    .await;
    assert!(
        t.texts.is_empty() || t.texts.last().unwrap()["type"] == "error",
        "{:?}",
        t.texts
    );
    still_serves(addr).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn audio_length_limit() {
    let limits = Limits {
        max_audio_s: 1.0,
        ..Limits::default()
    };
    let addr = start(FakeEngine::shared(), None, options(limits)).await;
    let audio = f32le(&synthetic_speech(1.5, SR, 4));
    let mut ws = connect(addr, "").await;
    send_text(&mut ws, HEADER).await;
    assert_eq!(recv_json(&mut ws).await["type"], "ready");
    for piece in audio.chunks(4 * 1600) {
        if futures_util::SinkExt::send(&mut ws, Message::Binary(piece.to_vec().into()))
            .await
            .is_err()
        {
            break;
        }
    }
    let t = read_to_close(&mut ws, Duration::from_secs(20)).await;
    assert!(t.error().contains("limit of 1 s"), "{}", t.error());
    assert_eq!(t.close_code(), 1008);
    still_serves(addr).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_sessions_are_closed() {
    let limits = Limits {
        idle_timeout: Duration::from_millis(700),
        ..Limits::default()
    };
    let addr = start(FakeEngine::shared(), None, options(limits)).await;
    // No header at all.
    let mut ws = connect(addr, "").await;
    let t = read_to_close(&mut ws, Duration::from_secs(10)).await;
    assert!(t.error().contains("idle"), "{}", t.error());
    assert_eq!(t.close_code(), 1008);
    // A header, some audio, then silence.
    let mut ws = connect(addr, "").await;
    send_text(&mut ws, HEADER).await;
    send_binary(&mut ws, f32le(&synthetic_speech(0.3, SR, 5))).await;
    let t = read_to_close(&mut ws, Duration::from_secs(10)).await;
    assert_eq!(t.texts[0]["type"], "ready");
    assert!(t.error().contains("idle"), "{}", t.error());
    still_serves(addr).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn session_limit_refuses_then_frees() {
    let limits = Limits {
        max_sessions: 1,
        ..Limits::default()
    };
    let addr = start(FakeEngine::shared(), None, options(limits)).await;
    let mut first = connect(addr, "").await;
    send_text(&mut first, HEADER).await;
    assert_eq!(recv_json(&mut first).await["type"], "ready");
    let t = error_for(addr, vec![Message::Text(HEADER.into())]).await;
    assert!(t.error().contains("limit of 1 sessions"), "{}", t.error());
    assert_eq!(t.close_code(), 1013);
    send_text(&mut first, r#"{"type":"end"}"#).await;
    let t = read_to_close(&mut first, Duration::from_secs(10)).await;
    assert_eq!(t.texts.last().unwrap()["type"], "end");
    drop(first);
    // The place frees once the first session's thread is done.
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    loop {
        let mut ws = connect(addr, "").await;
        send_text(&mut ws, HEADER).await;
        let answer = recv_json(&mut ws).await;
        if answer["type"] == "ready" {
            break;
        }
        assert!(tokio::time::Instant::now() < deadline, "{answer}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// A client that sends audio but does not read its frames is dropped with an error once
/// its queue is full, instead of the server buffering its frames.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_stops_reading_is_dropped() {
    // The queue holds more than the 30 frames `still_serves` gets at once from the fake
    // engine (it emits a whole chunk's frames together): a client that reads must not trip
    // the limit when the writer task is scheduled late on a loaded host (it did at 16).
    let limits = Limits {
        max_pending_frames: 64,
        idle_timeout: Duration::from_secs(10),
        ..Limits::default()
    };
    let addr = start(FakeEngine::shared(), None, options(limits)).await;
    let mut ws = connect(addr, "").await;
    let header = r#"{"type":"start","sample_rate":16000,"outputs":["vertices"]}"#;
    send_text(&mut ws, header).await;
    // 120 s of frames with 468 vertices each (~15 kB of JSON a frame): far more than the
    // socket buffers hold, sent without reading.
    let audio = f32le(&vec![0.0; 16_000 * 120]);
    let mut sent = 0usize;
    for piece in audio.chunks(MAX_MESSAGE_BYTES) {
        let send = futures_util::SinkExt::send(&mut ws, Message::Binary(piece.to_vec().into()));
        match tokio::time::timeout(Duration::from_secs(3), send).await {
            Ok(Ok(())) => sent += piece.len(),
            _ => break,
        }
    }
    assert!(sent > 0);
    let t = read_to_close(&mut ws, Duration::from_secs(30)).await;
    assert_eq!(t.texts[0]["type"], "ready");
    assert!(t.frames().len() < 120 * 60, "{} frames", t.frames().len());
    assert!(t.error().contains("not reading"), "{}", t.error());
    assert_eq!(t.close_code(), 1008);
    still_serves(addr).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn token_is_required_when_set() {
    let o = ServeOptions {
        token: Some("s3cret".into()),
        ..ServeOptions::default()
    };
    let addr = start(FakeEngine::shared(), None, o).await;
    let refused = tokio_tungstenite::connect_async(format!("ws://{addr}/ws")).await;
    match refused {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => assert_eq!(r.status(), 401),
        other => panic!("expected 401, got {:?}", other.map(|_| ())),
    }
    let wrong = tokio_tungstenite::connect_async(format!("ws://{addr}/ws?token=s3creT")).await;
    assert!(wrong.is_err());
    let mut ws = connect(addr, "?token=s3cret").await;
    send_text(&mut ws, HEADER).await;
    assert_eq!(recv_json(&mut ws).await["type"], "ready");
    // Bearer header.
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let mut request = format!("ws://{addr}/ws").into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Authorization", "Bearer s3cret".parse().unwrap());
    let (mut ws, _) = tokio_tungstenite::connect_async(request).await.unwrap();
    send_text(&mut ws, HEADER).await;
    assert_eq!(recv_json(&mut ws).await["type"], "ready");
    assert_eq!(http_get(addr, "/info", "").await.0, 401);
    assert_eq!(http_get(addr, "/info?token=s3cret", "").await.0, 200);
    assert_eq!(
        http_get(addr, "/info", "Authorization: Bearer s3cret\r\n")
            .await
            .0,
        200
    );
    // The page itself needs no token (it asks for one).
    assert_eq!(http_get(addr, "/", "").await.0, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn http_routes() {
    let three = tempfile::tempdir().unwrap();
    let pkg = three.path().join("node_modules/three");
    std::fs::create_dir_all(pkg.join("build")).unwrap();
    std::fs::write(pkg.join("package.json"), r#"{"version":"0.187.0"}"#).unwrap();
    std::fs::write(
        pkg.join("build/three.module.js"),
        "export const REVISION = '187';",
    )
    .unwrap();
    std::fs::write(three.path().join("secret.txt"), "no").unwrap();
    let o = ServeOptions {
        three_dir: Some(pkg.clone()),
        ..ServeOptions::default()
    };
    let addr = start(FakeEngine::shared(), Some(b"glTF-test".to_vec()), o).await;

    let (status, head, body) = http_get(addr, "/", "").await;
    assert_eq!(status, 200);
    assert!(head.to_ascii_lowercase().contains("text/html"));
    assert!(String::from_utf8_lossy(&body).contains("<html"));
    let (status, head, _) = http_get(addr, "/viewer/viewer.js", "").await;
    assert_eq!(status, 200);
    assert!(head.contains("text/javascript"));
    assert_eq!(http_get(addr, "/viewer/nope.js", "").await.0, 404);

    let (status, head, body) = http_get(addr, "/three/build/three.module.js", "").await;
    assert_eq!(status, 200);
    assert!(head.contains("text/javascript"));
    assert!(body.starts_with(b"export"));
    for bad in [
        "/three/..%2Fsecret.txt",
        "/three/build/..%2F..%2F..%2Fsecret.txt",
    ] {
        let (status, _, body) = http_get(addr, bad, "").await;
        assert!(status == 400 || status == 404, "{bad}: {status}");
        assert_ne!(body, b"no", "{bad}");
    }
    assert_eq!(http_get(addr, "/three/missing.js", "").await.0, 404);

    let (status, head, body) = http_get(addr, "/head.glb", "").await;
    assert_eq!(status, 200);
    assert!(head.contains("model/gltf-binary"));
    assert_eq!(body, b"glTF-test");

    let (status, _, body) = http_get(addr, "/info", "").await;
    assert_eq!(status, 200);
    let info: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(info["fps"], 60.0);
    assert_eq!(info["sample_rate"], 16000);
    assert_eq!(info["vertex_count"], 468);
    assert_eq!(info["arkit_names"].as_array().unwrap().len(), 52);
    assert!((info["lookahead_ms"].as_f64().unwrap() - 100.0).abs() < 1e-9);
    assert_eq!(info["model"], "fake");
    assert!(info["version"].is_string());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn missing_three_says_how_to_get_it() {
    let empty = tempfile::tempdir().unwrap();
    let o = ServeOptions {
        three_dir: Some(empty.path().join("node_modules/three")),
        ..ServeOptions::default()
    };
    let addr = start(FakeEngine::shared(), None, o).await;
    let (status, _, body) = http_get(addr, "/three/build/three.module.js", "").await;
    assert_eq!(status, 404);
    let body = String::from_utf8_lossy(&body);
    assert!(
        body.contains(&format!(
            "npm install three@0.187.0 --prefix {}",
            empty.path().display()
        )),
        "{body}"
    );
    assert_eq!(http_get(addr, "/head.glb", "").await.0, 404);
}

/// `hava bench --serve`'s client on the stand-in engine: every frame arrives, within the
/// look-ahead plus the chunking.
#[test]
fn loopback_bench_measures_every_frame() {
    let samples = synthetic_speech(1.0, SR, 9);
    let report = hava_serve::bench::run_bench(FakeEngine::shared(), &samples, 2).unwrap();
    assert_eq!(report.frames, 2 * 60);
    assert_eq!(report.kept_up, 2, "{report}");
    assert!(report.p50_ms >= 0.0 && report.max_ms < 1000.0, "{report}");
    assert!((report.lookahead_ms - 100.0).abs() < 1e-9);
    assert!(hava_serve::bench::run_bench(FakeEngine::shared(), &samples, 0).is_err());
}
