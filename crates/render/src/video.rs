//! Preview videos: frames are streamed as raw RGBA into an `ffmpeg` subprocess
//! (`-f rawvideo -pix_fmt rgba`), muxed with the speech wav as the soundtrack (libx264 +
//! aac, yuv420p, faststart), written to a temporary file that is renamed into place when
//! ffmpeg succeeds. Memory stays flat in the video's length: nothing is buffered beyond
//! the pipe. When ffmpeg is not installed the frames are written as numbered PNGs into a
//! folder instead, and the typed [`PreviewOutcome`] says so.

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{SyncSender, sync_channel};
use std::thread::JoinHandle;

use hava_io::child::StderrTail;

use crate::atomic::temp_path_for;
use crate::error::{RenderError, Result};
use crate::image::RgbaImage;
use crate::raster::Renderer;

/// How to encode a preview.
#[derive(Debug, Clone, PartialEq)]
pub struct PreviewSettings {
    /// Frames per second of the pushed frames (the mesh sequence's rate).
    pub fps: f64,
    /// Soundtrack (any format ffmpeg reads; normally the input speech wav).
    pub audio: Option<PathBuf>,
    /// The ffmpeg program: a name looked up on PATH, or a path.
    pub ffmpeg: PathBuf,
    /// x264 constant rate factor: lower is better quality (18 is visually lossless).
    pub crf: u8,
    /// Write PNG frames even when ffmpeg is available.
    pub force_png_frames: bool,
}

impl PreviewSettings {
    pub fn new(fps: f64) -> Self {
        Self {
            fps,
            audio: None,
            ffmpeg: PathBuf::from("ffmpeg"),
            crf: 20,
            force_png_frames: false,
        }
    }

    pub fn with_audio(mut self, audio: impl Into<PathBuf>) -> Self {
        self.audio = Some(audio.into());
        self
    }
}

/// Why frames went to PNG files instead of a video.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FallbackReason {
    /// The ffmpeg program could not be found.
    FfmpegNotFound { program: PathBuf },
    /// [`PreviewSettings::force_png_frames`] was set.
    Requested,
}

/// What [`PreviewWriter::finish`] produced; its `Display` is a message for the user.
#[derive(Debug, Clone, PartialEq)]
pub enum PreviewOutcome {
    Video {
        path: PathBuf,
        frames: u64,
    },
    PngFrames {
        dir: PathBuf,
        frames: u64,
        fps: f64,
        audio: Option<PathBuf>,
        reason: FallbackReason,
    },
}

impl fmt::Display for PreviewOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Video { path, frames } => {
                write!(
                    f,
                    "wrote preview video {} ({frames} frames)",
                    path.display()
                )
            }
            Self::PngFrames {
                dir,
                frames,
                fps,
                audio,
                reason,
            } => {
                match reason {
                    FallbackReason::FfmpegNotFound { program } => write!(
                        f,
                        "ffmpeg not found (looked for {:?}): wrote {frames} PNG frames to {} \
                         instead, at {fps} fps; install ffmpeg (Debian/Ubuntu: \
                         apt-get install ffmpeg) for an mp4 preview",
                        program.display().to_string(),
                        dir.display()
                    )?,
                    FallbackReason::Requested => write!(
                        f,
                        "wrote {frames} PNG frames to {} at {fps} fps",
                        dir.display()
                    )?,
                }
                if let Some(audio) = audio {
                    write!(f, "; the soundtrack is {}", audio.display())?;
                }
                Ok(())
            }
        }
    }
}

/// Streams frames into a preview video (or PNG frames). Dropping it without
/// [`PreviewWriter::finish`] stops ffmpeg and removes the partial output.
pub struct PreviewWriter {
    output: PathBuf,
    width: u32,
    height: u32,
    frames: u64,
    sink: Option<Sink>,
}

enum Sink {
    Ffmpeg {
        child: Child,
        pipe: Option<FramePipe>,
        stderr: StderrTail,
        temp: PathBuf,
    },
    Png {
        temp_dir: PathBuf,
        final_dir: PathBuf,
        fps: f64,
        audio: Option<PathBuf>,
        reason: FallbackReason,
    },
}

/// Containers the preview may be written in (chosen by the output's extension).
const CONTAINERS: [&str; 4] = ["mp4", "m4v", "mov", "mkv"];
/// How much of the end of ffmpeg's stderr is kept (see [`StderrTail`]).
const STDERR_KEEP: usize = 16 * 1024;

