//! Loaders on every fixture layout against the values numpy, pickle and soundfile wrote
//! (scripts/fixtures/datasets.py), streaming reads against full reads, downsampling,
//! frame rates, and errors on broken input.

mod common;

use common::{f32s, fixture, flatten, manifest};
use hava_data::{DataError, Dataset, Layout, OpenOptions, ProblemKind};
use serde_json::Value;

/// Every sequence of the manifest entry `name` is in the dataset with numpy's values.
fn assert_matches_manifest(dataset: &Dataset, expected: &Value) {
    let sequences = expected["sequences"].as_array().unwrap();
    assert_eq!(
        dataset.len(),
        sequences.len(),
        "{}",
        dataset.root().display()
    );
    assert_eq!(dataset.fps(), expected["fps"].as_f64().unwrap());
    assert_eq!(
        dataset.mm_per_unit(),
        expected["mm_per_unit"].as_f64().unwrap()
    );
    for (subject, values) in expected["templates"].as_object().unwrap() {
        let template = dataset.template(subject).expect("template");
        assert_eq!(flatten(template), f32s(values), "template of {subject}");
    }
    for s in sequences {
        let (subject, sentence) = (
            s["subject"].as_str().unwrap(),
            s["sentence"].as_str().unwrap(),
        );
        let seq = dataset
            .find(subject, sentence)
            .unwrap_or_else(|| panic!("{subject} {sentence} missing"));
        let info = dataset.info(seq).unwrap();
        assert_eq!(info.frames, s["frames"].as_u64().unwrap() as usize);
        assert_eq!(info.vertices, s["vertices"].as_u64().unwrap() as usize);
        let samples = s["audio_samples"].as_u64().unwrap() as usize;
        let rate = s["audio_rate"].as_u64().unwrap() as u32;
        assert_eq!(info.audio_sample_rate, rate);
        assert_eq!(info.audio_duration_s, samples as f64 / f64::from(rate));
        assert_eq!(
            dataset.read_vertices(seq).unwrap(),
            f32s(&s["verts"]),
            "{subject} {sentence}"
        );
        let audio = dataset.audio(seq).unwrap();
        assert_eq!(
            (audio.samples.len(), audio.sample_rate, audio.channels),
            (samples, rate, 1)
        );
        let head = f32s(&s["audio_head"]);
        assert_eq!(&audio.samples[..head.len()], head.as_slice());
        let sum_sq: f64 = audio.samples.iter().map(|&x| f64::from(x).powi(2)).sum();
        let want = s["audio_sum_sq"].as_f64().unwrap();
        assert!(
            (sum_sq - want).abs() <= 1e-9 * want.max(1.0),
            "{sum_sq} vs {want}"
        );
        match s.get("pose") {
            Some(pose) => {
                assert!(info.has_pose);
                let track = dataset.pose(seq).unwrap().expect("pose track");
                assert_eq!(track.fps(), dataset.fps());
                let got: Vec<f32> = track
                    .rotvecs()
                    .iter()
                    .flatten()
                    .map(|&v| v as f32)
                    .collect();
                assert_eq!(got, f32s(pose));
            }
            None => {
                assert!(!info.has_pose);
                assert!(dataset.pose(seq).unwrap().is_none());
            }
        }
    }
}

#[test]
fn vocaset_layout_matches_numpy_and_pickle() {
    let m = manifest();
    let dataset = Dataset::open(fixture("vocaset")).unwrap();
    assert_eq!(dataset.layout(), Layout::Vocaset);
    assert!(dataset.problems().is_empty(), "{:?}", dataset.problems());
    assert_eq!(dataset.metres_per_unit(), 1.0);
    assert_matches_manifest(&dataset, &m["vocaset"]);
}

#[test]
fn vocaset_is_found_inside_training_data() {
    let tmp = tempfile::tempdir().unwrap();
    let inner = tmp.path().join("training_data");
    std::fs::create_dir(&inner).unwrap();
    for entry in std::fs::read_dir(fixture("vocaset")).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, inner.join(path.file_name().unwrap())).unwrap();
    }
    let dataset = Dataset::open(tmp.path()).unwrap();
    assert_eq!(dataset.root(), inner);
    assert_matches_manifest(&dataset, &manifest()["vocaset"]);
}

#[test]
fn faceformer_layout_matches_numpy_and_soundfile() {
    let dataset = Dataset::open(fixture("faceformer")).unwrap();
    assert_eq!(dataset.layout(), Layout::FaceFormer);
    assert!(dataset.problems().is_empty(), "{:?}", dataset.problems());
    assert_matches_manifest(&dataset, &manifest()["faceformer"]);
}

