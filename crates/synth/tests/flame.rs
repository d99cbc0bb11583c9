//! Behaviour of the synthetic corpus on the real FLAME template: the rig resolves from
//! FLAME_masks.pkl rules, the mouth closes on bilabials and opens on open vowels, pauses
//! rest, motion is a function of phonetic content rather than loudness, the written
//! dataset has the FaceFormer layout, and generation is reproducible.
//!
//! Needs /work/shared/assets/flame (skips loudly without) and, for everything that speaks,
//! espeak-ng (skips loudly without; install `espeak-ng`).

use std::path::{Path, PathBuf};

mod common;

use common::espeak_ok;
use hava_rng::SplitMix64;
use hava_synth::espeak::{self, Voice};
use hava_synth::motion::FaceControls;
use hava_synth::viseme::{PhonemeClass, Viseme};
use hava_synth::{Setup, SynthOptions, animate, generate};

fn assets() -> Option<PathBuf> {
    let dir = hava_testkit::shared_asset("flame");
    if dir.join("FLAME_sample.ply").exists() && dir.join("FLAME_masks.pkl").exists() {
        Some(dir)
    } else {
        hava_testkit::skip_optional(&format!("FLAME assets not found at {}", dir.display()));
        None
    }
}

fn rig_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("rigs/flame.toml")
}

fn setup() -> Option<Setup> {
    let dir = assets()?;
    Some(
        Setup::load(
            &dir.join("FLAME_sample.ply"),
            &rig_path(),
            Some(&dir.join("FLAME_masks.pkl")),
        )
        .expect("FLAME rig loads"),
    )
}

const MM: f64 = 0.001;

#[test]
fn flame_rig_moves_jaw_lips_lids_and_brows() {
    let Some(setup) = setup() else { return };
    let (rest, deformer) = setup.subject(0, 0, 0.0).unwrap();
    let n = rest.len();
    let mut out = vec![[0.0f32; 3]; n];
    let rest_gap = deformer.lip_gap(&rest);
    let pose = |v: Viseme, blink: f64, brow: f64, out: &mut Vec<[f32; 3]>| {
        deformer.deform(
            &rest,
            &FaceControls {
                viseme: v,
                blink,
                brow,
            },
            out,
        );
    };
    // Rest controls reproduce the template.
    pose(Viseme::default(), 0.0, 0.0, &mut out);
    assert_eq!(out, rest);
    // Full jaw opening parts the lips by about a centimetre.
    pose(
        Viseme {
            jaw: 1.0,
            ..Default::default()
        },
        0.0,
        0.0,
        &mut out,
    );
    let open = deformer.lip_gap(&out) - rest_gap;
    println!("full jaw opening: lip gap +{:.1} mm", open / MM);
    assert!(open > 6.0 * MM && open < 25.0 * MM, "{open}");
    assert!(out.iter().flatten().all(|c| c.is_finite()));
    // Closure with the jaw half open keeps the lips together.
    pose(
        Viseme {
            jaw: 0.5,
            close: 1.0,
            ..Default::default()
        },
        0.0,
        0.0,
        &mut out,
    );
    let closed = deformer.lip_gap(&out) - rest_gap;
    assert!(
        closed.abs() < 0.1 * open,
        "closed gap {closed} vs open {open}"
    );
    // Rounding protrudes the lips.
    pose(
        Viseme {
            round: 1.0,
            ..Default::default()
        },
        0.0,
        0.0,
        &mut out,
    );
    let lips = deformer.rig().group("upper_lip");
    let fwd = |frame: &[[f32; 3]]| lips.centroid(frame)[2];
    assert!(fwd(&out) - fwd(&rest) > 2.0 * MM);
    // A blink moves the upper lids down, brows go up.
    pose(Viseme::default(), 1.0, 1.0, &mut out);
    let lid = deformer.rig().group("left_upper_lid");
    let drop = lid.centroid(&rest)[1] - lid.centroid(&out)[1];
    println!("blink: upper lid centroid down {:.1} mm", drop / MM);
    assert!(drop > 1.0 * MM, "{drop}");
    let brows = deformer.rig().group("brows");
    assert!(brows.centroid(&out)[1] - brows.centroid(&rest)[1] > 1.0 * MM);
    // Jaw pivot behind and above the chin; lips above/below the mouth plane.
    let rig = deformer.rig();
    assert!(rig.point("jaw_pivot")[2] < rig.point("mouth")[2] - 0.05);
    assert!(lips.centroid(&rest)[1] > deformer.rig().group("lower_lip").centroid(&rest)[1]);
}

