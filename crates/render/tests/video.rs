//! Preview video: the mp4 ffmpeg writes is checked with ffprobe (an independent reader);
//! the PNG-frames fallback, failures reported with ffmpeg's own message, bad input.

use std::path::{Path, PathBuf};
use std::process::Command;

use hava_mesh::Mesh;
use hava_render::video::{FallbackReason, ffmpeg_available};
use hava_render::{
    PreviewOutcome, PreviewSettings, PreviewWriter, RenderOptions, Renderer, RgbaImage,
    write_preview,
};

fn have_ffmpeg(test: &str) -> bool {
    let ok = ffmpeg_available(Path::new("ffmpeg")) && ffmpeg_available(Path::new("ffprobe"));
    if !ok {
        hava_testkit::skip(&format!(
            "{test}: ffmpeg/ffprobe not found on PATH (Debian: apt-get install ffmpeg)"
        ));
    }
    ok
}

/// A mono 16-bit PCM wav of a 440 Hz tone.
fn write_wav(path: &Path, seconds: f64, rate: u32) {
    let n = (seconds * f64::from(rate)) as u32;
    let pcm: Vec<i16> = (0..n)
        .map(|i| {
            let t = f64::from(i) / f64::from(rate);
            (0.3 * (2.0 * std::f64::consts::PI * 440.0 * t).sin() * 32767.0) as i16
        })
        .collect();
    hava_testkit::write_wav_i16(path, &pcm, rate);
}

fn frame(width: u32, height: u32, index: u32) -> RgbaImage {
    let mut image = RgbaImage::new(width, height, [20, 20, 30, 255]).unwrap();
    // A square moving right, so frames differ.
    image.fill_rect(i64::from(index * 2), 10, 12, 12, [240, 200, 40, 255]);
    image
}

fn ffprobe(path: &Path) -> serde_json::Value {
    let out = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-count_frames",
            "-show_streams",
            "-show_format",
            "-of",
            "json",
        ])
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "ffprobe failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn stream<'a>(probe: &'a serde_json::Value, kind: &str) -> Option<&'a serde_json::Value> {
    probe["streams"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["codec_type"] == kind)
}

fn encode(
    dir: &Path,
    name: &str,
    width: u32,
    height: u32,
    frames: u32,
    settings: &PreviewSettings,
) -> PreviewOutcome {
    let output = dir.join(name);
    let mut writer = PreviewWriter::create(&output, width, height, settings).unwrap();
    for i in 0..frames {
        writer.push_frame(frame(width, height, i)).unwrap();
    }
    writer.finish().unwrap()
}

#[test]
fn mp4_has_the_frames_size_rate_and_soundtrack() {
    if !have_ffmpeg("mp4_has_the_frames_size_rate_and_soundtrack") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("speech.wav");
    // Speech shorter than the video: the video must still keep every frame.
    write_wav(&wav, 0.5, 16_000);
    let settings = PreviewSettings::new(25.0).with_audio(&wav);
    let outcome = encode(dir.path(), "clip.mp4", 96, 64, 30, &settings);
    let path = dir.path().join("clip.mp4");
    assert_eq!(
        outcome,
        PreviewOutcome::Video {
            path: path.clone(),
            frames: 30
        }
    );
    let probe = ffprobe(&path);
    let video = stream(&probe, "video").expect("a video stream");
    assert_eq!(video["codec_name"], "h264");
    assert_eq!(video["width"], 96);
    assert_eq!(video["height"], 64);
    assert_eq!(video["pix_fmt"], "yuv420p");
    assert_eq!(video["r_frame_rate"], "25/1");
    assert_eq!(video["nb_read_frames"], "30");
    let audio = stream(&probe, "audio").expect("an audio stream");
    assert_eq!(audio["codec_name"], "aac");
    // No temporary files left beside the result.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
}