#[test]
fn meshtalk_layout_matches_bin_and_obj_frames() {
    let m = &manifest()["meshtalk"];
    let dataset = Dataset::open(fixture("meshtalk")).unwrap();
    assert_eq!(dataset.layout(), Layout::MeshTalk);
    assert!(dataset.problems().is_empty(), "{:?}", dataset.problems());
    assert_eq!(dataset.metres_per_unit(), 0.001);
    assert_matches_manifest(&dataset, m);
    let faces: Vec<[u32; 3]> = m["faces"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let f: Vec<u32> = f
                .as_array()
                .unwrap()
                .iter()
                .map(|i| i.as_u64().unwrap() as u32)
                .collect();
            [f[0], f[1], f[2]]
        })
        .collect();
    assert_eq!(dataset.faces(), Some(faces.as_slice()));
    let masks = dataset.region_masks();
    let mut names: Vec<&str> = masks.iter().map(|m| m.name.as_str()).collect();
    names.sort();
    assert_eq!(names, ["eye", "mouth"]);
    for mask in masks {
        assert_eq!(mask.weights, f32s(&m["masks"][&mask.name]), "{}", mask.name);
        let full = mask.vertices_above(1.0);
        let want: Vec<usize> = (0..mask.weights.len())
            .filter(|&i| mask.weights[i] >= 1.0)
            .collect();
        assert_eq!(full, want);
    }
}