fn voice(name: &str, rate: u32) -> Voice {
    Voice {
        name: name.into(),
        rate_wpm: rate,
        pitch: 50,
        range: 60,
    }
}

const BILABIAL_RICH: [&str; 6] = [
    "Bob bought a big bag of purple plums at the busy market.",
    "Mum made me a bowl of warm barley soup.",
    "Maybe my brother will bring a bumblebee to the museum. Papa!",
    "The baby banged a bright blue bucket with a plastic spoon.",
    "Bamboo boats bobbed by the bay in the morning breeze.",
    "A mad boxer shot a quick, gloved jab to the jaw of his dizzy opponent.",
];

#[test]
fn mouth_closes_on_bilabials_opens_on_open_vowels_and_rests_in_pauses() {
    let Some(setup) = setup() else { return };
    if !espeak_ok() {
        return;
    }
    let (rest, deformer) = setup.subject(3, 1, 3.0).unwrap();
    let rest_gap = deformer.lip_gap(&rest);
    let (mut at_bilabial, mut at_open, mut in_pause) = (Vec::new(), Vec::new(), Vec::new());
    let mut max_opening = 0.0f64;
    for (k, text) in BILABIAL_RICH.iter().enumerate() {
        let u = espeak::synthesize(text, &voice(["en-us", "en-gb+m3"][k % 2], 160)).unwrap();
        let anim = animate(
            &u,
            &deformer,
            &rest,
            60.0,
            &mut SplitMix64::seeded(k as u64),
            None,
            0.0,
        )
        .unwrap();
        assert!(
            anim.vertices.iter().flatten().all(|c| c.is_finite()),
            "NaN in {text}"
        );
        let opening: Vec<f64> = (0..anim.frames())
            .map(|i| deformer.lip_gap(anim.frame(i)) - rest_gap)
            .collect();
        max_opening = opening.iter().copied().fold(max_opening, f64::max);
        for s in &anim.segments {
            let centre = ((0.5 * (s.start_s + s.end_s)) * 60.0).round() as usize;
            let Some(&o) = opening.get(centre) else {
                continue;
            };
            match s.class {
                PhonemeClass::Bilabial => at_bilabial.push(o),
                PhonemeClass::OpenVowel if s.end_s - s.start_s > 0.07 => at_open.push(o),
                PhonemeClass::Pause if s.end_s - s.start_s > 0.25 => in_pause.push(o),
                _ => {}
            }
        }
    }
    let worst_bilabial = at_bilabial.iter().copied().fold(f64::MIN, f64::max);
    let mean_open = at_open.iter().sum::<f64>() / at_open.len() as f64;
    let worst_pause = in_pause.iter().map(|x| x.abs()).fold(0.0, f64::max);
    println!(
        "lip opening (mm): max {:.2}; bilabial centres ({}) worst {:.2}; open vowels ({}) mean {:.2}; long pauses ({}) worst |{:.2}|",
        max_opening / MM,
        at_bilabial.len(),
        worst_bilabial / MM,
        at_open.len(),
        mean_open / MM,
        in_pause.len(),
        worst_pause / MM
    );
    assert!(at_bilabial.len() >= 20 && at_open.len() >= 5 && !in_pause.is_empty());
    assert!(
        worst_bilabial < 0.15 * max_opening,
        "lips not closed at a bilabial"
    );
    assert!(mean_open > 0.45 * max_opening, "open vowels not open");
    assert!(
        worst_pause < 0.05 * max_opening,
        "mouth not at rest in pauses"
    );
}

/// Least squares with a small ridge: returns weights `w` minimising |Xw - y|^2 + lambda |w|^2.
fn ridge(x: &[Vec<f64>], y: &[f64], lambda: f64) -> Vec<f64> {
    let d = x[0].len();
    let mut a = vec![vec![0.0; d + 1]; d];
    for (row, &t) in x.iter().zip(y) {
        for i in 0..d {
            for j in 0..d {
                a[i][j] += row[i] * row[j];
            }
            a[i][d] += row[i] * t;
        }
    }
    for (i, r) in a.iter_mut().enumerate() {
        r[i] += lambda;
    }
    // Gaussian elimination with partial pivoting.
    for c in 0..d {
        let p = (c..d)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        for r in 0..d {
            if r != c {
                let f = a[r][c] / a[c][c];
                let pivot_row = a[c].clone();
                for (x, p) in a[r][c..].iter_mut().zip(&pivot_row[c..]) {
                    *x -= f * p;
                }
            }
        }
    }
    (0..d).map(|i| a[i][d] / a[i][i]).collect()
}

