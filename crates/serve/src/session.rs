//! One WebSocket session (docs/serve.md, "WebSocket session").
//!
//! Three parts, so that neither compute nor a slow client blocks the runtime:
//! - the reader (this task) takes the header, then audio chunks, checks each against the
//!   limits and hands it to the compute thread through a small bounded queue (a client that
//!   sends faster than the session computes waits on TCP, not on server memory);
//! - the compute thread decodes, resamples and runs the engine session, encoding every
//!   frame it sends; its frames queue is bounded too, and a client that lets it fill (does
//!   not read its frames) is dropped with an error rather than buffered;
//! - the writer task sends the queued messages, the final `end` or `error`, and the close.
//!   A send that stalls longer than the idle timeout drops the connection.

use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::ws::{CloseFrame, Message, WebSocket, close_code};
use futures_util::stream::{SplitSink, SplitStream};
use futures_util::{SinkExt, StreamExt};
use hava_animate::{Finished, Frame, FrameSink, Output};
use tokio::sync::{OwnedSemaphorePermit, mpsc, oneshot};
use tokio::time::timeout;

use crate::engine::Engine;
use crate::protocol::{
    Encoding, FrameOut, Header, check_chunk, decode_samples, end_message, error_message, parse_end,
    parse_header, ready_message,
};
use crate::server::Shared;
use hava_audio::resample::StreamResampler;

/// Audio chunks queued for a session's compute (each at most 1 MiB).
const INPUT_QUEUE: usize = 4;

/// The longest wait for a client's close reply.
const DRAIN_LIMIT: Duration = Duration::from_secs(5);

/// The rate the engine takes.
const ENGINE_RATE: u32 = hava_audio::SPEECH_SAMPLE_RATE;

/// A message that ends the session, then the close code.
struct Ending {
    text: String,
    code: u16,
}

impl Ending {
    fn error(code: u16, message: impl AsRef<str>) -> Self {
        Ending {
            text: error_message(message.as_ref()),
            code,
        }
    }
}

enum Input {
    Audio(Bytes),
    End,
}

enum Out {
    Send(Message),
    Final(Ending),
}

/// Answers a connection the server will not take (at its session limit) and closes it.
pub(crate) async fn refuse(socket: WebSocket, message: String, stall: Duration) {
    let (mut sink, mut stream) = socket.split();
    close_with(&mut sink, Ending::error(close_code::AGAIN, message), stall).await;
    drain(&mut stream, stall).await;
}

/// After our close: reads (and drops) what the client still sends until its close reply,
/// for at most `limit`. Closing a socket with unread input resets the connection, and the
/// reset can destroy our error message in the client's receive buffer before it reads it.
async fn drain(stream: &mut SplitStream<WebSocket>, limit: Duration) {
    let limit = limit.min(DRAIN_LIMIT);
    let _ = timeout(limit, async {
        while let Some(Ok(message)) = stream.next().await {
            if matches!(message, Message::Close(_)) {
                break;
            }
        }
    })
    .await;
}

