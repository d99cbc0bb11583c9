//! The HTTP side (docs/serve.md, "HTTP"): the routes, the token, the session limit.

use std::future::Future;
use std::net::SocketAddr;
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicU64;
use std::time::Duration;

use axum::Router;
use axum::body::Body;
use axum::extract::ws::WebSocketUpgrade;
use axum::extract::{RawQuery, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;

use crate::engine::Engine;
use crate::error::{Result, ServeError};
use crate::protocol::MAX_MESSAGE_BYTES;
use crate::session;

/// The three.js version the viewer is written against (the npm package it imports).
pub const THREE_VERSION: &str = "0.187.0";

/// What bounds the server's work.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Sessions at once; more are answered with an error.
    pub max_sessions: usize,
    /// Seconds a session may go without a client message (and a send may stall).
    pub idle_timeout: Duration,
    /// Seconds of audio one session may send.
    pub max_audio_s: f64,
    /// Messages (frames) queued for a client before it counts as not reading.
    pub max_pending_frames: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_sessions: 16,
            idle_timeout: Duration::from_secs(30),
            max_audio_s: 600.0,
            // 4 s of frames at 60 fps: more than a client that reads ever has in flight.
            max_pending_frames: 240,
        }
    }
}

/// How the server is set up, apart from the engine.
#[derive(Debug, Clone, Default)]
pub struct ServeOptions {
    /// `/ws` and `/info` need this token (query `token=` or `Authorization: Bearer`).
    pub token: Option<String>,
    /// The three.js npm package folder (`.../node_modules/three`); `None`: [`default_three_dir`].
    pub three_dir: Option<PathBuf>,
    pub limits: Limits,
}

/// Where three.js is looked for without `--three`: `$HAVA_BROWSER_TOOLS/node_modules/three`
/// (the CI's npm prefix), else `<hava cache dir>/viewer/node_modules/three`.
pub fn default_three_dir() -> PathBuf {
    match std::env::var_os("HAVA_BROWSER_TOOLS").filter(|v| !v.is_empty()) {
        Some(prefix) => PathBuf::from(prefix).join("node_modules/three"),
        None => crate::viewer_setup::ViewerSetup::in_cache(
            &hava_features::setup::resolve_cache_dir(None)
                .unwrap_or_else(|_| PathBuf::from(".cache/hava")),
        )
        .three_dir(),
    }
}

/// What every request and session shares.
pub(crate) struct Shared {
    pub engine: Arc<dyn Engine>,
    pub limits: Limits,
    pub sessions: Arc<Semaphore>,
    pub next_session: AtomicU64,
    token: Option<String>,
    three_dir: PathBuf,
    head_glb: Option<Vec<u8>>,
}

/// `hava serve`'s server: build it, then [`Server::serve`] it on a listener.
#[derive(Clone)]
pub struct Server {
    shared: Arc<Shared>,
}

impl Server {
    /// `head_glb`: the `/head.glb` bytes ([`crate::head_glb`]); `None` answers 404.
    pub fn new(engine: Arc<dyn Engine>, head_glb: Option<Vec<u8>>, options: ServeOptions) -> Self {
        let limits = options.limits;
        Server {
            shared: Arc::new(Shared {
                engine,
                sessions: Arc::new(Semaphore::new(limits.max_sessions)),
                limits,
                next_session: AtomicU64::new(0),
                token: options.token.filter(|t| !t.is_empty()),
                three_dir: options.three_dir.unwrap_or_else(default_three_dir),
                head_glb,
            }),
        }
    }

    pub fn router(&self) -> Router {
        Router::new()
            .route("/", get(index))
            .route("/viewer/{*file}", get(viewer_file))
            .route("/three/{*path}", get(three_file))
            .route("/head.glb", get(head_glb))
            .route("/info", get(info))
            .route("/ws", get(ws))
            .with_state(Arc::clone(&self.shared))
    }