#[test]
fn longer_speech_is_cut_to_the_video_and_odd_sizes_are_padded() {
    if !have_ffmpeg("longer_speech_is_cut_to_the_video_and_odd_sizes_are_padded") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("speech.wav");
    write_wav(&wav, 3.0, 22_000);
    let settings = PreviewSettings::new(60.0).with_audio(&wav);
    encode(dir.path(), "odd.mp4", 65, 49, 36, &settings);
    let probe = ffprobe(&dir.path().join("odd.mp4"));
    let video = stream(&probe, "video").unwrap();
    assert_eq!(
        (video["width"].as_u64(), video["height"].as_u64()),
        (Some(66), Some(50))
    );
    assert_eq!(video["nb_read_frames"], "36");
    let duration: f64 = probe["format"]["duration"]
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        duration < 1.0,
        "the 3 s soundtrack was not cut to the 0.6 s video: {duration}"
    );
}

#[test]
fn forced_png_fallback_writes_numbered_frames() {
    let dir = tempfile::tempdir().unwrap();
    let settings = PreviewSettings {
        force_png_frames: true,
        ..PreviewSettings::new(30.0)
    };
    let outcome = encode(dir.path(), "clip.mp4", 40, 30, 5, &settings);
    let frames_dir = dir.path().join("clip_frames");
    let PreviewOutcome::PngFrames {
        dir: written,
        frames,
        reason,
        ..
    } = &outcome
    else {
        panic!("expected PNG frames, got {outcome:?}");
    };
    assert_eq!(
        (written, *frames, reason),
        (&frames_dir, 5, &FallbackReason::Requested)
    );
    let mut names: Vec<String> = std::fs::read_dir(&frames_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names.first().map(String::as_str), Some("frame_000000.png"));
    assert_eq!(names.len(), 5);
    for (i, name) in names.iter().enumerate() {
        let decoder = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(frames_dir.join(name)).unwrap(),
        ));
        let mut reader = decoder.read_info().unwrap();
        let mut buffer = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buffer).unwrap();
        assert_eq!((info.width, info.height), (40, 30));
        assert_eq!(
            &buffer[..info.buffer_size()],
            frame(40, 30, i as u32).as_bytes(),
            "{name}"
        );
    }
    assert!(!dir.path().join("clip.mp4").exists());
    // A rerun replaces the earlier frames (and only frames).
    encode(dir.path(), "clip.mp4", 40, 30, 3, &settings);
    assert_eq!(std::fs::read_dir(&frames_dir).unwrap().count(), 3);
    std::fs::write(frames_dir.join("notes.txt"), "mine").unwrap();
    let mut writer = PreviewWriter::create(dir.path().join("clip.mp4"), 40, 30, &settings).unwrap();
    writer.push_frame(frame(40, 30, 0)).unwrap();
    let message = writer.finish().unwrap_err().to_string();
    assert!(
        message.contains("notes.txt") && message.contains("clip_frames"),
        "{message}"
    );
    assert!(frames_dir.join("notes.txt").exists());
}

#[test]
fn missing_ffmpeg_falls_back_to_png_frames_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("speech.wav");
    write_wav(&wav, 0.2, 16_000);
    let program = PathBuf::from("/nonexistent/hava-test/ffmpeg");
    let settings = PreviewSettings {
        ffmpeg: program.clone(),
        ..PreviewSettings::new(25.0).with_audio(&wav)
    };
    let outcome = encode(dir.path(), "clip.mp4", 32, 32, 4, &settings);
    match &outcome {
        PreviewOutcome::PngFrames {
            frames,
            reason,
            audio,
            ..
        } => {
            assert_eq!(*frames, 4);
            assert_eq!(reason, &FallbackReason::FfmpegNotFound { program });
            assert_eq!(audio.as_deref(), Some(wav.as_path()));
        }
        other => panic!("expected the PNG fallback, got {other:?}"),
    }
    let message = outcome.to_string();
    assert!(
        message.contains("ffmpeg not found") && message.contains("clip_frames"),
        "{message}"
    );
    assert!(
        message.contains("apt-get install ffmpeg") && message.contains("speech.wav"),
        "{message}"
    );
}