/// Runs one session to its end; `permit` is its place under the session limit, held until
/// both this task and the compute thread are done.
pub(crate) async fn run(socket: WebSocket, shared: Arc<Shared>, permit: OwnedSemaphorePermit) {
    let idle = shared.limits.idle_timeout;
    let (mut sink, mut stream) = socket.split();
    let header = match read_header(&mut stream, idle, shared.engine.as_ref()).await {
        Ok(h) => h,
        Err(Some(ending)) => {
            close_with(&mut sink, ending, idle).await;
            return drain(&mut stream, idle).await;
        }
        Err(None) => return,
    };
    let id = shared
        .next_session
        .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let (in_tx, in_rx) = mpsc::channel(INPUT_QUEUE);
    let (out_tx, out_rx) = mpsc::channel(shared.limits.max_pending_frames.max(2));
    let permit = Arc::new(permit);
    let thread_permit = Arc::clone(&permit);
    let engine = Arc::clone(&shared.engine);
    let thread_header = header.clone();
    let spawned = std::thread::Builder::new()
        .name(format!("hava-session-{id}"))
        .spawn(move || {
            compute(engine.as_ref(), &thread_header, id, in_rx, out_tx);
            drop(thread_permit);
        });
    if let Err(e) = spawned {
        let ending = Ending::error(close_code::ERROR, format!("cannot start a session: {e}"));
        close_with(&mut sink, ending, idle).await;
        return drain(&mut stream, idle).await;
    }
    let (abort_tx, abort_rx) = oneshot::channel();
    let mut writer = tokio::spawn(write_loop(sink, out_rx, abort_rx, idle));
    tokio::select! {
        read = read_loop(&mut stream, &in_tx, &header, &shared) => {
            // The abort goes first: with the input closed, the compute thread stops, and
            // the writer must see the error before it sees the thread's queue close.
            if let Err(ending) = read {
                let _ = abort_tx.send(ending);
            }
            drop(in_tx);
            let _ = (&mut writer).await;
        }
        // The compute side ended the session (its error, or the client fell behind).
        _ = &mut writer => {}
    }
    drain(&mut stream, idle).await;
    drop(permit);
}

/// The first message: the header (pings aside).
async fn read_header(
    stream: &mut SplitStream<WebSocket>,
    idle: Duration,
    engine: &dyn Engine,
) -> Result<Header, Option<Ending>> {
    loop {
        match next_message(stream, idle).await? {
            Message::Text(text) => {
                let header = parse_header(text.as_str())
                    .map_err(|m| Some(Ending::error(close_code::POLICY, m)))?;
                if header.arkit && !engine.info().arkit {
                    return Err(Some(Ending::error(
                        close_code::POLICY,
                        "this server's character gives no ARKit weights (its template is not the default face's topology): ask for pose or vertices",
                    )));
                }
                return Ok(header);
            }
            Message::Binary(_) => {
                return Err(Some(Ending::error(
                    close_code::POLICY,
                    "binary audio before the header: send {\"type\": \"start\", ...} first",
                )));
            }
            Message::Ping(_) | Message::Pong(_) => {}
            Message::Close(_) => return Err(None),
        }
    }
}

/// The audio and the `end`: `Ok` when the end was passed on, the client closed, or the
/// compute side is gone (it sends its own final message).
async fn read_loop(
    stream: &mut SplitStream<WebSocket>,
    in_tx: &mpsc::Sender<Input>,
    header: &Header,
    shared: &Shared,
) -> Result<(), Ending> {
    let limits = &shared.limits;
    let max_samples = (limits.max_audio_s * f64::from(header.sample_rate)) as u64;
    let mut samples = 0u64;
    loop {
        let message = match next_message(stream, limits.idle_timeout).await {
            Ok(m) => m,
            Err(Some(ending)) => return Err(ending),
            Err(None) => return Ok(()),
        };
        let input = match message {
            Message::Binary(bytes) => {
                let n = check_chunk(bytes.len(), header.format).map_err(|m| {
                    let code = if bytes.len() > crate::protocol::MAX_MESSAGE_BYTES {
                        close_code::SIZE
                    } else {
                        close_code::POLICY
                    };
                    Ending::error(code, m)
                })?;
                samples += n as u64;
                if samples > max_samples {
                    return Err(Ending::error(
                        close_code::POLICY,
                        format!(
                            "the session's audio passed its limit of {} s",
                            limits.max_audio_s
                        ),
                    ));
                }
                Input::Audio(bytes)
            }
            Message::Text(text) => {
                parse_end(text.as_str()).map_err(|m| Ending::error(close_code::POLICY, m))?;
                Input::End
            }
            Message::Ping(_) | Message::Pong(_) => continue,
            Message::Close(_) => return Ok(()),
        };
        let end = matches!(input, Input::End);
        if in_tx.send(input).await.is_err() || end {
            return Ok(());
        }
    }
}

