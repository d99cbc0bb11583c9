//! `run`: matching tracks to the fixture dataset's sequences, the report, the written
//! `poses_npy/` (read back by hava-data), plots, in-place writing and `keep_going`.

mod common;

use std::collections::BTreeSet;
use std::path::Path;

use common::{FORMATS, assert_close, copy_tree, expected, fixtures, import_options, manifest};
use hava_augment::{AugmentOptions, MatchKind, PlotMode, PoseFormat, run};
use hava_data::Dataset;

fn options(folder: &str, format: PoseFormat, data: &Path, out: &Path) -> AugmentOptions {
    let mut o = AugmentOptions::new(data, fixtures().join("tracks").join(folder), format, out);
    o.import = import_options(folder, format);
    o.plots = PlotMode::None;
    o
}

fn strings(v: &serde_json::Value) -> BTreeSet<String> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect()
}

#[test]
fn every_format_is_matched_reported_and_written() {
    let m = manifest();
    for (folder, format) in FORMATS {
        let out = tempfile::tempdir().unwrap();
        let progress = hava_progress::Recorder::new();
        let report = run(
            &options(folder, format, &fixtures().join("dataset"), out.path()),
            &progress,
        )
        .unwrap_or_else(|e| panic!("{folder}: {e}"));
        let steps = progress.steps();
        for (i, (done, _, _)) in steps.iter().enumerate() {
            assert_eq!(*done, i as u64 + 1);
        }
        let calls = steps.len();
        let tracks = m[folder]["tracks"].as_array().unwrap();
        assert_eq!(calls, tracks.len(), "{folder}: progress per track");
        let written: BTreeSet<String> = report.written.iter().map(|w| w.key.clone()).collect();
        let wanted: BTreeSet<String> = tracks
            .iter()
            .map(|t| t["key"].as_str().unwrap().to_string())
            .collect();
        assert_eq!(written, wanted, "{folder}: matched sequences");
        assert_eq!(report.sequences, 6);
        let unmatched: BTreeSet<String> = report
            .unmatched
            .iter()
            .map(|u| u.path.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            unmatched,
            strings(&m[folder]["unmatched"]),
            "{folder}: unmatched tracks"
        );
        let without: BTreeSet<String> = report.without_track.iter().cloned().collect();
        assert_eq!(
            without,
            strings(&m[folder]["without_track"]),
            "{folder}: sequences without"
        );
        assert!(report.failed.is_empty());

        for w in &report.written {
            assert_eq!(
                w.output,
                out.path().join("poses_npy").join(format!("{}.npy", w.key))
            );
            let array = hava_io::NpyArray::read(&w.output).unwrap();
            assert_eq!(array.dtype(), hava_io::DType::Float32);
            assert_eq!(array.shape(), [w.frames, 3]);
            let values: Vec<[f64; 3]> = array
                .to_f64_vec()
                .unwrap()
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect();
            // float32 of rotation vectors below 1 rad: within 1e-7.
            assert_close(
                &format!("{folder} {}", w.key),
                &values,
                &expected(folder, &format!("{}_smooth", w.key)),
                1e-6,
            );
        }
        let text = report.to_string();
        for u in &report.unmatched {
            assert!(text.contains(&u.path.display().to_string()), "{text}");
        }
        for key in &report.without_track {
            assert!(text.contains(key.as_str()), "{text}");
        }
    }
}

#[test]
fn tolerant_names_are_reported_as_such() {
    let out = tempfile::tempdir().unwrap();
    let report = run(
        &options(
            "rotvec",
            PoseFormat::AxisAngle,
            &fixtures().join("dataset"),
            out.path(),
        ),
        &(),
    )
    .unwrap();
    let kinds: Vec<(String, MatchKind)> = report
        .written
        .iter()
        .map(|w| (w.key.clone(), w.matched))
        .collect();
    assert!(
        kinds.contains(&(
            "FaceTalk_170725_00137_TA_sentence02".into(),
            MatchKind::Tolerant
        )),
        "{kinds:?}"
    );
    assert!(
        kinds.contains(&(
            "FaceTalk_170731_00024_TA_sentence01".into(),
            MatchKind::Exact
        )),
        "{kinds:?}"
    );
    assert!(report.to_string().contains("tolerant name match"));
}

#[test]
fn poses_written_in_place_are_read_by_hava_data() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("dataset");
    copy_tree(&fixtures().join("dataset"), &data);
    let mut o = options("openface", PoseFormat::OpenFace, &data, &data);
    o.plots = PlotMode::PerSequence;
    let report = run(&o, &()).unwrap();
    assert_eq!(report.written.len(), 2);

    let dataset = Dataset::open(&data).unwrap();
    assert!(dataset.problems().is_empty(), "{:?}", dataset.problems());
    let mut with_pose = 0;
    for (i, info) in dataset.sequences().iter().enumerate() {
        let pose = dataset.pose(i).unwrap();
        let Some(track) = pose else {
            assert!(report.without_track.contains(&info.key()));
            continue;
        };
        with_pose += 1;
        assert!(info.has_pose);
        assert_eq!(track.len(), info.frames);
        assert_close(
            &info.key(),
            track.rotvecs(),
            &expected("openface", &format!("{}_smooth", info.key())),
            1e-6,
        );
    }
    assert_eq!(with_pose, 2);
    // One PNG per written sequence.
    for w in &report.written {
        let png = data.join("pose_plots").join(format!("{}.png", w.key));
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", png.display());
    }
    assert_eq!(report.plots.len(), 2);
    // No temporary files are left beside the outputs.
    for entry in std::fs::read_dir(data.join("poses_npy")).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        assert!(name.ends_with(".npy") && !name.starts_with('.'), "{name}");
    }
}

