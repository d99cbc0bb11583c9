//! Real speech must visibly drive the default face (issue: "Real speech must visibly drive
//! the face"). For every recording in ../shared/assets/speech, the default model (the
//! committed assets/models/default.safetensors, both stages) animates the default face and
//! the output is measured:
//!
//! - lip opening (inner-lip midline gap, vertices 13/14, minus the template's) against the
//!   smoothed speech envelope: Pearson correlation;
//! - the lip opening in silent spans (>= 150 ms below 6% of the envelope's 95th percentile)
//!   relative to the mean opening while speaking;
//! - articulation while speaking: the mouth width's range (p95 - p5 of the outer corners'
//!   distance, vertices 61/291: rounding and spreading) and the share of frames whose lips
//!   are closed (the signed vertical inner-lip gap below 1 mm: bilabials, labiodentals);
//! - jitter: the 95th percentile of per-frame vertex acceleration |x[t+1] - 2 x[t] + x[t-1]|;
//! - head motion: the spread of the rotation-vector magnitude (the head moves), its largest
//!   value and the 95th percentile of the frame-to-frame rotation change (smooth, plausible
//!   range).
//!
//! The figures are printed for every file. A still face, a face that follows noise, or one
//! frozen open fails these; bounds leave room for the differences between voices.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use hava_animate::{AnimateOptions, Format, run};
use hava_mesh::Mesh;

const UPPER_LIP: usize = 13;
const LOWER_LIP: usize = 14;
const LEFT_CORNER: usize = 291;
const RIGHT_CORNER: usize = 61;
const FPS: f64 = 60.0;

fn shared_speech_dir() -> PathBuf {
    hava_testkit::repo().join("../shared/assets/speech")
}

fn default_model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/default.safetensors")
}

/// Mean-square energy of the 16 kHz speech per output frame, smoothed over ~100 ms
/// (a moving average of 7 frames), as an RMS envelope.
fn speech_envelope(samples: &[f32], frames: usize) -> Vec<f64> {
    let per_frame = 16_000.0 / FPS;
    let energy: Vec<f64> = (0..frames)
        .map(|i| {
            let centre = (i as f64 + 0.5) * per_frame;
            let lo = (centre - per_frame).max(0.0) as usize;
            let hi = ((centre + per_frame) as usize).min(samples.len());
            if hi <= lo {
                return 0.0;
            }
            samples[lo..hi]
                .iter()
                .map(|&s| f64::from(s) * f64::from(s))
                .sum::<f64>()
                / (hi - lo) as f64
        })
        .collect();
    let half = 3usize;
    (0..frames)
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(frames);
            (energy[lo..hi].iter().sum::<f64>() / (hi - lo) as f64).sqrt()
        })
        .collect()
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let ma = a.iter().sum::<f64>() / n;
    let mb = b.iter().sum::<f64>() / n;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

fn percentile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * q).round() as usize]
}

/// Frames inside silent spans at least `min_frames` long.
fn silent_frames(envelope: &[f64], threshold: f64, min_frames: usize) -> Vec<bool> {
    let mut silent = vec![false; envelope.len()];
    let mut start = None;
    for i in 0..=envelope.len() {
        let quiet = i < envelope.len() && envelope[i] < threshold;
        match (quiet, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                if i - s >= min_frames {
                    silent[s..i].iter_mut().for_each(|f| *f = true);
                }
                start = None;
            }
            _ => {}
        }
    }
    silent
}

struct Figures {
    correlation: f64,
    pause_ratio: f64,
    pause_frames: usize,
    speech_opening_mm: f64,
    width_range_mm: f64,
    closed_share: f64,
    accel_p95_mm: f64,
    max_rotation_deg: f64,
    rotation_std_deg: f64,
    rotation_step_p95_deg: f64,
}