/// The next message, within the idle timeout; `Err(None)`: the client is gone.
async fn next_message(
    stream: &mut SplitStream<WebSocket>,
    idle: Duration,
) -> Result<Message, Option<Ending>> {
    match timeout(idle, stream.next()).await {
        Err(_) => Err(Some(Ending::error(
            close_code::POLICY,
            format!(
                "idle for {} s: no message from the client",
                idle.as_secs_f64()
            ),
        ))),
        Ok(None) => Err(None),
        // Too large a message or a protocol error; a reset connection fails the answer too.
        Ok(Some(Err(e))) => Err(Some(Ending::error(
            close_code::SIZE,
            format!("cannot read the message: {e} (at most 1 MiB)"),
        ))),
        Ok(Some(Ok(m))) => Ok(m),
    }
}

/// Sends the queued messages, then the final one and the close.
async fn write_loop(
    mut sink: SplitSink<WebSocket, Message>,
    mut out_rx: mpsc::Receiver<Out>,
    mut abort_rx: oneshot::Receiver<Ending>,
    stall: Duration,
) {
    let mut abort_open = true;
    loop {
        tokio::select! {
            biased;
            abort = &mut abort_rx, if abort_open => match abort {
                Ok(ending) => return close_with(&mut sink, ending, stall).await,
                Err(_) => abort_open = false,
            },
            out = out_rx.recv() => match out {
                Some(Out::Send(message)) => {
                    if !matches!(timeout(stall, sink.send(message)).await, Ok(Ok(()))) {
                        return;
                    }
                }
                Some(Out::Final(ending)) => return close_with(&mut sink, ending, stall).await,
                // The compute thread stopped without a word: the client went away.
                None => return,
            },
        }
    }
}

/// Sends the ending's message and a close frame, each within `stall`.
async fn close_with(sink: &mut SplitSink<WebSocket, Message>, ending: Ending, stall: Duration) {
    if !matches!(
        timeout(stall, sink.send(Message::Text(ending.text.into()))).await,
        Ok(Ok(()))
    ) {
        return;
    }
    let reason = if ending.code == close_code::NORMAL {
        "end"
    } else {
        "error"
    };
    let close = Message::Close(Some(CloseFrame {
        code: ending.code,
        reason: reason.into(),
    }));
    let _ = timeout(stall, sink.send(close)).await;
}

/// The compute thread's body: runs the session and queues its final message.
fn compute(
    engine: &dyn Engine,
    header: &Header,
    id: u64,
    in_rx: mpsc::Receiver<Input>,
    out_tx: mpsc::Sender<Out>,
) {
    let result = std::panic::catch_unwind(AssertUnwindSafe(|| {
        compute_inner(engine, header, id, in_rx, &out_tx)
    }));
    let ending = match result {
        Ok(Ok(Some(end))) => Ending {
            text: end,
            code: close_code::NORMAL,
        },
        Ok(Ok(None)) => return,
        Ok(Err(ending)) => ending,
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            tracing::error!("session {id} panicked: {what}");
            Ending::error(close_code::ERROR, format!("internal error: {what}"))
        }
    };
    // Blocks only while the writer is still there to drain the queue.
    let _ = out_tx.blocking_send(Out::Final(ending));
}