fn rmse(x: &[Vec<f64>], y: &[f64], w: &[f64]) -> f64 {
    let se: f64 = x
        .iter()
        .zip(y)
        .map(|(r, t)| (r.iter().zip(w).map(|(a, b)| a * b).sum::<f64>() - t).powi(2))
        .sum();
    (se / y.len() as f64).sqrt()
}

/// A model that only follows loudness must do measurably worse than one that knows what is
/// said: fit both by least squares on a mini corpus, compare on held-out sentences.
#[test]
fn motion_follows_phonetic_content_not_loudness() {
    let Some(setup) = setup() else { return };
    if !espeak_ok() {
        return;
    }
    let (rest, deformer) = setup.subject(0, 0, 0.0).unwrap();
    let sentences = hava_synth::corpus::builtin("en").unwrap();
    let lags: Vec<isize> = (-8..=8).step_by(2).collect();
    let class_lags: [isize; 5] = [-6, -3, 0, 3, 6];
    let nc = PhonemeClass::ALL.len();
    // (loudness features, phonetic features, lip opening, rounding) per frame; train/test.
    type Frames = (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<f64>, Vec<f64>);
    let mut data: [Frames; 2] = Default::default();
    for (k, text) in sentences.iter().step_by(9).take(36).enumerate() {
        let u = espeak::synthesize(
            text,
            &voice(
                ["en-us", "en-gb+f3", "en-us+m7"][k % 3],
                150 + (k as u32 % 5) * 10,
            ),
        )
        .unwrap();
        let anim = animate(
            &u,
            &deformer,
            &rest,
            60.0,
            &mut SplitMix64::seeded(k as u64),
            None,
            0.0,
        )
        .unwrap();
        let classes = hava_synth::viseme::frame_classes(&anim.segments, 60.0, anim.frames());
        let t = anim.frames() as isize;
        let part = &mut data[usize::from(k % 4 == 3)];
        for i in 0..t {
            let at = |l: isize| (i + l).clamp(0, t - 1) as usize;
            let mut loud = vec![1.0];
            for &l in &lags {
                let e = (anim.energy_db[at(l)] + 80.0) / 80.0;
                loud.extend([e, e * e]);
            }
            let mut phon = vec![1.0];
            for &l in &class_lags {
                let mut onehot = vec![0.0; nc];
                onehot[classes[at(l)].index()] = 1.0;
                phon.extend(onehot);
            }
            let v = anim.visemes[i as usize];
            part.0.push(loud);
            part.1.push(phon);
            part.2.push(v.lip_opening());
            part.3.push(v.round);
        }
    }
    let [train, test] = &data;
    let mut report = Vec::new();
    for (name, yi) in [("lip opening", 2), ("rounding", 3)] {
        let y_train = if yi == 2 { &train.2 } else { &train.3 };
        let y_test = if yi == 2 { &test.2 } else { &test.3 };
        let wl = ridge(&train.0, y_train, 1e-3);
        let wp = ridge(&train.1, y_train, 1e-3);
        let (el, ep) = (rmse(&test.0, y_test, &wl), rmse(&test.1, y_test, &wp));
        let mean = y_test.iter().sum::<f64>() / y_test.len() as f64;
        let sd =
            (y_test.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / y_test.len() as f64).sqrt();
        println!(
            "{name}: held-out RMSE loudness {el:.4}, phonetic {ep:.4} (target sd {sd:.4}; {} train / {} test frames)",
            train.2.len(),
            test.2.len()
        );
        report.push((name, el, ep));
    }
    for (name, el, ep) in report {
        assert!(
            ep < 0.7 * el,
            "{name}: phonetic predictor {ep} is not clearly better than loudness {el}"
        );
    }
}

fn options(dir: &Path, out: &Path, seed: u64) -> SynthOptions {
    let mut o = SynthOptions::new(dir.join("FLAME_sample.ply"), rig_path(), out);
    o.regions = Some(dir.join("FLAME_masks.pkl"));
    o.voices = vec!["en-us".into(), "fr-fr+m1".into(), "ja".into()];
    o.sentences = 2;
    o.seed = seed;
    o
}