impl PreviewWriter {
    /// Starts a preview of `width` x `height` frames at `output` (`.mp4`, `.m4v`,
    /// `.mov` or `.mkv`). Odd sizes are padded by one pixel for yuv420p.
    pub fn create(
        output: impl AsRef<Path>,
        width: u32,
        height: u32,
        settings: &PreviewSettings,
    ) -> Result<Self> {
        let output = output.as_ref().to_path_buf();
        crate::image::check_size(width, height)?;
        if !(settings.fps.is_finite() && settings.fps > 0.0 && settings.fps <= 1000.0) {
            return Err(RenderError::invalid(format!(
                "{}: frame rate {} is outside (0, 1000]",
                output.display(),
                settings.fps
            )));
        }
        let extension = output
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        if !CONTAINERS.contains(&extension.as_str()) {
            return Err(RenderError::invalid(format!(
                "{}: preview video must end in one of .{}",
                output.display(),
                CONTAINERS.join(", .")
            )));
        }
        let parent = match output.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if !parent.is_dir() {
            return Err(RenderError::io(
                &output,
                std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    format!("output folder {} does not exist", parent.display()),
                ),
            ));
        }
        if let Some(audio) = &settings.audio {
            std::fs::metadata(audio).map_err(|e| RenderError::io(audio, e))?;
        }
        let sink = if settings.force_png_frames {
            png_sink(&output, settings, FallbackReason::Requested)?
        } else {
            match spawn_ffmpeg(&output, width, height, settings)? {
                Some(sink) => sink,
                None => png_sink(
                    &output,
                    settings,
                    FallbackReason::FfmpegNotFound {
                        program: settings.ffmpeg.clone(),
                    },
                )?,
            }
        };
        Ok(Self {
            output,
            width,
            height,
            frames: 0,
            sink: Some(sink),
        })
    }

    /// Whether frames are going to PNG files rather than ffmpeg.
    pub fn is_png_fallback(&self) -> bool {
        matches!(self.sink, Some(Sink::Png { .. }))
    }

    pub fn frames_written(&self) -> u64 {
        self.frames
    }

    /// Appends one frame; it must have the size given to [`PreviewWriter::create`]. Taken
    /// by value: its bytes go to ffmpeg's pipe thread as they are, without a copy.
    pub fn push_frame(&mut self, frame: RgbaImage) -> Result<()> {
        if frame.width() != self.width || frame.height() != self.height {
            return Err(RenderError::invalid(format!(
                "{}: frame {} is {}x{}, the preview is {}x{}",
                self.output.display(),
                self.frames,
                frame.width(),
                frame.height(),
                self.width,
                self.height
            )));
        }
        let pipe_broke = match self.sink.as_mut() {
            None => {
                return Err(RenderError::invalid(format!(
                    "{}: preview writer already failed or finished",
                    self.output.display()
                )));
            }
            Some(Sink::Ffmpeg { pipe, .. }) => pipe
                .as_mut()
                .is_none_or(|pipe| !pipe.send(frame.into_bytes())),
            Some(Sink::Png { temp_dir, .. }) => {
                let path = temp_dir.join(frame_name(self.frames));
                if let Err(e) = frame.save_png(&path) {
                    if let Some(sink) = self.sink.take() {
                        discard(sink);
                    }
                    return Err(e);
                }
                false
            }
        };
        if pipe_broke {
            // ffmpeg has exited; its stderr says why.
            if let Some(Sink::Ffmpeg {
                child,
                pipe,
                stderr,
                temp,
            }) = self.sink.take()
            {
                let (status, message) = reap(child, pipe, stderr);
                let _ = std::fs::remove_file(&temp);
                return Err(RenderError::Ffmpeg {
                    path: self.output.clone(),
                    status,
                    stderr: message,
                });
            }
        }
        self.frames += 1;
        Ok(())
    }

    /// Closes the stream, waits for ffmpeg and moves the file (or the frames folder) into
    /// place.
    pub fn finish(mut self) -> Result<PreviewOutcome> {
        let sink = self.sink.take().ok_or_else(|| {
            RenderError::invalid(format!(
                "{}: preview writer already failed",
                self.output.display()
            ))
        })?;
        if self.frames == 0 {
            discard(sink);
            return Err(RenderError::invalid(format!(
                "{}: no frames were given to the preview",
                self.output.display()
            )));
        }
        match sink {
            Sink::Ffmpeg {
                child,
                pipe,
                stderr,
                temp,
            } => {
                let (status, message) = reap(child, pipe, stderr);
                if status != "exit status: 0" || !temp.is_file() {
                    let _ = std::fs::remove_file(&temp);
                    return Err(RenderError::Ffmpeg {
                        path: self.output.clone(),
                        status,
                        stderr: message,
                    });
                }
                std::fs::rename(&temp, &self.output).map_err(|e| {
                    let _ = std::fs::remove_file(&temp);
                    RenderError::io(&self.output, e)
                })?;
                Ok(PreviewOutcome::Video {
                    path: self.output.clone(),
                    frames: self.frames,
                })
            }
            Sink::Png {
                temp_dir,
                final_dir,
                fps,
                audio,
                reason,
            } => {
                if let Err(e) = replace_frames_dir(&temp_dir, &final_dir) {
                    let _ = std::fs::remove_dir_all(&temp_dir);
                    return Err(e);
                }
                Ok(PreviewOutcome::PngFrames {
                    dir: final_dir,
                    frames: self.frames,
                    fps,
                    audio,
                    reason,
                })
            }
        }
    }
}

