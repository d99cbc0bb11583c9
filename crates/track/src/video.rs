//! Video in: `ffprobe` tells the stream's size and rate, `ffmpeg` decodes it to raw RGB24
//! frames through a pipe (no temporary files; memory stays at one frame).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};

use hava_io::child::StderrTail;

use crate::error::{Result, TrackError};
use crate::rect::Border;

/// One decoded frame, RGB, row-major, 3 bytes a pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbFrame {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl RgbFrame {
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<Self> {
        if width == 0 || height == 0 || data.len() != width as usize * height as usize * 3 {
            return Err(TrackError::Invalid(format!(
                "an RGB frame of {width}x{height} needs {} bytes, got {}",
                width as usize * height as usize * 3,
                data.len()
            )));
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    fn pixel(&self, x: i64, y: i64, border: Border) -> [f32; 3] {
        let (w, h) = (self.width as i64, self.height as i64);
        let (x, y) = match border {
            Border::Zero if x < 0 || y < 0 || x >= w || y >= h => return [0.0; 3],
            _ => (x.clamp(0, w - 1), y.clamp(0, h - 1)),
        };
        let o = ((y * w + x) * 3) as usize;
        [
            self.data[o] as f32,
            self.data[o + 1] as f32,
            self.data[o + 2] as f32,
        ]
    }

    /// Bilinear sample at `(x, y)` in pixel units, pixel centres at integers (OpenCV's
    /// convention, which MediaPipe's crops use).
    pub fn sample_bilinear(&self, x: f32, y: f32, border: Border) -> [f32; 3] {
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let p00 = self.pixel(x0, y0, border);
        let p10 = self.pixel(x0 + 1, y0, border);
        let p01 = self.pixel(x0, y0 + 1, border);
        let p11 = self.pixel(x0 + 1, y0 + 1, border);
        std::array::from_fn(|k| {
            let top = p00[k] + (p10[k] - p00[k]) * fx;
            let bottom = p01[k] + (p11[k] - p01[k]) * fx;
            top + (bottom - top) * fy
        })
    }
}

/// What `ffprobe` says of a file's first video stream.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoInfo {
    pub width: u32,
    pub height: u32,
    /// Frames per second (the stream's average rate).
    pub fps: f64,
    /// Whether the file also has an audio stream.
    pub has_audio: bool,
    /// Frames the container says it holds (or its duration times the rate), for progress;
    /// decoding decides the true count.
    pub estimated_frames: Option<u64>,
}

/// What ffprobe is asked: every stream and the container, as JSON ([`parse_probe`] reads it).
pub const PROBE_ARGS: [&str; 6] = [
    "-v",
    "error",
    "-show_streams",
    "-show_format",
    "-of",
    "json",
];

fn run_probe(path: &Path, ffprobe: &Path) -> Result<Vec<u8>> {
    let out = Command::new(ffprobe)
        .args(PROBE_ARGS)
        .arg(path)
        .output()
        .map_err(|e| {
            TrackError::video(
                path,
                format!("cannot run {} ({e}); install ffmpeg", ffprobe.display()),
            )
        })?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let line = stderr.lines().last().unwrap_or("").trim().to_string();
        return Err(TrackError::video(
            path,
            format!("not a readable video ({line})"),
        ));
    }
    Ok(out.stdout)
}

/// The widest or tallest frames decoded (portrait video too).
pub const MAX_SIDE: u64 = 8192;
/// The most pixels a decoded frame may have: 8K UHD's (a frame of RGB24 is 100 MB).
pub const MAX_PIXELS: u64 = 7680 * 4320;

/// Size, rate and streams of `path`. Errors: missing file, no video stream, a still
/// image, a file ffprobe cannot read.
pub fn probe(path: &Path, ffprobe: &Path) -> Result<VideoInfo> {
    if !path.is_file() {
        return Err(TrackError::video(path, "no such file"));
    }
    parse_probe(path, &run_probe(path, ffprobe)?)
}