#[test]
fn writes_a_faceformer_layout_dataset_reproducibly() {
    let Some(dir) = assets() else { return };
    if !espeak_ok() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("a");
    let progress = hava_progress::Recorder::new();
    let summary = generate(&options(&dir, &out, 7), &progress).unwrap();
    let seen = progress.steps();
    println!(
        "generated {} sequences, {:.1} s of speech, {} frames in {:.2} s ({:.1}x real time; espeak-ng {:.2} s)",
        summary.sequences,
        summary.audio_seconds,
        summary.frames,
        summary.elapsed_seconds,
        summary.realtime_factor(),
        summary.speech_seconds
    );
    assert_eq!(summary.sequences, 6);
    assert_eq!(seen.len(), 6);
    assert_eq!(seen.last().unwrap().0, 6);
    assert_eq!(seen[0].1, 6);
    // Templates: one per subject, (5023, 3), a few mm from the base and from each other.
    let base = hava_mesh::Mesh::load(dir.join("FLAME_sample.ply")).unwrap();
    let templates = hava_io::pickle::read(out.join("templates.pkl")).unwrap();
    let names = templates.str_keys();
    assert_eq!(names.len(), 3);
    let mut shapes = Vec::new();
    for name in &names {
        let a = templates.get(name).unwrap().as_array().unwrap();
        assert_eq!(a.shape(), &[5023, 3]);
        let v = a.to_f32_vec().unwrap();
        let rms = (v
            .iter()
            .zip(base.vertices.as_flattened())
            .map(|(a, b)| f64::from(a - b).powi(2))
            .sum::<f64>()
            / 5023.0)
            .sqrt();
        println!("{name}: identity RMS displacement {:.2} mm", rms / MM);
        assert!(rms > 1.0 * MM && rms < 8.0 * MM, "{rms}");
        shapes.push(v);
    }
    assert_ne!(shapes[0], shapes[1]);
    for s in &summary.subjects {
        for q in &s.sequences {
            let wav =
                hound::WavReader::open(out.join("wav").join(format!("{}.wav", q.id))).unwrap();
            let spec = wav.spec();
            assert_eq!(
                (spec.channels, spec.bits_per_sample, spec.sample_rate),
                (1, 16, summary.sample_rate)
            );
            let seconds = wav.duration() as f64 / f64::from(spec.sample_rate);
            let verts =
                hava_io::NpyArray::read(out.join("vertices_npy").join(format!("{}.npy", q.id)))
                    .unwrap();
            assert_eq!(verts.dtype(), hava_io::DType::Float32);
            assert_eq!(verts.shape(), &[q.frames, 5023 * 3]);
            assert!(
                (q.frames as f64 - seconds * 60.0).abs() <= 1.0,
                "{} frames for {seconds} s",
                q.frames
            );
            assert!(verts.as_f32_slice().unwrap().iter().all(|c| c.is_finite()));
            let pose = hava_io::NpyArray::read(out.join("poses_npy").join(format!("{}.npy", q.id)))
                .unwrap();
            assert_eq!(pose.shape(), &[q.frames, 3]);
            let p = pose.to_f64_vec().unwrap();
            assert!(
                p[..3].iter().all(|c| c.abs() < 1e-9),
                "pose relative to the first frame"
            );
            let rot: Vec<[f64; 3]> = p.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
            let track = hava_pose::PoseTrack::new(rot, 60.0).unwrap();
            let stats = track.stats();
            println!(
                "{}: pose max |r| {:.2} deg, max change {:.3} deg/frame",
                q.id,
                track
                    .magnitudes()
                    .iter()
                    .fold(0.0f64, |a, &b| a.max(b))
                    .to_degrees(),
                track.max_change().to_degrees()
            );
            assert!(
                track.magnitudes().iter().all(|&m| m < 10f64.to_radians()),
                "{stats:?}"
            );
            assert!(
                track.magnitudes().iter().any(|&m| m > 0.2f64.to_radians()),
                "head never moves"
            );
            assert!(
                track.max_change() < 0.5f64.to_radians(),
                "pose not smooth: {stats:?}"
            );
            let phon: serde_json::Value = serde_json::from_slice(
                &std::fs::read(out.join("phonemes").join(format!("{}.json", q.id))).unwrap(),
            )
            .unwrap();
            assert!(phon["phonemes"].as_array().unwrap().len() > 3);
        }
    }
    python_reads_the_layout(&out, &summary.subjects[0].sequences[0].id);
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("synth.json")).unwrap()).unwrap();
    assert_eq!(manifest["counts"]["sequences"], 6);
    assert_eq!(manifest["seed"], 7);
    // Same seed, same bytes; another seed, other motion. espeak-ng carries state between
    // utterances within a process, so each run is a fresh process (this test binary
    // re-run on the helper below), as a user's runs are.
    let run = |name: &str, seed: u64| {
        let dir = tmp.path().join(name);
        let status = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "helper_generate_in_a_child_process",
                "--nocapture",
                "--test-threads=1",
            ])
            .env("HAVA_SYNTH_CHILD_OUT", &dir)
            .env("HAVA_SYNTH_CHILD_SEED", seed.to_string())
            .status()
            .unwrap();
        assert!(status.success());
        dir
    };
    let (first, again, other) = (run("b", 7), run("c", 7), run("d", 8));
    let id = &summary.subjects[0].sequences[0].id;
    let read = |root: &Path, sub: &str, ext: &str| {
        std::fs::read(root.join(sub).join(format!("{id}.{ext}"))).unwrap()
    };
    for (sub, ext) in [
        ("vertices_npy", "npy"),
        ("poses_npy", "npy"),
        ("wav", "wav"),
    ] {
        assert!(
            read(&first, sub, ext) == read(&again, sub, ext),
            "{sub} not reproducible"
        );
        assert!(
            read(&first, sub, ext) != read(&other, sub, ext),
            "another seed gives the same {sub}"
        );
    }
    let pkl = |root: &Path| std::fs::read(root.join("templates.pkl")).unwrap();
    assert!(pkl(&first) == pkl(&again), "templates not reproducible");
    assert!(
        pkl(&first) != pkl(&other),
        "another seed gives the same templates"
    );
}

