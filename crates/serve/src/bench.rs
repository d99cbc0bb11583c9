//! `hava bench --serve`: a loopback client. Starts the server in-process on 127.0.0.1:0,
//! streams a clip in real time in 20-100 ms chunks on K concurrent sessions, and measures
//! each frame's latency: its arrival (wall time) minus the wall time its audio time was
//! reached (the session's start plus the frame's time), since the audio goes out at
//! exactly the real-time pace.

use std::fmt;
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use tokio::net::TcpListener;
use tokio_tungstenite::tungstenite::Message;

use crate::engine::Engine;
use crate::error::{Result, ServeError};
use crate::protocol::decode_binary_frame;
use crate::server::{Limits, ServeOptions, Server};

/// The most sessions and seconds of audio a run may take (it runs in real time).
pub const MAX_SESSIONS: usize = 64;
pub const MAX_SECONDS: f64 = 120.0;

/// The latency goal: a frame leaves by its audio time plus this, beyond the look-ahead.
pub const GOAL_MS: f64 = 250.0;

/// What a run measured.
#[derive(Debug, Clone)]
pub struct ServeBench {
    pub sessions: usize,
    pub audio_seconds: f64,
    pub lookahead_ms: f64,
    pub frames: usize,
    pub p50_ms: f64,
    pub p95_ms: f64,
    pub max_ms: f64,
    /// Per session: the largest latency beyond the look-ahead (ms).
    pub worst_beyond_lookahead_ms: Vec<f64>,
    /// Sessions whose every frame arrived within look-ahead + [`GOAL_MS`].
    pub kept_up: usize,
    /// The median latency of the last quarter of each session's frames minus that of its
    /// first quarter (ms): near 0 when the sessions keep pace, growing when they fall
    /// behind.
    pub drift_ms: f64,
    pub wall: Duration,
}

impl fmt::Display for ServeBench {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "serve: {} concurrent real-time sessions of {:.1} s (20-100 ms chunks, loopback)",
            self.sessions, self.audio_seconds
        )?;
        writeln!(
            f,
            "  frame latency (arrival - audio time): p50 {:.0} ms, p95 {:.0} ms, max {:.0} ms over {} frames",
            self.p50_ms, self.p95_ms, self.max_ms, self.frames
        )?;
        writeln!(f, "  algorithmic look-ahead: {:.0} ms", self.lookahead_ms)?;
        let worst = self
            .worst_beyond_lookahead_ms
            .iter()
            .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
        writeln!(
            f,
            "  drift (last quarter's p50 - first quarter's): {:+.0} ms",
            self.drift_ms
        )?;
        write!(
            f,
            "  kept up (every frame within look-ahead + {GOAL_MS:.0} ms): {}/{} sessions (worst {:.0} ms beyond the look-ahead); wall {:.1} s",
            self.kept_up,
            self.sessions,
            worst,
            self.wall.as_secs_f64()
        )
    }
}