/// `Ok(Some(end message))` at the end of the audio, `Ok(None)` when the client went away.
fn compute_inner(
    engine: &dyn Engine,
    header: &Header,
    id: u64,
    mut in_rx: mpsc::Receiver<Input>,
    out_tx: &mpsc::Sender<Out>,
) -> Result<Option<String>, Ending> {
    let failed = |what: &str, e: &dyn std::fmt::Display| {
        Ending::error(close_code::ERROR, format!("{what}: {e}"))
    };
    let info = engine.info();
    let fps = header.fps.unwrap_or(info.fps);
    let mut session = engine
        .session(fps)
        .map_err(|e| failed("cannot start a session", &e))?;
    let ready = ready_message(id, fps, session.lookahead_s(), info.vertex_count);
    if out_tx
        .blocking_send(Out::Send(Message::Text(ready.into())))
        .is_err()
    {
        return Ok(None);
    }
    let mut resampler = (header.sample_rate != ENGINE_RATE)
        .then(|| StreamResampler::new(header.sample_rate, ENGINE_RATE))
        .transpose()
        .map_err(|e| failed("cannot resample", &e))?;
    let mut sink = QueueSink {
        out: out_tx,
        header,
        fps,
        sent: 0,
        state: SinkState::Open,
    };
    let (mut samples, mut resampled) = (Vec::new(), Vec::new());
    let mut received = 0usize;
    loop {
        let Some(input) = in_rx.blocking_recv() else {
            return Ok(None);
        };
        samples.clear();
        let end = match input {
            Input::Audio(bytes) => {
                decode_samples(&bytes, header.format, &mut samples);
                received += samples.len();
                false
            }
            Input::End => true,
        };
        let chunk = match &mut resampler {
            Some(r) => {
                resampled.clear();
                r.push(&samples, &mut resampled)
                    .map_err(|e| failed("cannot resample", &e))?;
                if end {
                    r.finish(&mut resampled)
                        .map_err(|e| failed("cannot resample", &e))?;
                }
                &resampled
            }
            None => &samples,
        };
        if !chunk.is_empty() {
            session
                .push(chunk, &mut sink)
                .map_err(|e| failed("animation failed", &e))?;
        }
        if end {
            session
                .finish(&mut sink)
                .map_err(|e| failed("animation failed", &e))?;
        }
        match sink.state {
            SinkState::Open => {}
            SinkState::Closed => return Ok(None),
            SinkState::Behind => {
                return Err(Ending::error(
                    close_code::POLICY,
                    format!(
                        "the client is not reading its frames ({} unsent): session dropped",
                        out_tx.max_capacity()
                    ),
                ));
            }
        }
        if end {
            let seconds = received as f64 / f64::from(header.sample_rate);
            return Ok(Some(end_message(sink.sent, seconds, session.max_lag_s())));
        }
    }
}

#[derive(Clone, Copy, PartialEq)]
enum SinkState {
    Open,
    /// The frames queue was full: the client is not keeping up.
    Behind,
    /// The writer is gone.
    Closed,
}

/// Encodes each frame as the header asks and queues it without waiting.
struct QueueSink<'a> {
    out: &'a mpsc::Sender<Out>,
    header: &'a Header,
    fps: f64,
    sent: usize,
    state: SinkState,
}

impl FrameSink for QueueSink<'_> {
    fn frame(&mut self, frame: &Frame) -> hava_animate::Result<()> {
        if self.state != SinkState::Open {
            return Ok(());
        }
        let out = FrameOut {
            index: frame.index,
            fps: self.fps,
            arkit: frame.arkit.filter(|_| self.header.arkit),
            pose: self.header.pose.then_some(frame.pose),
            vertices: self.header.vertices.then_some(frame.face),
        };
        let message = match self.header.encoding {
            Encoding::Json => Message::Text(out.json().into()),
            Encoding::Binary => Message::Binary(out.binary().into()),
        };
        match self.out.try_send(Out::Send(message)) {
            Ok(()) => self.sent += 1,
            Err(mpsc::error::TrySendError::Full(_)) => self.state = SinkState::Behind,
            Err(mpsc::error::TrySendError::Closed(_)) => self.state = SinkState::Closed,
        }
        Ok(())
    }

    fn finish(self: Box<Self>, _finished: &mut Finished) -> hava_animate::Result<Vec<Output>> {
        Ok(Vec::new())
    }
}