#[test]
fn streaming_reads_equal_full_reads() {
    for name in ["vocaset", "faceformer", "meshtalk"] {
        for stride in [1, 2] {
            let options = OpenOptions {
                frame_stride: stride,
                ..OpenOptions::default()
            };
            let dataset = Dataset::open_with(fixture(name), &options).unwrap();
            for (seq, info) in dataset.sequences().iter().enumerate() {
                let full = dataset.read_vertices(seq).unwrap();
                let len = info.vertices * 3;
                for start in 0..=info.frames {
                    for end in start..=info.frames {
                        let mut out = vec![f32::NAN; (end - start) * len];
                        dataset.read_frames(seq, start..end, &mut out).unwrap();
                        assert_eq!(
                            out,
                            full[start * len..end * len],
                            "{name} {seq} {start}..{end}"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn downsampling_keeps_every_second_frame_and_all_audio() {
    let m = manifest();
    for name in ["vocaset", "faceformer"] {
        let full = Dataset::open(fixture(name)).unwrap();
        let half = Dataset::open_with(fixture(name), &OpenOptions::downsampled_60_to_30()).unwrap();
        assert_eq!(
            (full.fps(), half.fps(), half.native_fps()),
            (60.0, 30.0, 60.0)
        );
        for s in m[name]["sequences"].as_array().unwrap() {
            let seq = half
                .find(
                    s["subject"].as_str().unwrap(),
                    s["sentence"].as_str().unwrap(),
                )
                .unwrap();
            let info = half.info(seq).unwrap();
            let frames = s["frames"].as_u64().unwrap() as usize;
            assert_eq!(info.frames, frames.div_ceil(2));
            assert_eq!(info.source_frames, frames);
            let len = info.vertices * 3;
            let verts = f32s(&s["verts"]);
            let want: Vec<f32> = verts.chunks(len).step_by(2).flatten().copied().collect();
            assert_eq!(half.read_vertices(seq).unwrap(), want);
            assert_eq!(
                half.audio(seq).unwrap().samples.len(),
                s["audio_samples"].as_u64().unwrap() as usize
            );
            if let Some(pose) = s.get("pose") {
                let track = half.pose(seq).unwrap().unwrap();
                assert_eq!(track.fps(), 30.0);
                let got: Vec<f32> = track
                    .rotvecs()
                    .iter()
                    .flatten()
                    .map(|&v| v as f32)
                    .collect();
                let want: Vec<f32> = f32s(pose).chunks(3).step_by(2).flatten().copied().collect();
                assert_eq!(got, want);
            }
        }
    }
}

#[test]
fn fps_is_a_parameter_and_a_wrong_one_is_reported() {
    let m = manifest();
    let wrong = Dataset::open(fixture("faceformer_25fps")).unwrap();
    assert_eq!(wrong.fps(), 60.0);
    let problem = wrong
        .problems()
        .iter()
        .find(|p| p.kind == ProblemKind::FrameRate)
        .expect("frame rate problem");
    assert!(problem.message.contains("25.0 fps"), "{}", problem.message);

    let options = OpenOptions {
        fps: Some(25.0),
        ..OpenOptions::default()
    };
    let right = Dataset::open_with(fixture("faceformer_25fps"), &options).unwrap();
    assert!(right.problems().is_empty(), "{:?}", right.problems());
    assert_matches_manifest(&right, &m["faceformer_25fps"]);
    let info = &right.sequences()[0];
    assert!((info.mesh_duration_s() - info.audio_duration_s).abs() < 1.0 / 25.0);
}

#[test]
fn a_synth_manifest_states_the_frame_rate() {
    let tmp = copy_fixture("faceformer_25fps");
    let data = tmp.path();
    std::fs::write(
        data.join("synth.json"),
        r#"{"format": "hava-synth/1 (FaceFormer layout)", "fps": 25.0}"#,
    )
    .unwrap();
    let read = Dataset::open(data).unwrap();
    assert_eq!(read.fps(), 25.0);
    assert!(read.problems().is_empty(), "{:?}", read.problems());
    // An explicit rate still wins, and a manifest without a usable rate changes nothing.
    let options = OpenOptions {
        fps: Some(50.0),
        ..OpenOptions::default()
    };
    assert_eq!(Dataset::open_with(data, &options).unwrap().fps(), 50.0);
    std::fs::write(data.join("synth.json"), r#"{"fps": -1}"#).unwrap();
    assert_eq!(Dataset::open(data).unwrap().fps(), 60.0);
}

#[test]
fn audio_16k_resamples_to_the_feature_rate() {
    let dataset = Dataset::open(fixture("vocaset")).unwrap();
    let native = dataset.audio(0).unwrap();
    assert_eq!(native.sample_rate, 22000);
    let audio = dataset.audio_16k(0).unwrap();
    assert_eq!(audio.sample_rate, 16000);
    assert_eq!(
        audio.samples.len(),
        hava_audio::resample::output_len(native.samples.len(), 22000, 16000)
    );
    let rms =
        |x: &[f32]| (x.iter().map(|&v| f64::from(v).powi(2)).sum::<f64>() / x.len() as f64).sqrt();
    // The 220 Hz tone passes the resampler unchanged in level.
    assert!((rms(&audio.samples) / rms(&native.samples) - 1.0).abs() < 0.05);
}

#[test]
fn load_returns_the_whole_sequence() {
    let dataset = Dataset::open(fixture("faceformer")).unwrap();
    for seq in 0..dataset.len() {
        let sequence = dataset.load(seq).unwrap();
        assert_eq!(sequence.vertices, dataset.read_vertices(seq).unwrap());
        assert_eq!(
            sequence.template,
            dataset.template(&sequence.info.subject).unwrap()
        );
        assert_eq!(sequence.audio, dataset.audio(seq).unwrap());
        assert_eq!(sequence.pose.is_some(), sequence.info.has_pose);
        let last = sequence.info.frames - 1;
        let len = sequence.info.vertices * 3;
        assert_eq!(sequence.frame(last), &sequence.vertices[last * len..]);
    }
}

#[test]
fn vocaset_sequences_missing_audio_or_index_are_skipped_and_reported() {
    let m = &manifest()["vocaset_missing"];
    let dataset = Dataset::open(fixture("vocaset_missing")).unwrap();
    assert_matches_manifest(&dataset, m);
    for expected in m["expected_missing"].as_array().unwrap() {
        let kind = expected["kind"].as_str().unwrap();
        let key = expected["sequence"].as_str().unwrap();
        assert!(
            dataset
                .problems()
                .iter()
                .any(|p| p.kind.name() == kind && p.sequence.as_deref() == Some(key)),
            "{kind} {key} not in {:?}",
            dataset.problems()
        );
    }
}

#[test]
fn broken_sequences_are_skipped_at_open() {
    let m = &manifest()["faceformer_broken"];
    let dataset = Dataset::open(fixture("faceformer_broken")).unwrap();
    let mut keys: Vec<String> = dataset.sequences().iter().map(|i| i.key()).collect();
    keys.sort();
    // Sequences whose problems only a full read finds (the NaN frame) are still indexed.
    let mut want = common::strings(&m["good_sequences"]);
    let subject = want[0].strip_suffix("_sentence01").unwrap().to_owned();
    want.push(format!("{subject}_sentence04"));
    want.sort();
    assert_eq!(keys, want);
}

#[test]
fn bad_requests_and_bad_folders_give_errors_not_panics() {
    let dataset = Dataset::open(fixture("faceformer")).unwrap();
    let info = dataset.info(0).unwrap().clone();
    let mut out = vec![0.0; info.vertices * 3];
    assert!(matches!(
        dataset.read_frames(0, info.frames..info.frames + 1, &mut out),
        Err(DataError::OutOfRange(_))
    ));
    assert!(matches!(
        dataset.read_frames(0, 0..2, &mut out),
        Err(DataError::OutOfRange(_))
    ));
    assert!(matches!(
        dataset.read_frames(99, 0..1, &mut out),
        Err(DataError::OutOfRange(_))
    ));
    assert!(dataset.audio(99).is_err());

    let missing = fixture("no_such_dataset");
    let err = Dataset::open(&missing).unwrap_err();
    assert!(err.to_string().contains("no_such_dataset"), "{err}");
    let empty = tempfile::tempdir().unwrap();
    assert!(matches!(
        Dataset::open(empty.path()),
        Err(DataError::UnknownLayout { .. })
    ));
    for options in [
        OpenOptions {
            frame_stride: 0,
            ..OpenOptions::default()
        },
        OpenOptions {
            fps: Some(0.0),
            ..OpenOptions::default()
        },
        OpenOptions {
            mm_per_unit: Some(f64::NAN),
            ..OpenOptions::default()
        },
    ] {
        assert!(matches!(
            Dataset::open_with(fixture("vocaset"), &options),
            Err(DataError::InvalidOption(_))
        ));
    }
}

#[test]
fn corrupt_shared_vocaset_files_are_errors_naming_the_file() {
    for (file, keep) in [
        ("data_verts.npy", 200),
        ("templates.pkl", 100),
        ("subj_seq_to_idx.pkl", 50),
        ("raw_audio_fixed.pkl", 30),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        for entry in std::fs::read_dir(fixture("vocaset")).unwrap() {
            let path = entry.unwrap().path();
            std::fs::copy(&path, tmp.path().join(path.file_name().unwrap())).unwrap();
        }
        let target = tmp.path().join(file);
        let bytes = std::fs::read(&target).unwrap();
        std::fs::write(&target, &bytes[..keep]).unwrap();
        let err = Dataset::open(tmp.path()).unwrap_err();
        assert!(err.to_string().contains(file), "{file}: {err}");
    }
}

/// Copies a fixture dataset (two levels deep) into a temporary folder.
fn copy_fixture(name: &str) -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    let src = fixture(name);
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let dst = tmp.path().join(path.file_name().unwrap());
        if path.is_dir() {
            std::fs::create_dir(&dst).unwrap();
            for inner in std::fs::read_dir(&path).unwrap() {
                let inner = inner.unwrap().path();
                std::fs::copy(&inner, dst.join(inner.file_name().unwrap())).unwrap();
            }
        } else {
            std::fs::copy(&path, &dst).unwrap();
        }
    }
    tmp
}

#[test]
fn a_pose_track_of_the_wrong_length_is_ignored_and_reported() {
    let tmp = copy_fixture("faceformer");
    let plain = Dataset::open(tmp.path()).unwrap();
    let seq = plain.sequences().iter().position(|i| !i.has_pose).unwrap();
    let info = plain.info(seq).unwrap().clone();
    let pose = tmp
        .path()
        .join("poses_npy")
        .join(format!("{}.npy", info.key()));
    let frames = info.frames + 3;
    hava_io::npy::write_f32(&pose, &[frames, 3], &vec![0.01; frames * 3]).unwrap();
    let dataset = Dataset::open(tmp.path()).unwrap();
    assert!(!dataset.info(seq).unwrap().has_pose);
    let problem = &dataset.problems()[0];
    assert_eq!(dataset.problems().len(), 1);
    assert_eq!(problem.kind, ProblemKind::PoseMismatch);
    assert_eq!(problem.sequence.as_deref(), Some(info.key().as_str()));
    assert!(
        problem.message.contains(&format!("{frames} frames")),
        "{}",
        problem.message
    );
    // The right length is picked up.
    hava_io::npy::write_f32(&pose, &[info.frames, 3], &vec![0.01; info.frames * 3]).unwrap();
    let dataset = Dataset::open(tmp.path()).unwrap();
    assert!(dataset.problems().is_empty());
    let track = dataset.pose(seq).unwrap().unwrap();
    assert_eq!(track.len(), info.frames);
    assert!(
        track
            .rotvecs()
            .iter()
            .flatten()
            .all(|&v| v == f64::from(0.01f32))
    );
}

#[test]
fn datasets_are_readable_from_several_threads() {
    let dataset = Dataset::open(fixture("vocaset")).unwrap();
    let expected: Vec<Vec<f32>> = (0..dataset.len())
        .map(|s| dataset.read_vertices(s).unwrap())
        .collect();
    std::thread::scope(|scope| {
        for _ in 0..4 {
            scope.spawn(|| {
                for (seq, want) in expected.iter().enumerate() {
                    assert_eq!(&dataset.read_vertices(seq).unwrap(), want);
                }
            });
        }
    });
}

/// The fixture `faceformer` cut into one dataset per subject (templates rewritten by
/// hava's pickle writer), each with the same features manifest and a feature file of its own.
fn split_by_subject(root: &std::path::Path) -> Vec<std::path::PathBuf> {
    let whole = Dataset::open(fixture("faceformer")).unwrap();
    let mut parts = Vec::new();
    for (i, (subject, template)) in whole.templates().iter().enumerate() {
        let part = root.join(format!("part{i}"));
        for dir in ["wav", "vertices_npy", "poses_npy"] {
            std::fs::create_dir_all(part.join(dir)).unwrap();
            for entry in std::fs::read_dir(fixture("faceformer").join(dir)).unwrap() {
                let path = entry.unwrap().path();
                let name = path.file_name().unwrap().to_str().unwrap().to_owned();
                if name.starts_with(subject.as_str()) {
                    std::fs::copy(&path, part.join(dir).join(name)).unwrap();
                }
            }
        }
        hava_io::pickle_writer::write(
            part.join("templates.pkl"),
            &hava_io::pickle_writer::points_dict([(subject.clone(), template)]).unwrap(),
        )
        .unwrap();
        let features = part.join("features/whisper-base");
        std::fs::create_dir_all(&features).unwrap();
        std::fs::write(
            features.join("features.json"),
            r#"{"backend": "whisper-base"}"#,
        )
        .unwrap();
        std::fs::write(features.join(format!("{subject}_sentence01.npy")), subject).unwrap();
        parts.push(part);
    }
    assert_eq!(parts.len(), 2);
    parts
}

#[test]
fn merged_parts_read_as_the_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let parts = split_by_subject(tmp.path());
    let out = tmp.path().join("merged");
    let summary = hava_data::merge(&parts, &out).unwrap();
    assert_eq!(
        (summary.subjects, summary.sequences, summary.fps),
        (2, 4, 60.0)
    );
    let merged = Dataset::open(&out).unwrap();
    assert!(merged.problems().is_empty(), "{:?}", merged.problems());
    assert_matches_manifest(&merged, &manifest()["faceformer"]);
    let whole = Dataset::open(fixture("faceformer")).unwrap();
    for seq in 0..whole.len() {
        let info = whole.info(seq).unwrap();
        let other = merged.find(&info.subject, &info.sentence).unwrap();
        assert_eq!(
            merged.read_vertices(other).unwrap(),
            whole.read_vertices(seq).unwrap()
        );
        assert_eq!(
            merged.pose(other).unwrap().map(|p| p.len()),
            whole.pose(seq).unwrap().map(|p| p.len())
        );
    }
    let features: Vec<_> = std::fs::read_dir(out.join("features/whisper-base"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(features.len(), 3, "{features:?}");
    let manifest: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("dataset.json")).unwrap()).unwrap();
    assert_eq!(manifest["merged_from"].as_array().unwrap().len(), 2);
}

#[test]
fn merge_refuses_shared_subjects_other_rates_differing_files_and_a_used_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let parts = split_by_subject(tmp.path());
    let out = tmp.path().join("merged");
    let message = |inputs: &[std::path::PathBuf]| {
        let e = hava_data::merge(inputs, &out).unwrap_err().to_string();
        assert!(!out.exists(), "a failed merge left {}", out.display());
        let leftovers: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n.contains("merging"))
            .collect();
        assert!(leftovers.is_empty(), "{leftovers:?}");
        e
    };

    let e = message(&[parts[0].clone(), parts[0].clone()]);
    assert!(e.contains("subject") && e.contains("is also in"), "{e}");
    let e = message(&[parts[0].clone()]);
    assert!(e.contains("at least two"), "{e}");

    std::fs::write(
        parts[1].join("features/whisper-base/features.json"),
        r#"{"backend": "log-mel"}"#,
    )
    .unwrap();
    let e = message(&parts);
    assert!(
        e.contains("features.json") && e.contains("different"),
        "{e}"
    );

    std::fs::write(parts[1].join("dataset.json"), r#"{"fps": 30.0}"#).unwrap();
    let e = message(&parts);
    assert!(e.contains("30 fps") && e.contains("60 fps"), "{e}");

    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "earlier work").unwrap();
    let e = hava_data::merge(&parts, &out).unwrap_err().to_string();
    assert!(e.contains("not empty"), "{e}");
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt")).unwrap(),
        "earlier work"
    );
}