/// What ffprobe's JSON answer (to [`PROBE_ARGS`]) says of `path`: its
/// numbers come from the file's headers, so they are checked as a stranger's input.
pub fn parse_probe(path: &Path, answer: &[u8]) -> Result<VideoInfo> {
    let info: serde_json::Value = serde_json::from_slice(answer).map_err(|e| {
        TrackError::video(
            path,
            format!(
                "unreadable ffprobe answer: {}",
                hava_io::one_line(&e.to_string())
            ),
        )
    })?;
    let streams = info["streams"].as_array().map_or(&[][..], Vec::as_slice);
    let video = streams
        .iter()
        .find(|s| s["codec_type"] == "video")
        .ok_or_else(|| TrackError::video(path, "has no video stream"))?;
    let format = info["format"]["format_name"].as_str().unwrap_or("");
    let still = format.contains("image2") || format.ends_with("_pipe");
    if still {
        return Err(TrackError::video(
            path,
            format!(
                "is a still image ({}), not a video",
                hava_io::one_line(format)
            ),
        ));
    }
    let dim = |key: &str| video[key].as_u64().filter(|&v| v > 0);
    let (Some(width), Some(height)) = (dim("width"), dim("height")) else {
        return Err(TrackError::video(path, "video stream without a frame size"));
    };
    // A header may claim any size, and every decoded frame is held whole: 8K is the limit.
    if width > MAX_SIDE || height > MAX_SIDE || width * height > MAX_PIXELS {
        return Err(TrackError::video(
            path,
            format!(
                "frames of {width}x{height} are larger than hava tracks (at most {MAX_SIDE} a side, {MAX_PIXELS} pixels)"
            ),
        ));
    }
    let rate = |key: &str| -> Option<f64> {
        let s = video[key].as_str()?;
        let (n, d) = s.split_once('/')?;
        let (n, d): (f64, f64) = (n.parse().ok()?, d.parse().ok()?);
        (n > 0.0 && d > 0.0).then_some(n / d)
    };
    let fps = rate("avg_frame_rate")
        .or_else(|| rate("r_frame_rate"))
        .filter(|f| f.is_finite() && *f > 0.0 && *f < 1000.0)
        .ok_or_else(|| TrackError::video(path, "video stream without a frame rate"))?;
    let number = |v: &serde_json::Value| v.as_str().and_then(|s| s.parse::<f64>().ok());
    let estimated_frames = number(&video["nb_frames"])
        .or_else(|| number(&info["format"]["duration"]).map(|d| d * fps))
        .filter(|n| n.is_finite() && *n >= 1.0)
        .map(|n| n.round() as u64);
    Ok(VideoInfo {
        width: width as u32,
        height: height as u32,
        fps,
        has_audio: streams.iter().any(|s| s["codec_type"] == "audio"),
        estimated_frames,
    })
}

/// Writes `video`'s soundtrack to `wav`: mono 16 kHz 16-bit PCM, the rate the speech
/// features read. An error names the video (no audio stream, ffmpeg missing).
pub fn extract_soundtrack(ffmpeg: &Path, video: &Path, wav: &Path) -> Result<()> {
    let out = Command::new(ffmpeg)
        .args(["-v", "error", "-nostdin", "-y", "-i"])
        .arg(video)
        .args(["-vn", "-ac", "1", "-ar", "16000", "-c:a", "pcm_s16le"])
        .arg(wav)
        .output()
        .map_err(|e| TrackError::video(video, format!("cannot run {} ({e})", ffmpeg.display())))?;
    if !out.status.success() {
        return Err(TrackError::video(
            video,
            format!(
                "no soundtrack ({})",
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        ));
    }
    Ok(())
}

/// Frames of a video, decoded by an ffmpeg child process, in order.
pub struct Decoder {
    path: PathBuf,
    info: VideoInfo,
    child: Child,
    stdout: ChildStdout,
    /// Drained while frames are read (a corrupt file's log would otherwise fill the pipe
    /// and stall ffmpeg); taken when decoding ends.
    stderr: Option<StderrTail>,
    frames: u64,
}

impl Decoder {
    pub fn open(path: &Path, ffmpeg: &Path, ffprobe: &Path) -> Result<Self> {
        let info = probe(path, ffprobe)?;
        let mut child = Command::new(ffmpeg)
            .args(["-v", "error", "-nostdin", "-i"])
            .arg(path)
            .args(["-map", "0:v:0", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                TrackError::video(
                    path,
                    format!("cannot run {} ({e}); install ffmpeg", ffmpeg.display()),
                )
            })?;
        let stdout = child.stdout.take().expect("stdout is piped");
        let stderr = Some(StderrTail::drain(child.stderr.take(), 16 * 1024));
        Ok(Self {
            path: path.to_path_buf(),
            info,
            child,
            stdout,
            stderr,
            frames: 0,
        })
    }

    pub fn info(&self) -> &VideoInfo {
        &self.info
    }

    /// The next frame; `None` at the end. A decoder failure (a corrupt file) is an error
    /// naming the file and ffmpeg's message.
    pub fn next_frame(&mut self) -> Result<Option<RgbFrame>> {
        let size = self.info.width as usize * self.info.height as usize * 3;
        let mut data = vec![0u8; size];
        let mut filled = 0;
        while filled < size {
            match self.stdout.read(&mut data[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(TrackError::io(&self.path, "cannot read decoded frames", e)),
            }
        }
        if filled == size {
            self.frames += 1;
            return Ok(Some(RgbFrame::new(
                self.info.width,
                self.info.height,
                data,
            )?));
        }
        let status = self
            .child
            .wait()
            .map_err(|e| TrackError::io(&self.path, "ffmpeg did not finish", e))?;
        let stderr = self
            .stderr
            .take()
            .map(|tail| tail.last_lines(1))
            .unwrap_or_default();
        if !status.success() || (self.frames == 0 && filled == 0) {
            let line = if stderr.is_empty() {
                "no frames decoded"
            } else {
                &stderr
            };
            return Err(TrackError::video(
                &self.path,
                format!(
                    "decoding failed after {} frames ({})",
                    self.frames,
                    hava_io::one_line(line)
                ),
            ));
        }
        Ok(None)
    }
}

impl Drop for Decoder {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