impl Drop for PreviewWriter {
    fn drop(&mut self) {
        if let Some(sink) = self.sink.take() {
            discard(sink);
        }
    }
}

/// Renders each frame's vertices with `renderer` and streams them into a preview at
/// `output` (one frame in memory at a time, whatever the length).
pub fn write_preview<I, V>(
    renderer: &Renderer,
    frames: I,
    output: impl AsRef<Path>,
    settings: &PreviewSettings,
) -> Result<PreviewOutcome>
where
    I: IntoIterator<Item = V>,
    V: AsRef<[[f32; 3]]>,
{
    let options = renderer.options();
    let mut writer = PreviewWriter::create(output, options.width, options.height, settings)?;
    for vertices in frames {
        writer.push_frame(renderer.render(vertices.as_ref())?)?;
    }
    writer.finish()
}

/// `true` when `program -version` runs and succeeds.
pub fn ffmpeg_available(program: &Path) -> bool {
    Command::new(program)
        .arg("-version")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The folder PNG frames go to for `output`: `clip.mp4` -> `clip_frames`.
pub fn frames_dir_for(output: &Path) -> PathBuf {
    let stem = output
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "preview".to_string());
    output.with_file_name(format!("{stem}_frames"))
}

fn frame_name(index: u64) -> String {
    format!("frame_{index:06}.png")
}

fn is_frame_name(name: &str) -> bool {
    name.strip_prefix("frame_")
        .and_then(|rest| rest.strip_suffix(".png"))
        .is_some_and(|digits| !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()))
}

/// Spawns ffmpeg; `Ok(None)` when the program does not exist.
fn spawn_ffmpeg(
    output: &Path,
    width: u32,
    height: u32,
    settings: &PreviewSettings,
) -> Result<Option<Sink>> {
    let temp = temp_path_for(output);
    let mut command = Command::new(&settings.ffmpeg);
    command.args(["-hide_banner", "-nostats", "-loglevel", "error", "-y"]);
    command.args(["-f", "rawvideo", "-pix_fmt", "rgba"]);
    command.args(["-s", &format!("{width}x{height}")]);
    command.args(["-r", &format!("{}", settings.fps), "-i", "-"]);
    if let Some(audio) = &settings.audio {
        command.arg("-i").arg(audio);
    }
    command.args(["-map", "0:v:0"]);
    // yuv420p needs even sides; pad odd ones by a pixel rather than refuse.
    command.args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"]);
    command.args(["-c:v", "libx264", "-preset", "veryfast"]);
    command.args([
        "-crf",
        &settings.crf.min(51).to_string(),
        "-pix_fmt",
        "yuv420p",
    ]);
    if settings.audio.is_some() {
        // Pad the audio with silence and stop at the end of the video, so the video
        // keeps every frame whether the speech is shorter or longer.
        command.args([
            "-map",
            "1:a:0",
            "-c:a",
            "aac",
            "-b:a",
            "128k",
            "-af",
            "apad",
            "-shortest",
        ]);
    }
    command.args(["-movflags", "+faststart"]);
    command.arg(&temp);
    command
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut child = match command.spawn() {
        Ok(child) => child,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(RenderError::io(&settings.ffmpeg, e)),
    };
    let pipe = match child.stdin.take().map(FramePipe::new).transpose() {
        Ok(pipe) => pipe,
        Err(e) => {
            let _ = child.kill();
            let _ = child.wait();
            return Err(RenderError::io(output, e));
        }
    };
    let stderr = StderrTail::drain(child.stderr.take(), STDERR_KEEP);
    Ok(Some(Sink::Ffmpeg {
        child,
        pipe,
        stderr,
        temp,
    }))
}

