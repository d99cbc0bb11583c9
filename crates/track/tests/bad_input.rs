//! Bad input gets one clear error naming the file: a missing file, a file that is not a
//! video, audio without a video stream, a still image, a truncated video, a corrupt video
//! whose decoder complains at length; a video without a face is an error too, never a file
//! of invented faces. The videos are made with
//! ffmpeg's test sources here, so the test needs only ffmpeg.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::mpsc;
use std::time::Duration;

use hava_track::{FaceModels, output};

fn models() -> FaceModels {
    FaceModels::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/mediapipe")).unwrap()
}

fn ffmpeg_available() -> bool {
    let ok = Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        hava_testkit::skip("ffmpeg is not installed");
    }
    ok
}

fn ffmpeg(args: &[&str], out: &Path) {
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-y"])
        .args(args)
        .arg(out)
        .status()
        .unwrap();
    assert!(status.success());
}

fn track_error(video: &Path) -> String {
    let models = models();
    match output::track_file(&models, video) {
        Ok((track, overlay)) => {
            let dir = tempfile::tempdir().unwrap();
            match output::write(&track, &dir.path().join("out"), &overlay) {
                Ok(()) => panic!("{}: tracked without an error", video.display()),
                Err(e) => e.to_string(),
            }
        }
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_videos_get_one_clear_error_naming_the_file() {
    if !ffmpeg_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| -> PathBuf { dir.path().join(name) };

    let missing = p("missing.mp4");
    let e = track_error(&missing);
    assert!(
        e.contains("missing.mp4") && e.contains("no such file"),
        "{e}"
    );

    std::fs::write(p("text.mp4"), b"this is not a video").unwrap();
    let e = track_error(&p("text.mp4"));
    assert!(
        e.contains("text.mp4") && e.contains("not a readable video"),
        "{e}"
    );

    ffmpeg(
        &["-f", "lavfi", "-i", "sine=frequency=440:duration=0.5"],
        &p("tone.wav"),
    );
    let e = track_error(&p("tone.wav"));
    assert!(
        e.contains("tone.wav") && e.contains("no video stream"),
        "{e}"
    );

    ffmpeg(
        &[
            "-f",
            "lavfi",
            "-i",
            "testsrc=size=64x64:rate=1",
            "-frames:v",
            "1",
        ],
        &p("still.png"),
    );
    let e = track_error(&p("still.png"));
    assert!(e.contains("still.png") && e.contains("still image"), "{e}");

    // No face anywhere: a test pattern.
    ffmpeg(
        &[
            "-f",
            "lavfi",
            "-i",
            "testsrc=size=320x240:rate=10",
            "-t",
            "1",
            "-pix_fmt",
            "yuv420p",
        ],
        &p("pattern.mp4"),
    );
    let e = track_error(&p("pattern.mp4"));
    assert!(e.contains("pattern.mp4") && e.contains("no face"), "{e}");

    // Truncated: the first half of a file whose index sits at the end.
    let bytes = std::fs::read(p("pattern.mp4")).unwrap();
    std::fs::write(p("truncated.mp4"), &bytes[..bytes.len() / 2]).unwrap();
    let e = track_error(&p("truncated.mp4"));
    assert!(e.contains("truncated.mp4"), "{e}");
}

/// ffmpeg prints a line for every damaged macroblock of a corrupt file: over half a minute
/// of damaged video that is more than a pipe holds (64 KiB). Left unread, ffmpeg blocks on
/// its stderr while hava waits for frames: `hava track` hung, using no CPU.
#[test]
fn a_corrupt_video_with_a_long_decoder_log_ends_in_an_error() {
    if !ffmpeg_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let clean = dir.path().join("clean.mp4");
    ffmpeg(
        &[
            "-f",
            "lavfi",
            "-i",
            "testsrc2=size=320x240:rate=30",
            "-t",
            "30",
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
        ],
        &clean,
    );
    // Damage bytes inside the frames' data, away from the header and the index.
    let mut bytes = std::fs::read(&clean).unwrap();
    let mut rng = hava_rng::SplitMix64::seeded(3);
    let (start, end) = (bytes.len() / 10, bytes.len() - bytes.len() / 10);
    for _ in 0..20_000 {
        let at = start + rng.below((end - start) as u64) as usize;
        bytes[at] = rng.below(256) as u8;
    }
    let corrupt = dir.path().join("corrupt.mp4");
    std::fs::write(&corrupt, &bytes).unwrap();
    let log = Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-i"])
        .arg(&corrupt)
        .args(["-f", "null", "-"])
        .output()
        .unwrap();
    assert!(
        log.stderr.len() > 64 << 10,
        "the damage should make ffmpeg print more than a pipe holds, printed {} bytes",
        log.stderr.len()
    );

    let (send, receive) = mpsc::channel();
    let video = corrupt.clone();
    std::thread::spawn(move || send.send(track_error(&video)));
    let e = receive
        .recv_timeout(Duration::from_secs(300))
        .expect("tracking a corrupt video did not finish in 300 s");
    assert!(e.contains("corrupt.mp4"), "{e}");
}
