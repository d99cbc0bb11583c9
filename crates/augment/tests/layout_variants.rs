//! DECA/EMOCA and MediaPipe files laid out as other versions of those tools write them,
//! derived from the fixtures, import to the same scipy references.

mod common;

use common::{assert_close, expected, fixtures, import_options};
use hava_augment::{PoseFormat, read_track};
use hava_pose::GaussianSmoothing;

#[test]
fn emoca_per_frame_folders_read_like_deca_per_frame_files() {
    let key = "FaceTalk_170725_00137_TA_sentence01";
    let source = fixtures().join("tracks/deca").join(key);
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join(key);
    for entry in std::fs::read_dir(&source).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        // EMOCA: <frame>_<face>/pose.npy beside other codes.
        if let Some(frame) = name.strip_suffix("_pose.npy") {
            let folder = seq.join(format!("{frame}_000"));
            std::fs::create_dir_all(&folder).unwrap();
            std::fs::copy(&path, folder.join("pose.npy")).unwrap();
            std::fs::write(folder.join("exp.npy"), b"not read").unwrap();
        }
    }
    let options = import_options("deca", PoseFormat::Deca);
    let imported = read_track(&seq, &options).unwrap();
    assert_eq!(imported.repaired.missing, 2);
    let conformed = imported
        .conform(60.0, 90, &GaussianSmoothing::paper())
        .unwrap();
    assert_close(
        "EMOCA folders",
        conformed.smoothed.rotvecs(),
        &expected("deca", &format!("{key}_smooth")),
        1e-9,
    );
}

#[test]
fn a_per_frame_file_of_the_wrong_size_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    std::fs::create_dir_all(&seq).unwrap();
    hava_io::npy::write_f32(seq.join("000001_pose.npy"), &[1, 6], &[0.0; 6]).unwrap();
    let bad = seq.join("000002_pose.npy");
    hava_io::npy::write_f32(&bad, &[1, 5], &[0.0; 5]).unwrap();
    let options = import_options("deca", PoseFormat::Deca);
    let message = read_track(&seq, &options).unwrap_err().to_string();
    assert!(message.starts_with(&bad.display().to_string()), "{message}");
    assert!(message.contains("expected 6 (or 3)"), "{message}");

    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let message = read_track(&empty, &options).unwrap_err().to_string();
    assert!(message.contains("no per-frame pose files"), "{message}");
}

#[test]
fn an_all_zero_mediapipe_matrix_is_a_missing_frame() {
    let key = "FaceTalk_170725_00137_TA_sentence03";
    let array = hava_io::NpyArray::read(
        fixtures()
            .join("tracks/mediapipe")
            .join(format!("{key}.npy")),
    )
    .unwrap();
    // The fixture's frame 10 is NaN (no face); write it as zeros instead.
    let values: Vec<f32> = array
        .to_f32_vec()
        .unwrap()
        .into_iter()
        .enumerate()
        .map(|(i, v)| if i / 16 == 10 { 0.0 } else { v })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("{key}.npy"));
    hava_io::npy::write_f32(&path, array.shape(), &values).unwrap();
    let imported = read_track(&path, &import_options("mediapipe", PoseFormat::MediaPipe)).unwrap();
    assert_eq!(
        (imported.repaired.missing, imported.repaired.non_finite),
        (1, 0)
    );
    let conformed = imported
        .conform(60.0, 66, &GaussianSmoothing::paper())
        .unwrap();
    assert_close(
        "zero matrix",
        conformed.smoothed.rotvecs(),
        &expected("mediapipe", &format!("{key}_smooth")),
        1e-9,
    );
}
