//! arkit.json round trip and the Live Link Face CSV layout (column names and order as
//! Unreal's EARFaceBlendShape enum, 61 values per frame), and bad files refused by name.

use hava_arkit::{ARKIT_COUNT, ArkitTrack, arkit_index};

fn track() -> ArkitTrack {
    let weights = (0..75)
        .map(|t| {
            let mut w = [0.0f32; ARKIT_COUNT];
            w[arkit_index("jawOpen").unwrap()] = (t as f32 * 0.1).sin().abs();
            w[arkit_index("mouthSmileLeft").unwrap()] = 0.25;
            w
        })
        .collect();
    let rotation = (0..75).map(|t| [0.01 * t as f32, -0.02, 0.005]).collect();
    ArkitTrack {
        fps: 30.0,
        weights,
        head_rotation: Some(rotation),
    }
}

#[test]
fn json_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("arkit.json");
    let t = track();
    t.write_json(&path).unwrap();
    assert_eq!(ArkitTrack::read_json(&path).unwrap(), t);
}

#[test]
fn csv_has_live_link_faces_layout() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("arkit.csv");
    track().write_live_link_csv(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 2 + 61);
    assert_eq!(
        &header[..4],
        [
            "Timecode",
            "BlendShapeCount",
            "EyeBlinkLeft",
            "EyeLookDownLeft"
        ]
    );
    // Unreal's enum: JawForward 14, JawLeft 15, JawRight 16, JawOpen 17, TongueOut 51, HeadYaw 52.
    assert_eq!(header[2 + 14], "JawForward");
    assert_eq!(header[2 + 17], "JawOpen");
    assert_eq!(header[2 + 43], "BrowInnerUp");
    assert_eq!(header[2 + 51], "TongueOut");
    assert_eq!(
        &header[2 + 52..2 + 55],
        ["HeadYaw", "HeadPitch", "HeadRoll"]
    );
    assert_eq!(header[2 + 60], "RightEyeRoll");
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 75);
    assert!(rows.iter().all(|r| r.len() == header.len() && r[1] == "61"));
    assert_eq!(rows[0][0], "00:00:00:00.000");
    assert_eq!(rows[31][0], "00:00:01:01.000");
    let smile: f32 = rows[10][2 + 23].parse().unwrap();
    assert_eq!(smile, 0.25);
    let yaw: f32 = rows[10][2 + 52].parse().unwrap();
    assert!((yaw - 0.1).abs() < 1e-6);
}

#[test]
fn bad_tracks_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("arkit.json");
    std::fs::write(&path, b"{\"format\": \"hava-arkit\", \"version\": 1").unwrap();
    let err = ArkitTrack::read_json(&path).unwrap_err().to_string();
    assert!(err.contains("arkit.json"), "{err}");
    std::fs::write(
        &path,
        br#"{"format":"hava-arkit","version":1,"fps":30,"names":["jawOpen","noSuchShape"],"weights":[[0.1,0.2]]}"#,
    )
    .unwrap();
    let err = ArkitTrack::read_json(&path).unwrap_err().to_string();
    assert!(err.contains("noSuchShape"), "{err}");
    let mut t = track();
    t.fps = 0.0;
    assert!(t.write_json(&path).is_err());
    let mut t = track();
    t.head_rotation.as_mut().unwrap().pop();
    assert!(t.write_live_link_csv(&dir.path().join("x.csv")).is_err());
}
