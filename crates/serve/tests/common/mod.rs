//! Shared test helpers: a server in-process on a loopback port, a WebSocket client, raw
//! HTTP requests, a stand-in engine that makes frames without a model, and synthetic speech.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use hava_animate::{Frame, FrameSink};
use hava_serve::{Engine, EngineError, EngineInfo, EngineSession, ServeOptions, Server};
use serde_json::Value;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

pub type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

pub const SR: u32 = 16_000;

/// Starts a server on 127.0.0.1:0 in the current runtime; returns its address.
pub async fn start(
    engine: Arc<dyn Engine>,
    head_glb: Option<Vec<u8>>,
    options: ServeOptions,
) -> SocketAddr {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let server = Server::new(engine, head_glb, options);
    tokio::spawn(server.serve(listener, std::future::pending()));
    addr
}

pub async fn connect(addr: SocketAddr, query: &str) -> Ws {
    let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws{query}"))
        .await
        .unwrap();
    ws
}

pub async fn send_text(ws: &mut Ws, text: &str) {
    ws.send(Message::Text(text.into())).await.unwrap();
}

pub async fn send_binary(ws: &mut Ws, bytes: Vec<u8>) {
    ws.send(Message::Binary(bytes.into())).await.unwrap();
}

/// The next text message as JSON (pings skipped), within 30 s.
pub async fn recv_json(ws: &mut Ws) -> Value {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(30), ws.next())
            .await
            .expect("a message within 30 s")
            .expect("the connection is open")
            .expect("a message");
        match m {
            Message::Text(t) => return serde_json::from_str(t.as_str()).unwrap(),
            Message::Ping(_) | Message::Pong(_) => {}
            other => panic!("expected text, got {other:?}"),
        }
    }
}

/// Everything the server sends until it closes (or the stream ends), within `limit`.
pub struct Transcript {
    pub texts: Vec<Value>,
    pub binaries: Vec<Vec<u8>>,
    pub close: Option<CloseFrame>,
}

impl Transcript {
    /// The final `error` message's text (panics if the last text is not one).
    pub fn error(&self) -> &str {
        let last = self.texts.last().expect("a message");
        assert_eq!(last["type"], "error", "{last}");
        last["message"].as_str().unwrap()
    }

    pub fn close_code(&self) -> u16 {
        u16::from(self.close.as_ref().expect("a close frame").code)
    }

    pub fn frames(&self) -> Vec<&Value> {
        self.texts.iter().filter(|v| v["type"] == "frame").collect()
    }
}

pub async fn read_to_close(ws: &mut Ws, limit: Duration) -> Transcript {
    let mut t = Transcript {
        texts: Vec::new(),
        binaries: Vec::new(),
        close: None,
    };
    let deadline = tokio::time::Instant::now() + limit;
    loop {
        let next = tokio::time::timeout_at(deadline, ws.next())
            .await
            .expect("the server closes in time");
        match next {
            Some(Ok(Message::Text(s))) => t.texts.push(serde_json::from_str(s.as_str()).unwrap()),
            Some(Ok(Message::Binary(b))) => t.binaries.push(b.to_vec()),
            Some(Ok(Message::Close(frame))) => {
                t.close = frame;
                return t;
            }
            Some(Ok(_)) => {}
            Some(Err(_)) | None => return t,
        }
    }
}

/// One session's error answer to `messages` sent after connecting.
pub async fn error_for(addr: SocketAddr, messages: Vec<Message>) -> Transcript {
    let mut ws = connect(addr, "").await;
    for m in messages {
        // The server may already have closed: later sends can fail.
        if ws.send(m).await.is_err() {
            break;
        }
    }
    read_to_close(&mut ws, Duration::from_secs(20)).await
}

/// A raw HTTP/1.1 GET: (status, headers text, body).
pub async fn http_get(addr: SocketAddr, path: &str, extra: &str) -> (u16, String, Vec<u8>) {
    let mut s = TcpStream::connect(addr).await.unwrap();
    let request =
        format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n{extra}\r\n");
    s.write_all(request.as_bytes()).await.unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).await.unwrap();
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let status = head.split_whitespace().nth(1).unwrap().parse().unwrap();
    let mut body = raw[split + 4..].to_vec();
    if head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked")
    {
        body = dechunk(&body);
    }
    (status, head, body)
}