fn measure(speech: &Path, out: &Path, template: &Mesh) -> Figures {
    let mut options = AnimateOptions::new(speech);
    options.template = Some(default_face());
    options.out = out.to_path_buf();
    options.formats = Format::parse_list("npy").unwrap();
    let report = run(&options, &()).unwrap_or_else(|e| panic!("{}: {e}", speech.display()));
    assert_eq!(report.fps, FPS);
    let n = template.num_vertices();
    let (shape, face) = read_npy(&out.join("face_motion.npy"));
    assert_eq!(&shape[1..], &[n, 3]);
    let frames = shape[0];
    let (pose_shape, pose) = read_npy(&out.join("pose.npy"));
    assert_eq!(pose_shape, vec![frames, 3]);
    assert!(face.iter().chain(&pose).all(|v| v.is_finite()));

    let gap = |p: &[f32]| -> f64 {
        let (u, l) = (
            &p[3 * UPPER_LIP..3 * UPPER_LIP + 3],
            &p[3 * LOWER_LIP..3 * LOWER_LIP + 3],
        );
        let d: f32 = (0..3).map(|k| (u[k] - l[k]).powi(2)).sum();
        f64::from(d.sqrt()) * 1000.0
    };
    let rest: Vec<f32> = template.vertices.iter().flatten().copied().collect();
    let rest_gap = gap(&rest);
    let opening: Vec<f64> = face
        .chunks_exact(n * 3)
        .map(|f| gap(f) - rest_gap)
        .collect();

    let audio = hava_audio::load_mono(speech, Some(16_000)).unwrap();
    let envelope = speech_envelope(&audio.samples, frames);
    let correlation = pearson(&opening, &envelope);

    let loud = percentile(&mut envelope.clone(), 0.95);
    let silent = silent_frames(&envelope, 0.06 * loud, (0.15 * FPS) as usize);
    let mean_where = |want: bool| {
        let sel: Vec<f64> = opening
            .iter()
            .zip(&silent)
            .filter(|(_, s)| **s == want)
            .map(|(o, _)| o.max(0.0))
            .collect();
        (sel.iter().sum::<f64>() / sel.len().max(1) as f64, sel.len())
    };
    let (speech_opening_mm, _) = mean_where(false);
    let speaking: Vec<&[f32]> = face
        .chunks_exact(n * 3)
        .zip(&silent)
        .filter(|(_, s)| !**s)
        .map(|(f, _)| f)
        .collect();
    let at = |p: &[f32], v: usize| [p[3 * v], p[3 * v + 1], p[3 * v + 2]].map(f64::from);
    let mut widths: Vec<f64> = speaking
        .iter()
        .map(|p| {
            let (l, r) = (at(p, LEFT_CORNER), at(p, RIGHT_CORNER));
            (0..3).map(|k| (l[k] - r[k]).powi(2)).sum::<f64>().sqrt() * 1000.0
        })
        .collect();
    let width_range_mm = percentile(&mut widths, 0.95) - percentile(&mut widths, 0.05);
    let closed = speaking
        .iter()
        .filter(|p| (at(p, UPPER_LIP)[1] - at(p, LOWER_LIP)[1]) * 1000.0 < 1.0)
        .count();
    let closed_share = closed as f64 / speaking.len().max(1) as f64;
    let (pause_opening_mm, pause_frames) = mean_where(true);

    let mut accel = Vec::with_capacity(frames.saturating_sub(2) * n);
    for t in 1..frames.saturating_sub(1) {
        for v in 0..n {
            let at = |f: usize, k: usize| f64::from(face[(f * n + v) * 3 + k]);
            let a: f64 = (0..3)
                .map(|k| (at(t + 1, k) - 2.0 * at(t, k) + at(t - 1, k)).powi(2))
                .sum();
            accel.push(a.sqrt() * 1000.0);
        }
    }
    let accel_p95_mm = percentile(&mut accel, 0.95);

    let norms: Vec<f64> = pose
        .chunks_exact(3)
        .map(|r| r.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>().sqrt())
        .collect();
    let mean_rot = [0, 1, 2]
        .map(|k| pose.chunks_exact(3).map(|r| f64::from(r[k])).sum::<f64>() / frames as f64);
    let rotation_std = (pose
        .chunks_exact(3)
        .map(|r| {
            (0..3)
                .map(|k| (f64::from(r[k]) - mean_rot[k]).powi(2))
                .sum::<f64>()
        })
        .sum::<f64>()
        / frames as f64)
        .sqrt();
    let mut steps: Vec<f64> = pose
        .chunks_exact(3)
        .zip(pose.chunks_exact(3).skip(1))
        .map(|(a, b)| {
            (0..3)
                .map(|k| f64::from(b[k] - a[k]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    Figures {
        correlation,
        pause_ratio: pause_opening_mm / speech_opening_mm.max(1e-9),
        pause_frames,
        speech_opening_mm,
        width_range_mm,
        closed_share,
        accel_p95_mm,
        max_rotation_deg: norms.iter().copied().fold(0.0, f64::max).to_degrees(),
        rotation_std_deg: rotation_std.to_degrees(),
        rotation_step_p95_deg: percentile(&mut steps, 0.95).to_degrees(),
    }
}

#[test]
fn real_speech_drives_the_default_face() {
    let dir = shared_speech_dir();
    if !dir.is_dir() {
        hava_testkit::skip_optional(&format!(
            "{} is absent (real speech recordings)",
            dir.display()
        ));
        return;
    }
    if !default_model().is_file() {
        hava_testkit::skip(&format!("{} is absent", default_model().display()));
        return;
    }
    if !hava_features::setup::whisper_base_installed() {
        hava_testkit::skip("Whisper base weights not installed: run `hava setup`");
        return;
    }
    let template = Mesh::load(default_face()).unwrap();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "wav"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no wav files in {}", dir.display());
    let tmp = tempfile::tempdir().unwrap();
    eprintln!(
        "{:<28} {:>6} {:>8} {:>8} {:>7} {:>9} {:>7} {:>9} {:>8} {:>8} {:>9}",
        "file",
        "corr",
        "open mm",
        "width mm",
        "closed",
        "pause/sp",
        "pauses",
        "acc95 mm",
        "max deg",
        "std deg",
        "step95 °"
    );
    let mut failures = Vec::new();
    for file in &files {
        let name = file.file_name().unwrap().to_string_lossy().into_owned();
        let f = measure(file, &tmp.path().join(&name), &template);
        eprintln!(
            "{name:<28} {:>6.3} {:>8.2} {:>8.2} {:>7.3} {:>9.3} {:>7} {:>9.4} {:>8.2} {:>8.2} {:>9.3}",
            f.correlation,
            f.speech_opening_mm,
            f.width_range_mm,
            f.closed_share,
            f.pause_ratio,
            f.pause_frames,
            f.accel_p95_mm,
            f.max_rotation_deg,
            f.rotation_std_deg,
            f.rotation_step_p95_deg
        );
        let mut check = |ok: bool, what: String| {
            if !ok {
                failures.push(format!("{name}: {what}"));
            }
        };
        // Positive, not high: lips that articulate close on the consonants inside loud
        // speech, so the opening follows the phonemes rather than the loudness (a jaw-only
        // model reaches 0.40-0.62, the articulating ones 0.10-0.46).
        check(
            f.correlation >= 0.05,
            format!(
                "lip opening vs envelope correlation {:.3} < 0.05",
                f.correlation
            ),
        );
        // The shipped default opens 1.41-2.22 mm (the rig corpus's model 1.7-3.1; a
        // jaw-only model 1.1-1.6) and its width ranges over 10.0-13.0 mm (the rig corpus's
        // 7.9-10.2; a jaw-only model 0.05) (README "The default model").
        check(
            f.speech_opening_mm >= 1.3,
            format!(
                "mean lip opening while speaking {:.2} mm < 1.3 mm",
                f.speech_opening_mm
            ),
        );
        check(
            f.width_range_mm >= 9.0,
            format!(
                "mouth width range while speaking {:.2} mm < 9 mm (too little rounding or spreading)",
                f.width_range_mm
            ),
        );
        check(
            (0.05..=0.5).contains(&f.closed_share),
            format!(
                "lips closed in {:.0}% of speaking frames (expected 5-50%)",
                100.0 * f.closed_share
            ),
        );
        // Only judged where the recording has pauses to judge. The TED recording's pauses
        // hold breaths and room noise: the shipped default opens 28% there, the other
        // recordings 14-27%.
        if f.pause_frames >= 10 {
            check(
                f.pause_ratio <= 0.6,
                format!(
                    "lips in pauses open {:.0}% of the speaking mean (> 60%)",
                    100.0 * f.pause_ratio
                ),
            );
        }
        // ICT's jaw moves the whole lower face: 0.41-0.54 mm/frame² (the rig's 0.29-0.45).
        check(
            f.accel_p95_mm <= 0.6,
            format!(
                "p95 vertex acceleration {:.3} mm/frame² > 0.6",
                f.accel_p95_mm
            ),
        );
        check(
            f.rotation_std_deg >= 0.1,
            format!(
                "the head barely moves: rotation spread {:.3}° < 0.1°",
                f.rotation_std_deg
            ),
        );
        check(
            f.max_rotation_deg <= 25.0,
            format!("head rotation reaches {:.1}° (> 25°)", f.max_rotation_deg),
        );
        check(
            f.rotation_step_p95_deg <= 0.5,
            format!(
                "head jitters: p95 frame-to-frame rotation {:.3}° > 0.5°",
                f.rotation_step_p95_deg
            ),
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
