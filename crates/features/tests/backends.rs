//! The feature trait's backends, construction from the model config's `[features]`
//! section, mesh-frame windows, and dataset precomputation (no model weights needed).

use std::path::Path;

use hava_audio::FrameMatrix;
use hava_features::precompute::{AudioSource, FeatureJob, MANIFEST_FILE, precompute};
use hava_features::{mesh_windows, open_backend, open_from_config};

fn table(text: &str) -> toml::Table {
    text.parse().unwrap()
}

fn tone(seconds: f64, hz: f32) -> Vec<f32> {
    (0..(seconds * 16000.0) as usize)
        .map(|i| (i as f32 / 16000.0 * hz * std::f32::consts::TAU).sin() * 0.3)
        .collect()
}

#[test]
fn log_mel_backend_is_the_audio_crates_log_mel_with_the_given_settings() {
    let features = open_backend(
        "log-mel",
        40,
        &table("n_mels = 40\nhop_length = 320\npad_mode = \"reflect\""),
        None,
    )
    .unwrap();
    assert_eq!(
        (features.backend(), features.dim(), features.fps()),
        ("log-mel", 40, 50.0)
    );
    let samples = tone(1.0, 440.0);
    let config = hava_audio::mel::MelConfig {
        n_mels: 40,
        hop_length: 320,
        pad_mode: hava_audio::mel::PadMode::Reflect,
        ..Default::default()
    };
    assert_eq!(
        features.extract(&samples).unwrap(),
        hava_audio::mel::log_mel(&samples, &config).unwrap()
    );
    assert_eq!(features.settings()["pad_mode"], "reflect");
}

#[test]
fn config_errors_name_the_problem() {
    let err = |backend: &str, dim: usize, settings: &str| {
        open_backend(backend, dim, &table(settings), None)
            .err()
            .expect("should fail")
            .to_string()
    };
    assert!(err("log-mel", 29, "").contains("gives 80"));
    assert!(err("wav2letter", 29, "").contains("unknown feature backend 'wav2letter'"));
    assert!(err("log-mel", 80, "n_mel = 40").contains("features.settings.n_mel"));
    assert!(err("log-mel", 80, "n_mels = \"many\"").contains("must be an integer"));
    assert!(err("precomputed", 29, "fps = 50").contains("dir"));
    assert!(err("precomputed", 29, "dir = \"x\"").contains("fps"));
    assert!(err("whisper-base", 29, "").contains("gives 512"));
    assert!(err("whisper-base", 512, "overlap_frames = 1000").contains("overlap_frames"));
    // The model crate's default section (DeepSpeech logits) needs the folder of logits.
    let default = hava_features::FeatureConfig::default();
    assert!(
        open_from_config(&default, None)
            .err()
            .unwrap()
            .to_string()
            .contains("dir")
    );
}

#[test]
fn whisper_backend_without_weights_says_to_run_setup() {
    let dir = tempfile::tempdir().unwrap();
    let settings = table(&format!("model_dir = {:?}", dir.path().to_str().unwrap()));
    let features = open_backend("whisper-base", 512, &settings, None).unwrap();
    let err = features.extract(&tone(1.0, 200.0)).unwrap_err().to_string();
    assert!(err.contains("hava setup"), "{err}");
    // The cache-dir override is where it looks by default.
    let features =
        open_backend("whisper-base", 512, &toml::Table::new(), Some(dir.path())).unwrap();
    let err = features.extract(&tone(1.0, 200.0)).unwrap_err().to_string();
    assert!(
        err.contains(&dir.path().join("whisper-base").display().to_string()),
        "{err}"
    );
}

#[test]
fn precomputed_backend_reads_sequence_arrays_and_checks_them() {
    let dir = tempfile::tempdir().unwrap();
    let logits: Vec<f32> = (0..29 * 7).map(|v| v as f32 * 0.01).collect();
    hava_io::npy::write_f32(dir.path().join("subj_sentence01.npy"), &[7, 29], &logits).unwrap();
    hava_io::npy::write_f32(dir.path().join("wrong_dim.npy"), &[7, 3], &logits[..21]).unwrap();
    let settings = table(&format!("dir = {:?}", dir.path().to_str().unwrap()));
    let features = open_backend("deepspeech", 29, &settings, None).unwrap();
    assert_eq!(features.fps(), 50.0);
    let never = &mut || -> hava_features::Result<Vec<f32>> {
        panic!("precomputed features must not decode audio")
    };
    let read = features.sequence("subj_sentence01", never).unwrap();
    assert_eq!(read, FrameMatrix::from_vec(7, 29, logits).unwrap());
    let err = features
        .sequence("wrong_dim", never)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("wrong_dim.npy") && err.contains("dim = 29"),
        "{err}"
    );
    let err = features.sequence("absent", never).unwrap_err().to_string();
    assert!(
        err.contains("absent.npy") && err.contains("hava features"),
        "{err}"
    );
    assert!(features.extract(&tone(0.5, 100.0)).is_err());
}