    /// Serves on `listener` until `shutdown` completes.
    pub async fn serve(
        self,
        listener: TcpListener,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> Result<()> {
        axum::serve(listener, self.router())
            .with_graceful_shutdown(shutdown)
            .await
            .map_err(|source| ServeError::Io {
                what: "serving".into(),
                source,
            })
    }
}

/// Binds `bind`, calls `listening` with the address, and serves until Ctrl-C, on a runtime
/// of its own (the caller needs none).
pub fn run(server: Server, bind: SocketAddr, listening: impl FnOnce(SocketAddr)) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|source| ServeError::Io {
            what: "starting the runtime".into(),
            source,
        })?;
    runtime.block_on(async move {
        let listener = TcpListener::bind(bind)
            .await
            .map_err(|source| ServeError::Io {
                what: format!("cannot listen on {bind}"),
                source,
            })?;
        let addr = listener.local_addr().map_err(|source| ServeError::Io {
            what: "listening".into(),
            source,
        })?;
        listening(addr);
        server
            .serve(listener, async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await
    })
}

/// The viewer's files, built into the binary: one line per file.
const VIEWER_FILES: &[(&str, &[u8])] = &[
    ("index.html", include_bytes!("../viewer/index.html")),
    ("viewer.js", include_bytes!("../viewer/viewer.js")),
    ("viewer.css", include_bytes!("../viewer/viewer.css")),
    ("worklet.js", include_bytes!("../viewer/worklet.js")),
];