fn dechunk(mut b: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let line = b.windows(2).position(|w| w == b"\r\n").unwrap();
        let n = usize::from_str_radix(std::str::from_utf8(&b[..line]).unwrap().trim(), 16).unwrap();
        if n == 0 {
            return out;
        }
        out.extend_from_slice(&b[line + 2..line + 2 + n]);
        b = &b[line + 2 + n + 2..];
    }
}

pub fn f32le(samples: &[f32]) -> Vec<u8> {
    samples.iter().flat_map(|s| s.to_le_bytes()).collect()
}

pub fn s16le(samples: &[f32]) -> Vec<u8> {
    samples
        .iter()
        .flat_map(|s| ((s.clamp(-1.0, 1.0) * 32767.0).round() as i16).to_le_bytes())
        .collect()
}

pub use hava_testkit::synthetic_speech;

/// A stand-in engine: frame `i` is final once the audio reaches `i / fps + LOOKAHEAD_S`;
/// its values are functions of `i` (ARKit weights `i / 1000`, pose `[i / 1000, 0, 0]`, the
/// template's 468 vertices at `i`). Frame count at the end: `floor(seconds * fps)`, at
/// least 1, as hava-animate's timeline.
pub struct FakeEngine {
    info: EngineInfo,
}

pub const FAKE_LOOKAHEAD_S: f64 = 0.1;
pub const FAKE_VERTICES: usize = 468;

impl FakeEngine {
    pub fn shared() -> Arc<dyn Engine> {
        Arc::new(FakeEngine {
            info: EngineInfo {
                fps: 60.0,
                lookahead_s: FAKE_LOOKAHEAD_S,
                vertex_count: FAKE_VERTICES,
                arkit: true,
                pose: true,
                model: "fake".into(),
            },
        })
    }
}

impl Engine for FakeEngine {
    fn info(&self) -> &EngineInfo {
        &self.info
    }

    fn session(&self, fps: f64) -> Result<Box<dyn EngineSession + '_>, EngineError> {
        Ok(Box::new(FakeSession {
            fps,
            received: 0,
            sent: 0,
            max_lag_s: 0.0,
        }))
    }
}

struct FakeSession {
    fps: f64,
    received: usize,
    sent: usize,
    max_lag_s: f64,
}

impl FakeSession {
    fn send_until(
        &mut self,
        frames: usize,
        sink: &mut dyn FrameSink,
    ) -> Result<usize, EngineError> {
        let start = self.sent;
        let face = vec![0.0f32; FAKE_VERTICES * 3];
        while self.sent < frames {
            let i = self.sent;
            let arkit = [i as f32 / 1000.0; 52];
            let face: Vec<f32> = face.iter().map(|_| i as f32).collect();
            sink.frame(&Frame {
                index: i,
                face: &face,
                arkit: Some(&arkit),
                shown: &face,
                posed: &face,
                pose: Some([i as f64 / 1000.0, 0.0, 0.0]),
            })?;
            let lag = self.received as f64 / f64::from(SR) - i as f64 / self.fps;
            self.max_lag_s = self.max_lag_s.max(lag);
            self.sent += 1;
        }
        Ok(self.sent - start)
    }
}

impl EngineSession for FakeSession {
    fn lookahead_s(&self) -> f64 {
        FAKE_LOOKAHEAD_S
    }

    fn push(&mut self, samples: &[f32], sink: &mut dyn FrameSink) -> Result<usize, EngineError> {
        self.received += samples.len();
        let ready = self.received as f64 / f64::from(SR) - FAKE_LOOKAHEAD_S;
        let frames = if ready < 0.0 {
            0
        } else {
            (ready * self.fps).floor() as usize + 1
        };
        let total = self.total();
        self.send_until(frames.min(total.saturating_sub(1)), sink)
    }

    fn finish(&mut self, sink: &mut dyn FrameSink) -> Result<usize, EngineError> {
        let total = self.total();
        self.send_until(total, sink)
    }

    fn max_lag_s(&self) -> f64 {
        self.max_lag_s
    }
}

impl FakeSession {
    fn total(&self) -> usize {
        ((self.received as f64 * self.fps / f64::from(SR)).floor() as usize).max(1)
    }
}