#[test]
fn contact_sheets_tile_every_sequence() {
    let out = tempfile::tempdir().unwrap();
    let mut o = options(
        "deca",
        PoseFormat::Deca,
        &fixtures().join("dataset"),
        out.path(),
    );
    o.plots = PlotMode::ContactSheet;
    let report = run(&o, &()).unwrap();
    assert_eq!(
        report.plots,
        [out.path().join("pose_plots/contact_sheet_001.png")]
    );
    let bytes = std::fs::read(&report.plots[0]).unwrap();
    assert_eq!(&bytes[..4], b"\x89PNG");
    // IHDR: width and height (4 tiles of 480 x 270 in one row).
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert_eq!((width, height), (4 * 480, 270));
}

#[test]
fn a_bad_track_fails_the_run_before_anything_is_written_unless_keep_going() {
    let dir = tempfile::tempdir().unwrap();
    let poses = dir.path().join("poses");
    std::fs::create_dir_all(&poses).unwrap();
    std::fs::copy(
        fixtures().join("tracks/openface/FaceTalk_170731_00024_TA_sentence01.csv"),
        poses.join("FaceTalk_170731_00024_TA_sentence01.csv"),
    )
    .unwrap();
    let bad = poses.join("FaceTalk_170725_00137_TA_sentence01.csv");
    std::fs::copy(fixtures().join("bad/all_invalid.csv"), &bad).unwrap();
    let out = dir.path().join("out");
    let mut o = AugmentOptions::new(
        fixtures().join("dataset"),
        &poses,
        PoseFormat::OpenFace,
        &out,
    );
    o.plots = PlotMode::None;

    let err = run(&o, &()).unwrap_err();
    assert_eq!(err.path(), Some(bad.as_path()), "{err}");
    assert!(
        !out.join("poses_npy").exists(),
        "nothing is written when a track is bad"
    );

    o.keep_going = true;
    let report = run(&o, &()).unwrap();
    assert_eq!(report.written.len(), 1);
    assert_eq!(report.failed.len(), 1);
    assert_eq!(report.failed[0].key, "FaceTalk_170725_00137_TA_sentence01");
    assert!(report.failed[0].error.contains("no valid frame"));
    assert!(
        report
            .without_track
            .contains(&"FaceTalk_170725_00137_TA_sentence01".to_string())
    );
    assert!(report.to_string().contains("failed tracks (1)"));
}

#[test]
fn a_missing_pose_folder_is_an_error_naming_it() {
    let out = tempfile::tempdir().unwrap();
    let poses = fixtures().join("tracks/no_such_folder");
    let o = AugmentOptions::new(
        fixtures().join("dataset"),
        &poses,
        PoseFormat::OpenFace,
        out.path(),
    );
    let err = run(&o, &()).unwrap_err();
    assert!(
        err.to_string().contains(&poses.display().to_string()),
        "{err}"
    );
}

#[test]
fn smoothing_options_are_validated() {
    let o = AugmentOptions::new("d", "p", PoseFormat::OpenFace, "o");
    assert!(o.clone().with_smoothing(1.0, 28).is_err());
    assert!(o.clone().with_smoothing(0.0, 29).is_err());
    let o = o.with_smoothing(2.0, 9).unwrap();
    assert_eq!((o.smoothing.sigma(), o.smoothing.window()), (2.0, 9));
}

#[test]
fn in_place_on_a_vocaset_layout_writes_beside_training_data_files() {
    // hava-data's VOCASET fixture, given as the folder above `training_data/`.
    let source =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/tests/fixtures/datasets/vocaset");
    if !source.is_dir() {
        hava_testkit::skip_optional(&format!("{} not found", source.display()));
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("voca");
    copy_tree(&source, &data.join("training_data"));
    let poses = dir.path().join("poses");
    std::fs::create_dir_all(&poses).unwrap();
    let rotvecs: Vec<f64> = (0..30)
        .flat_map(|i| [0.01 * i as f64, -0.005 * i as f64, 0.02])
        .collect();
    hava_io::npy::write_f64(
        poses.join("FaceTalk_170728_03272_TA_sentence21.npy"),
        &[30, 3],
        &rotvecs,
    )
    .unwrap();

    let mut o = AugmentOptions::new(&data, &poses, PoseFormat::AxisAngle, &data);
    o.import.fps = Some(60.0);
    o.plots = PlotMode::None;
    let report = run(&o, &()).unwrap();
    assert_eq!(report.written.len(), 1);
    assert_eq!(
        report.poses_dir,
        data.join("training_data").join("poses_npy")
    );
    assert_eq!(report.without_track.len(), 5);
    assert!(
        report.to_string().contains("WARNING: track 0.35 s longer"),
        "{report}"
    );

    let dataset = Dataset::open(&data).unwrap();
    let i = dataset
        .find("FaceTalk_170728_03272_TA", "sentence21")
        .unwrap();
    let pose = dataset.pose(i).unwrap().expect("the written pose is found");
    assert_eq!(pose.len(), dataset.info(i).unwrap().frames);
    // What the library computes for that file is what hava-data reads back.
    let conformed = hava_augment::read_track(
        &poses.join("FaceTalk_170728_03272_TA_sentence21.npy"),
        &o.import,
    )
    .unwrap()
    .conform(60.0, pose.len(), &o.smoothing)
    .unwrap();
    assert_close(
        "vocaset pose",
        pose.rotvecs(),
        conformed.smoothed.rotvecs(),
        1e-6,
    );
}