fn content_type(name: &str) -> &'static str {
    match Path::new(name).extension().and_then(|e| e.to_str()) {
        Some("html") => "text/html; charset=utf-8",
        Some("js" | "mjs") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("json" | "map") => "application/json",
        Some("wasm") => "application/wasm",
        Some("glb") => "model/gltf-binary",
        Some("png") => "image/png",
        Some("svg") => "image/svg+xml",
        Some("txt" | "md") => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

fn file_response(name: &str, bytes: impl Into<Body>) -> Response {
    ([(header::CONTENT_TYPE, content_type(name))], bytes.into()).into_response()
}

fn not_found(message: String) -> Response {
    (StatusCode::NOT_FOUND, message).into_response()
}

async fn index() -> Response {
    viewer_file(axum::extract::Path("index.html".into())).await
}

async fn viewer_file(axum::extract::Path(file): axum::extract::Path<String>) -> Response {
    match VIEWER_FILES.iter().find(|(name, _)| *name == file) {
        Some((name, bytes)) => file_response(name, *bytes),
        None => not_found(format!("no viewer file {file}")),
    }
}

/// `path` inside `root` when every component is a plain name (no `..`, no root, no
/// drive), so a request cannot leave the package folder.
fn safe_join(root: &Path, path: &str) -> Option<PathBuf> {
    let relative = Path::new(path);
    let plain = !path.is_empty()
        && !path.contains('\\')
        && relative
            .components()
            .all(|c| matches!(c, Component::Normal(_)));
    plain.then(|| root.join(relative))
}

async fn three_file(
    State(shared): State<Arc<Shared>>,
    axum::extract::Path(path): axum::extract::Path<String>,
) -> Response {
    let root = &shared.three_dir;
    let Some(file) = safe_join(root, &path) else {
        return (StatusCode::BAD_REQUEST, format!("bad path {path:?}")).into_response();
    };
    if !root.join("package.json").is_file() {
        let prefix = root
            .parent()
            .filter(|p| p.ends_with("node_modules"))
            .and_then(Path::parent)
            .map_or_else(|| root.display().to_string(), |p| p.display().to_string());
        return not_found(format!(
            "three.js is not installed at {}: run `hava setup --viewer` or \
             `npm install three@{THREE_VERSION} --prefix {prefix}` \
             (or pass --three DIR naming a node_modules/three folder)",
            root.display()
        ));
    }
    match tokio::fs::read(&file).await {
        Ok(bytes) => file_response(&path, bytes),
        Err(_) => not_found(format!("no file {path} in three.js at {}", root.display())),
    }
}

async fn head_glb(State(shared): State<Arc<Shared>>) -> Response {
    match &shared.head_glb {
        Some(bytes) => file_response("head.glb", bytes.clone()),
        None => not_found(
            "this server shows the bare template (--head canonical or another --template): it has no ARKit head"
                .into(),
        ),
    }
}

/// Whether the request carries the token (when there is one), in constant time.
fn authorised(shared: &Shared, headers: &HeaderMap, query: Option<&str>) -> bool {
    let Some(token) = &shared.token else {
        return true;
    };
    let same = |given: &str| {
        given.len() == token.len()
            && given
                .bytes()
                .zip(token.bytes())
                .fold(0u8, |acc, (a, b)| acc | (a ^ b))
                == 0
    };
    let bearer = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .is_some_and(|t| same(t.trim()));
    let in_query = query.is_some_and(|q| {
        q.split('&')
            .filter_map(|pair| pair.strip_prefix("token="))
            .any(|t| same(&percent_decode(t)))
    });
    bearer || in_query
}

/// `%XX` and `+` decoded (a token in a URL may be escaped).
fn percent_decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'%' => {
                let hex = bytes
                    .get(i + 1..i + 3)
                    .filter(|h| h.iter().all(u8::is_ascii_hexdigit))
                    .and_then(|h| u8::from_str_radix(std::str::from_utf8(h).ok()?, 16).ok());
                match hex {
                    Some(b) => {
                        out.push(b);
                        i += 3;
                        continue;
                    }
                    None => out.push(b'%'),
                }
            }
            b'+' => out.push(b' '),
            b => out.push(b),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn unauthorised() -> Response {
    (
        StatusCode::UNAUTHORIZED,
        [(header::WWW_AUTHENTICATE, "Bearer")],
        "this server needs its token: ?token=T or Authorization: Bearer T",
    )
        .into_response()
}

async fn info(
    State(shared): State<Arc<Shared>>,
    RawQuery(query): RawQuery,
    headers: HeaderMap,
) -> Response {
    if !authorised(&shared, &headers, query.as_deref()) {
        return unauthorised();
    }
    let engine_info = shared.engine.info().clone();
    let body = serde_json::json!({
        "fps": engine_info.fps,
        "sample_rate": hava_audio::SPEECH_SAMPLE_RATE,
        "lookahead_ms": engine_info.lookahead_s * 1000.0,
        "arkit_names": hava_arkit::ARKIT_NAMES.as_slice(),
        "arkit": engine_info.arkit,
        "pose": engine_info.pose,
        "vertex_count": engine_info.vertex_count,
        "model": engine_info.model,
        "version": env!("CARGO_PKG_VERSION"),
        "head_glb": shared.head_glb.is_some(),
        "max_sessions": shared.limits.max_sessions,
        "max_message_bytes": MAX_MESSAGE_BYTES,
        "idle_timeout_s": shared.limits.idle_timeout.as_secs_f64(),
        "max_audio_s": shared.limits.max_audio_s,
    });
    (
        [(header::CONTENT_TYPE, "application/json")],
        body.to_string(),
    )
        .into_response()
}

async fn ws(
    State(shared): State<Arc<Shared>>,
    RawQuery(query): RawQuery,
    headers: HeaderMap,
    upgrade: WebSocketUpgrade,
) -> Response {
    if !authorised(&shared, &headers, query.as_deref()) {
        return unauthorised();
    }
    // A little over the protocol's limit, so a message just past it is read and answered
    // by the session's own check; far larger ones fail in the reader (answered as well).
    let upgrade = upgrade
        .max_message_size(MAX_MESSAGE_BYTES + (64 << 10))
        .max_frame_size(MAX_MESSAGE_BYTES + (64 << 10));
    let stall = shared.limits.idle_timeout;
    match Arc::clone(&shared.sessions).try_acquire_owned() {
        Ok(permit) => upgrade.on_upgrade(move |socket| session::run(socket, shared, permit)),
        Err(_) => {
            let message = format!(
                "the server is at its limit of {} sessions: try again later",
                shared.limits.max_sessions
            );
            upgrade.on_upgrade(move |socket| session::refuse(socket, message, stall))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_stay_inside_the_package() {
        let root = Path::new("/srv/three");
        assert_eq!(
            safe_join(root, "build/three.module.js"),
            Some(PathBuf::from("/srv/three/build/three.module.js"))
        );
        for bad in [
            "../secret",
            "build/../../x",
            "/etc/passwd",
            "a\\..\\b",
            "",
            "./x",
        ] {
            assert_eq!(safe_join(root, bad), None, "{bad}");
        }
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("a%20b+c%2x"), "a b c%2x");
        assert_eq!(percent_decode("%"), "%");
        assert_eq!(percent_decode("abc%41"), "abcA");
    }
}