/// Streams `samples` (16 kHz) on `sessions` concurrent sessions of a server on `engine`.
pub fn run_bench(engine: Arc<dyn Engine>, samples: &[f32], sessions: usize) -> Result<ServeBench> {
    let rate = f64::from(hava_audio::SPEECH_SAMPLE_RATE);
    let seconds = samples.len() as f64 / rate;
    if !(1..=MAX_SESSIONS).contains(&sessions) {
        return Err(ServeError::Option(format!(
            "{sessions} sessions: must be in 1..={MAX_SESSIONS}"
        )));
    }
    if samples.is_empty() || seconds > MAX_SECONDS {
        return Err(ServeError::Option(format!(
            "{seconds:.1} s of audio: must be in (0, {MAX_SECONDS}]"
        )));
    }
    let fps = engine.info().fps;
    let lookahead_ms = engine.info().lookahead_s * 1000.0;
    let io = |what: &str| {
        let what = what.to_string();
        move |source| ServeError::Io { what, source }
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(io("starting the runtime"))?;
    let samples: Arc<[f32]> = samples.into();
    let started = Instant::now();
    let per_session = runtime.block_on(async move {
        let listener = TcpListener::bind("127.0.0.1:0")
            .await
            .map_err(io("binding 127.0.0.1:0"))?;
        let addr = listener.local_addr().map_err(io("listening"))?;
        let options = ServeOptions {
            limits: Limits {
                max_sessions: sessions,
                ..Limits::default()
            },
            ..ServeOptions::default()
        };
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let server = Server::new(engine, None, options);
        let serving = tokio::spawn(server.serve(listener, async {
            let _ = stopped.await;
        }));
        let tasks: Vec<_> = (0..sessions)
            .map(|k| {
                let samples = Arc::clone(&samples);
                tokio::spawn(one_session(addr, samples, fps, k as u64))
            })
            .collect();
        let mut out = Vec::new();
        for t in tasks {
            let r = t
                .await
                .map_err(|e| ServeError::Option(format!("bench session failed: {e}")))?;
            out.push(r.map_err(ServeError::Option)?);
        }
        let _ = stop.send(());
        let _ = serving.await;
        Ok::<_, ServeError>(out)
    })?;
    let wall = started.elapsed();
    let quarter_median = |last: bool| {
        let mut v: Vec<f64> = per_session
            .iter()
            .flat_map(|l| {
                let q = l.len() / 4;
                if last { &l[l.len() - q..] } else { &l[..q] }
            })
            .copied()
            .collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    let drift_ms = quarter_median(true) - quarter_median(false);
    let mut all: Vec<f64> = per_session.iter().flatten().copied().collect();
    all.sort_by(f64::total_cmp);
    let pick = |q: f64| all[((all.len() - 1) as f64 * q).round() as usize];
    let worst: Vec<f64> = per_session
        .iter()
        .map(|l| l.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b)) - lookahead_ms)
        .collect();
    Ok(ServeBench {
        sessions,
        audio_seconds: seconds,
        lookahead_ms,
        frames: all.len(),
        p50_ms: pick(0.5),
        p95_ms: pick(0.95),
        max_ms: pick(1.0),
        kept_up: worst.iter().filter(|&&w| w <= GOAL_MS).count(),
        drift_ms,
        worst_beyond_lookahead_ms: worst,
        wall,
    })
}

/// One real-time session; the latency of each frame (ms).
async fn one_session(
    addr: std::net::SocketAddr,
    samples: Arc<[f32]>,
    fps: f64,
    seed: u64,
) -> std::result::Result<Vec<f64>, String> {
    let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws"))
        .await
        .map_err(|e| format!("connect: {e}"))?;
    let (mut tx, mut rx) = ws.split();
    let header = r#"{"type":"start","sample_rate":16000,"format":"f32le","outputs":["arkit","pose"],"encoding":"binary"}"#;
    tx.send(Message::Text(header.into()))
        .await
        .map_err(|e| e.to_string())?;
    match rx.next().await {
        Some(Ok(Message::Text(t))) if t.as_str().contains("\"ready\"") => {}
        other => return Err(format!("no ready message: {other:?}")),
    }
    let start = tokio::time::Instant::now();
    let sender = tokio::spawn(async move {
        let rate = hava_audio::SPEECH_SAMPLE_RATE;
        for chunk in random_chunks(samples.len(), rate, seed) {
            // A chunk leaves when its last sample's time is reached: real time.
            let due = Duration::from_secs_f64(chunk.end as f64 / f64::from(rate));
            tokio::time::sleep_until(start + due).await;
            let bytes: Vec<u8> = samples[chunk]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect();
            if tx.send(Message::Binary(bytes.into())).await.is_err() {
                return;
            }
        }
        let _ = tx.send(Message::Text(r#"{"type":"end"}"#.into())).await;
    });
    let mut latencies = Vec::new();
    while let Some(message) = rx.next().await {
        match message.map_err(|e| e.to_string())? {
            Message::Binary(b) => {
                let frame = decode_binary_frame(&b).ok_or("a bad binary frame")?;
                let due = start + Duration::from_secs_f64(frame.index as f64 / fps);
                let now = tokio::time::Instant::now();
                let ms = if now >= due {
                    (now - due).as_secs_f64() * 1000.0
                } else {
                    -(due - now).as_secs_f64() * 1000.0
                };
                latencies.push(ms);
            }
            Message::Text(t) if t.as_str().contains("\"error\"") => {
                return Err(format!("server error: {}", t.as_str()));
            }
            Message::Close(_) => break,
            _ => {}
        }
    }
    let _ = sender.await;
    Ok(latencies)
}

/// Seeded chunks of 20..=100 ms of audio at `rate` covering `n` samples: how the loopback
/// client (and the tests) cut a clip.
pub fn random_chunks(n: usize, rate: u32, seed: u64) -> Vec<std::ops::Range<usize>> {
    let mut rng = hava_rng::SplitMix64::new(seed);
    let mut at = 0;
    let mut out = Vec::new();
    while at < n {
        let ms = 20 + rng.below(81) as usize;
        let end = (at + ms * rate as usize / 1000).min(n);
        out.push(at..end);
        at = end;
    }
    out
}