#[test]
fn mesh_windows_are_centred_windows_of_the_interpolated_features() {
    let features = FrameMatrix::from_vec(50, 3, (0..150).map(|v| v as f32).collect()).unwrap();
    let windows = mesh_windows(&features, 50.0, 60.0, Some(61), 16).unwrap();
    assert_eq!((windows.frames, windows.window, windows.dim), (61, 16, 3));
    let reference =
        hava_audio::align::mesh_frame_windows(&features, 50.0, 60.0, Some(61), 16).unwrap();
    for (i, w) in reference.iter().enumerate() {
        assert_eq!(windows.window_values(i), w.as_slice());
    }
    let tensor = windows.to_tensor(&candle_core::Device::Cpu).unwrap();
    assert_eq!(tensor.dims(), [61, 16, 3]);
    assert_eq!(
        windows
            .batch_tensor(10..20, &candle_core::Device::Cpu)
            .unwrap()
            .dims(),
        [10, 16, 3]
    );
    assert!(
        windows
            .batch_tensor(60..70, &candle_core::Device::Cpu)
            .is_err()
    );
}

#[test]
fn precomputed_folder_is_written_resumed_and_consumed() {
    let out = tempfile::tempdir().unwrap();
    let features = open_backend("log-mel", 80, &toml::Table::new(), None).unwrap();
    let jobs = vec![
        FeatureJob {
            name: "a".into(),
            audio: AudioSource::Samples {
                samples: tone(0.5, 300.0),
                sample_rate: 16000,
            },
        },
        FeatureJob {
            name: "b".into(),
            audio: AudioSource::Samples {
                samples: tone(0.25, 500.0),
                sample_rate: 22000,
            },
        },
    ];
    let recorder = hava_progress::Recorder::new();
    let summary = precompute(features.as_ref(), &jobs, out.path(), &recorder).unwrap();
    let seen: Vec<(u64, bool)> = recorder
        .steps()
        .into_iter()
        .map(|(done, _, item)| (done, item.ends_with("(already there)")))
        .collect();
    assert_eq!((summary.computed, summary.skipped), (2, 0));
    assert_eq!(seen, [(1, false), (2, false)]);
    let a = hava_io::NpyArray::read(out.path().join("a.npy")).unwrap();
    assert_eq!(a.shape(), [51, 80]);
    assert_eq!(
        a.to_f32_vec().unwrap(),
        features.extract(&tone(0.5, 300.0)).unwrap().into_vec()
    );
    // 4000 samples at 22 kHz were resampled to 16 kHz (2909 samples) first: 19 frames.
    let resampled = hava_audio::resample::output_len(4000, 22000, 16000);
    assert_eq!(resampled, 2909);
    assert_eq!(
        hava_io::NpyArray::read(out.path().join("b.npy"))
            .unwrap()
            .shape(),
        [1 + resampled / 160, 80]
    );
    assert!(out.path().join(MANIFEST_FILE).is_file());

    // Second run: nothing recomputed.
    let summary = precompute(features.as_ref(), &jobs, out.path(), &()).unwrap();
    assert_eq!((summary.computed, summary.skipped), (0, 2));

    // Training reads them through `features_dir` without touching the audio.
    let settings = table(&format!(
        "features_dir = {:?}",
        out.path().to_str().unwrap()
    ));
    let cached = open_backend("log-mel", 80, &settings, None).unwrap();
    let never = &mut || -> hava_features::Result<Vec<f32>> {
        panic!("cached features must not decode audio")
    };
    assert_eq!(
        cached.sequence("a", never).unwrap().into_vec(),
        a.to_f32_vec().unwrap()
    );
    // ... and compute what is not there.
    let computed = cached.sequence("c", &mut || Ok(tone(0.1, 100.0))).unwrap();
    assert_eq!(computed.frames(), 11);

    // A folder made with other settings is refused, by training and by precompute.
    let other = table(&format!(
        "features_dir = {:?}\nn_mels = 40",
        out.path().to_str().unwrap()
    ));
    let err = open_backend("log-mel", 40, &other, None)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("features.json") && err.contains("re-run"),
        "{err}"
    );
    let forty = open_backend("log-mel", 40, &table("n_mels = 40"), None).unwrap();
    assert!(precompute(forty.as_ref(), &jobs, out.path(), &()).is_err());
    // Names that would escape the folder or collide are refused before any work.
    let bad = vec![FeatureJob {
        name: "../x".into(),
        audio: jobs[0].audio.clone(),
    }];
    assert!(precompute(features.as_ref(), &bad, out.path(), &()).is_err());
}

#[test]
fn precompute_reports_unreadable_audio_with_its_path() {
    let out = tempfile::tempdir().unwrap();
    let features = open_backend("log-mel", 80, &toml::Table::new(), None).unwrap();
    let missing = Path::new("/nonexistent/speech.wav").to_path_buf();
    let jobs = vec![FeatureJob {
        name: "x".into(),
        audio: AudioSource::File(missing),
    }];
    let err = precompute(features.as_ref(), &jobs, out.path(), &())
        .unwrap_err()
        .to_string();
    assert!(err.contains("/nonexistent/speech.wav"), "{err}");
}

#[test]
fn default_dim_is_what_each_computing_backend_gives_with_default_settings() {
    let empty = toml::Table::new();
    for backend in ["log-mel", "whisper-base"] {
        let dim = hava_features::default_dim(backend).expect("a computing backend");
        // Whisper's weights load on first use, so opening needs no `hava setup`.
        let opened =
            hava_features::open_backend(backend, dim, &empty, Some(Path::new("/nonexistent")))
                .unwrap_or_else(|e| panic!("{backend}: {e}"));
        assert_eq!(opened.dim(), dim, "{backend}");
    }
    assert_eq!(hava_features::default_dim("precomputed"), None);
    assert_eq!(hava_features::default_dim("no-such-backend"), None);
}