#[test]
fn ffmpeg_failure_is_reported_with_its_own_message() {
    if !have_ffmpeg("ffmpeg_failure_is_reported_with_its_own_message") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let bogus = dir.path().join("speech.wav");
    std::fs::write(&bogus, b"this is not audio at all").unwrap();
    let output = dir.path().join("clip.mp4");
    let settings = PreviewSettings::new(25.0).with_audio(&bogus);
    let result = (|| {
        let mut writer = PreviewWriter::create(&output, 32, 32, &settings)?;
        for i in 0..200 {
            writer.push_frame(frame(32, 32, i % 10))?;
        }
        writer.finish()
    })();
    let message = result.unwrap_err().to_string();
    assert!(
        message.contains("clip.mp4") && message.contains("ffmpeg failed"),
        "{message}"
    );
    assert!(
        message.contains("speech.wav"),
        "ffmpeg's complaint is missing: {message}"
    );
    assert!(!output.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "temporary files left behind"
    );
}

#[test]
fn bad_settings_and_frames_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let png_only = PreviewSettings {
        force_png_frames: true,
        ..PreviewSettings::new(25.0)
    };
    assert!(PreviewWriter::create(dir.path().join("a.gif"), 32, 32, &png_only).is_err());
    assert!(PreviewWriter::create(dir.path().join("a.mp4"), 0, 32, &png_only).is_err());
    let bad_fps = PreviewSettings {
        fps: f64::NAN,
        ..png_only.clone()
    };
    assert!(PreviewWriter::create(dir.path().join("a.mp4"), 32, 32, &bad_fps).is_err());
    let missing_audio = png_only.clone().with_audio(dir.path().join("nope.wav"));
    let message = PreviewWriter::create(dir.path().join("a.mp4"), 32, 32, &missing_audio)
        .err()
        .unwrap()
        .to_string();
    assert!(message.contains("nope.wav"), "{message}");
    let message = PreviewWriter::create(dir.path().join("missing/a.mp4"), 32, 32, &png_only)
        .err()
        .unwrap()
        .to_string();
    assert!(message.contains("missing"), "{message}");
    let mut writer = PreviewWriter::create(dir.path().join("a.mp4"), 32, 32, &png_only).unwrap();
    assert!(writer.push_frame(frame(16, 32, 0)).is_err());
    assert!(
        writer.finish().is_err(),
        "finishing without frames must fail"
    );
    // Dropping an unfinished writer leaves nothing behind.
    let mut writer = PreviewWriter::create(dir.path().join("b.mp4"), 32, 32, &png_only).unwrap();
    writer.push_frame(frame(32, 32, 0)).unwrap();
    drop(writer);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn a_rendered_mesh_sequence_streams_into_a_preview() {
    let mesh = Mesh::new(
        vec![[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]],
        vec![[0, 1, 2]],
    )
    .unwrap();
    let renderer = Renderer::new(
        &mesh,
        RenderOptions {
            width: 48,
            height: 32,
            supersample: 1,
            ..RenderOptions::default()
        },
    )
    .unwrap();
    let frames = (0..6).map(|i| {
        let shift = 0.05 * i as f32;
        mesh.vertices
            .iter()
            .map(|p| [p[0] + shift, p[1], p[2]])
            .collect::<Vec<_>>()
    });
    let dir = tempfile::tempdir().unwrap();
    let ffmpeg = ffmpeg_available(Path::new("ffmpeg"));
    if !ffmpeg {
        eprintln!(
            "NOTE: ffmpeg not found; a_rendered_mesh_sequence_streams_into_a_preview tests the PNG path"
        );
    }
    let settings = PreviewSettings {
        force_png_frames: !ffmpeg,
        ..PreviewSettings::new(30.0)
    };
    let outcome = write_preview(&renderer, frames, dir.path().join("seq.mp4"), &settings).unwrap();
    match outcome {
        PreviewOutcome::Video { frames, .. } | PreviewOutcome::PngFrames { frames, .. } => {
            assert_eq!(frames, 6)
        }
    }
}