fn png_sink(output: &Path, settings: &PreviewSettings, reason: FallbackReason) -> Result<Sink> {
    let final_dir = frames_dir_for(output);
    let temp_dir = temp_path_for(&final_dir);
    std::fs::create_dir(&temp_dir).map_err(|e| RenderError::io(&temp_dir, e))?;
    Ok(Sink::Png {
        temp_dir,
        final_dir,
        fps: settings.fps,
        audio: settings.audio.clone(),
        reason,
    })
}

/// Frames queued for ffmpeg beyond the one being written (1 MiB each at 512 px).
const PIPE_QUEUE: usize = 2;

/// ffmpeg's stdin, fed by a thread of its own: the caller draws the next frame while one
/// goes down the pipe (1 MiB through a 64 KiB pipe, as fast as ffmpeg reads it; written
/// by the drawing thread, it held the renderer's workers idle).
struct FramePipe {
    frames: SyncSender<Vec<u8>>,
    thread: JoinHandle<()>,
}

impl FramePipe {
    fn new(mut stdin: ChildStdin) -> std::io::Result<Self> {
        let (frames, queue) = sync_channel::<Vec<u8>>(PIPE_QUEUE);
        let thread = std::thread::Builder::new()
            .name("hava-ffmpeg-pipe".into())
            .spawn(move || {
                for bytes in queue {
                    // A failed write means ffmpeg exited: stop, so the next send fails and
                    // the caller reads ffmpeg's status and stderr.
                    if stdin.write_all(&bytes).is_err() {
                        return;
                    }
                }
            })?;
        Ok(Self { frames, thread })
    }

    /// Queues one frame's bytes; `false` once the pipe has broken.
    fn send(&mut self, bytes: Vec<u8>) -> bool {
        self.frames.send(bytes).is_ok()
    }

    /// Waits until the queued frames are written, then closes ffmpeg's stdin (its end of
    /// input). With ffmpeg killed first, the writes fail at once.
    fn close(self) {
        drop(self.frames);
        let _ = self.thread.join();
    }
}

/// Closes ffmpeg's stdin, waits for it, and returns its exit status and stderr as one
/// line (the last few lines it printed, joined).
fn reap(mut child: Child, pipe: Option<FramePipe>, stderr: StderrTail) -> (String, String) {
    if let Some(pipe) = pipe {
        pipe.close();
    }
    let status = match child.wait() {
        Ok(s) => s.to_string(),
        Err(e) => format!("could not wait for ffmpeg: {e}"),
    };
    let message = stderr.last_lines(6);
    let message = if message.is_empty() {
        "ffmpeg printed nothing".to_string()
    } else {
        message
    };
    (status, message)
}

/// Abandons a sink: stops ffmpeg and removes partial output.
fn discard(sink: Sink) {
    match sink {
        Sink::Ffmpeg {
            mut child,
            pipe,
            stderr: _,
            temp,
        } => {
            let _ = child.kill();
            let _ = child.wait();
            if let Some(pipe) = pipe {
                pipe.close();
            }
            let _ = std::fs::remove_file(&temp);
        }
        Sink::Png { temp_dir, .. } => {
            let _ = std::fs::remove_dir_all(&temp_dir);
        }
    }
}

/// Moves the finished frames folder into place. An existing folder is replaced only if it
/// holds nothing but frame PNGs (an earlier preview's); anything else is left alone.
fn replace_frames_dir(temp_dir: &Path, final_dir: &Path) -> Result<()> {
    if final_dir.exists() {
        let entries = std::fs::read_dir(final_dir).map_err(|e| RenderError::io(final_dir, e))?;
        for entry in entries {
            let entry = entry.map_err(|e| RenderError::io(final_dir, e))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if !is_frame_name(&name) || !entry.path().is_file() {
                return Err(RenderError::io(
                    final_dir,
                    std::io::Error::new(
                        std::io::ErrorKind::AlreadyExists,
                        format!(
                            "folder exists and holds {name:?}, which is not a preview frame; \
                             not replacing it"
                        ),
                    ),
                ));
            }
        }
        std::fs::remove_dir_all(final_dir).map_err(|e| RenderError::io(final_dir, e))?;
    }
    std::fs::rename(temp_dir, final_dir).map_err(|e| RenderError::io(final_dir, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_names_are_recognised() {
        assert!(is_frame_name(&frame_name(0)));
        assert!(is_frame_name(&frame_name(123_456)));
        assert!(!is_frame_name("frame_.png"));
        assert!(!is_frame_name("frame_12.jpg"));
        assert!(!is_frame_name("notes.txt"));
    }

    #[test]
    fn frames_dir_sits_beside_the_video() {
        assert_eq!(
            frames_dir_for(Path::new("out/clip.mp4")),
            PathBuf::from("out/clip_frames")
        );
    }
}