/// A FaceFormer-style Python loader reads what we wrote: `pickle.load` gives numpy arrays,
/// `np.load` the vertex and pose sequences, the wav is 16-bit mono.
fn python_reads_the_layout(root: &Path, id: &str) {
    let has_numpy = std::process::Command::new("python3")
        .args(["-c", "import numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_numpy {
        hava_testkit::skip_optional("python3 with numpy not found; layout not checked from Python");
        return;
    }
    let script = r#"
import pickle, sys, wave, numpy as np
root, id = sys.argv[1], sys.argv[2]
t = pickle.load(open(root + "/templates.pkl", "rb"), encoding="latin1")
subj = "_".join(id.split("_")[:-1])
assert t[subj].shape == (5023, 3) and t[subj].dtype == np.float32, t[subj].shape
v = np.load(root + "/vertices_npy/" + id + ".npy")
assert v.ndim == 2 and v.shape[1] == 15069 and v.dtype == np.float32
p = np.load(root + "/poses_npy/" + id + ".npy")
assert p.shape == (v.shape[0], 3)
w = wave.open(root + "/wav/" + id + ".wav")
assert w.getnchannels() == 1 and w.getsampwidth() == 2
assert abs(w.getnframes() / w.getframerate() * 60 - v.shape[0]) <= 1
# Faces move around the template, by millimetres, not metres.
d = np.abs(v.reshape(v.shape[0], -1, 3) - t[subj][None]).max()
assert 1e-3 < d < 0.05, d
print("python ok", v.shape)
"#;
    let output = std::process::Command::new("python3")
        .args(["-c", script])
        .arg(root)
        .arg(id)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
}

/// Not a test on its own: generates into `HAVA_SYNTH_CHILD_OUT` when the reproducibility
/// test above runs this binary as a child process; does nothing otherwise.
#[test]
fn helper_generate_in_a_child_process() {
    let Ok(out) = std::env::var("HAVA_SYNTH_CHILD_OUT") else {
        return;
    };
    let seed = std::env::var("HAVA_SYNTH_CHILD_SEED")
        .unwrap()
        .parse()
        .unwrap();
    let dir = assets().unwrap();
    generate(&options(&dir, Path::new(&out), seed), &()).unwrap();
}

#[test]
fn missing_regions_file_is_a_clear_error() {
    let Some(dir) = assets() else { return };
    let err = Setup::load(
        &dir.join("FLAME_sample.ply"),
        &rig_path(),
        Some(Path::new("/nonexistent/masks.pkl")),
    )
    .unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("/nonexistent/masks.pkl") && msg.contains("flame.toml"),
        "{msg}"
    );
}
