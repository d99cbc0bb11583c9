//! The tracker's seed frames are worth starting from: in each the detector finds the face
//! and the landmark model runs, so the fuzzer mutates frames that reach the whole pipeline
//! rather than ones it leaves at the detector.

#[test]
fn every_video_frame_seed_shows_a_face_the_tracker_finds() {
    let dir = hava_fuzz::seeds::repo().join("fuzz/corpus/video_frames");
    let mut seeds: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("seed-"))
        })
        .collect();
    seeds.sort();
    assert!(!seeds.is_empty(), "{}: no seeds", dir.display());
    for path in seeds {
        let data = std::fs::read(&path).unwrap();
        let (frame, tracking) = hava_fuzz::targets::video_frame(&data).unwrap();
        let options = hava_track::TrackerOptions {
            tracking,
            ..hava_track::TrackerOptions::default()
        };
        let mut tracker = hava_track::Tracker::new(hava_fuzz::targets::face_models(), options);
        let face = tracker.process(&frame, 0).unwrap();
        assert!(face.is_some(), "{}: no face found", path.display());
    }
}
