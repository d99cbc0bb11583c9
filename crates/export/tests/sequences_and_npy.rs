//! OBJ / PLY sequences read back with hava-mesh and npy arrays read back with hava-io must
//! equal the animation's posed frames exactly; writes are atomic and errors name the file.

mod common;

use std::path::Path;

use common::{face_motion, head_pose, sphere};
use hava_export::{
    Animation, InMemoryFrames, NpyFrames, NpyStreamWriter, SequenceOptions, frame_file_name,
    write_npy_arrays, write_obj_sequence, write_ply_sequence,
};
use hava_mesh::Mesh;

const FPS: f64 = 60.0;

fn posed_frames(animation: &Animation) -> Vec<Vec<[f32; 3]>> {
    (0..animation.frame_count())
        .map(|t| {
            let mut v = vec![[0f32; 3]; animation.vertex_count()];
            animation.posed_frame(t, &mut v).unwrap();
            v
        })
        .collect()
}

/// Names in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn obj_and_ply_sequences_read_back_equal_the_posed_frames() {
    let template = sphere(8, 12, true);
    let frames = face_motion(&template, 23, 1e-4, 1);
    let pose = head_pose(&template, 23, FPS, true);
    let animation = Animation::new(&template, &frames, FPS)
        .unwrap()
        .with_pose(&pose)
        .unwrap();
    let expected = posed_frames(&animation);
    // The pose really moved the vertices, so a writer ignoring it would fail.
    assert_ne!(
        expected[5],
        frames.vertices()[5 * template.num_vertices()..][..template.num_vertices()]
    );
    let dir = tempfile::tempdir().unwrap();
    for (extension, threads) in [("obj", 0), ("ply", 3)] {
        let out = dir.path().join(extension);
        let options = SequenceOptions {
            threads,
            ..SequenceOptions::default()
        };
        let report = if extension == "obj" {
            write_obj_sequence(&animation, &out, &options).unwrap()
        } else {
            write_ply_sequence(&animation, &out, &options).unwrap()
        };
        assert_eq!(report.files, 23);
        assert_eq!(report.first, out.join(format!("00000.{extension}")));
        assert_eq!(report.last, out.join(format!("00022.{extension}")));
        let names = listing(&out);
        let wanted: Vec<String> = (0..23).map(|i| frame_file_name(i, 23, extension)).collect();
        assert_eq!(names, wanted, "exactly the frame files, no temporary files");
        for (t, frame) in expected.iter().enumerate() {
            let mesh = Mesh::load(out.join(&wanted[t])).unwrap();
            assert_eq!(&mesh.vertices, frame, "{extension} frame {t}");
            assert_eq!(mesh.faces, template.faces);
            if extension == "obj" {
                assert_eq!(mesh.uvs, template.uvs, "OBJ keeps the template's UVs");
            }
        }
    }
}

/// Values whose shortest text is awkward (exponents either way, subnormals, negative
/// zero, the largest finite f32) read back from OBJ bit for bit.
#[test]
fn obj_coordinates_read_back_bit_for_bit_whatever_their_size() {
    let template = sphere(4, 6, false);
    let n = template.num_vertices();
    let awkward = [
        1e-30f32,
        -3.4028235e38,
        -0.0,
        1e-40,
        123456790.0,
        0.1,
        -7.0e-5,
        1.0,
        f32::MIN_POSITIVE,
        16777217.0,
    ];
    let vertices: Vec<[f32; 3]> = (0..n)
        .map(|v| [0, 1, 2].map(|k| awkward[(3 * v + k) % awkward.len()]))
        .collect();
    let frames = InMemoryFrames::new(vertices.clone(), n).unwrap();
    let animation = Animation::new(&template, &frames, FPS).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("obj");
    write_obj_sequence(&animation, &out, &SequenceOptions::default()).unwrap();
    let read = Mesh::load(out.join("00000.obj")).unwrap();
    let bits =
        |vs: &[[f32; 3]]| -> Vec<[u32; 3]> { vs.iter().map(|p| p.map(f32::to_bits)).collect() };
    assert_eq!(bits(&read.vertices), bits(&vertices));
}

#[test]
fn sequence_errors_name_the_file_and_leave_no_temporary_files() {
    let template = sphere(4, 6, false);
    let mut vertices = face_motion(&template, 4, 0.0, 2).vertices().to_vec();
    let n = template.num_vertices();
    vertices[2 * n + 5][0] = f32::INFINITY;
    let frames = InMemoryFrames::new(vertices, n).unwrap();
    let animation = Animation::new(&template, &frames, FPS).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let options = SequenceOptions {
        threads: 1,
        ..SequenceOptions::default()
    };
    let message = write_obj_sequence(&animation, dir.path(), &options)
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("00002.obj") && message.contains("vertex 5"),
        "{message}"
    );
    assert_eq!(listing(dir.path()), ["00000.obj", "00001.obj"]);

    // A folder that cannot be created: a file is in the way.
    let blocker = dir.path().join("blocker");
    std::fs::write(&blocker, b"x").unwrap();
    let good = face_motion(&template, 2, 0.0, 3);
    let animation = Animation::new(&template, &good, FPS).unwrap();
    let message = write_ply_sequence(&animation, &blocker.join("seq"), &options)
        .unwrap_err()
        .to_string();
    assert!(message.contains("blocker"), "{message}");
}

#[test]
fn npy_arrays_read_back_equal_the_posed_frames_and_the_pose() {
    let template = sphere(6, 10, false);
    let frames = face_motion(&template, 17, 1e-4, 4);
    let pose = head_pose(&template, 17, FPS, true);
    let animation = Animation::new(&template, &frames, FPS)
        .unwrap()
        .with_pose(&pose)
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let report = write_npy_arrays(&animation, dir.path()).unwrap();
    assert_eq!(listing(dir.path()), ["pose.npy", "vertices.npy"]);
    let vertices = hava_io::NpyArray::read(&report.vertices).unwrap();
    let n = template.num_vertices();
    assert_eq!(vertices.shape(), [17, n, 3]);
    let expected: Vec<f32> = posed_frames(&animation).concat().into_flattened();
    assert_eq!(vertices.as_f32_slice().unwrap(), expected.as_slice());
    let pose_array = hava_io::NpyArray::read(report.pose.unwrap()).unwrap();
    assert_eq!(pose_array.shape(), [17, 3]);
    let rotvecs: Vec<f32> = pose.track.rotvecs_f32().into_iter().flatten().collect();
    assert_eq!(pose_array.as_f32_slice().unwrap(), rotvecs.as_slice());

    // Without a pose only vertices.npy is written.
    let unposed = Animation::new(&template, &frames, FPS).unwrap();
    let other = tempfile::tempdir().unwrap();
    let report = write_npy_arrays(&unposed, other.path()).unwrap();
    assert!(report.pose.is_none());
    assert_eq!(listing(other.path()), ["vertices.npy"]);
}

#[test]
fn an_animation_read_from_a_streamed_npy_exports_the_same_frames() {
    let template = sphere(6, 10, false);
    let frames = face_motion(&template, 12, 1e-4, 5);
    let n = template.num_vertices();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("face.npy");
    let mut writer = NpyStreamWriter::create(&path, &[12, n, 3]).unwrap();
    for t in 0..12 {
        assert!(!path.exists(), "nothing under the final name before finish");
        writer
            .write_frame(frames.vertices()[t * n..(t + 1) * n].as_flattened())
            .unwrap();
    }
    writer.finish().unwrap();
    let mapped = NpyFrames::open(&path).unwrap();
    let from_file = Animation::new(&template, &mapped, FPS).unwrap();
    let from_memory = Animation::new(&template, &frames, FPS).unwrap();
    assert_eq!(posed_frames(&from_file), posed_frames(&from_memory));
}

#[test]
fn an_unfinished_or_overfull_stream_leaves_nothing_and_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.npy");
    let mut writer = NpyStreamWriter::create(&path, &[3, 2, 3]).unwrap();
    writer.write_frame(&[0.0; 6]).unwrap();
    let message = writer.write_frame(&[0.0; 5]).unwrap_err().to_string();
    assert!(
        message.contains("v.npy") && message.contains("5 values"),
        "{message}"
    );
    let message = writer.finish().unwrap_err().to_string();
    assert!(
        message.contains("v.npy") && message.contains("1 of the 3"),
        "{message}"
    );
    assert!(listing(dir.path()).is_empty(), "{:?}", listing(dir.path()));

    let mut writer = NpyStreamWriter::create(&path, &[1, 2]).unwrap();
    writer.write_frame(&[1.0, 2.0]).unwrap();
    assert!(writer.write_frame(&[1.0, 2.0]).is_err());
    drop(writer);
    assert!(listing(dir.path()).is_empty());

    let message = NpyStreamWriter::create(dir.path().join("no/dir/x.npy"), &[1, 3])
        .err()
        .unwrap()
        .to_string();
    assert!(message.contains("x.npy"), "{message}");

    // A file that is not (T, N, 3) is refused by NpyFrames with its name.
    let flat = dir.path().join("flat.npy");
    hava_io::npy::write_f32(&flat, &[2, 3], &[0.0; 6]).unwrap();
    let message = NpyFrames::open(&flat).err().unwrap().to_string();
    assert!(
        message.contains("flat.npy") && message.contains("shape"),
        "{message}"
    );
}

#[test]
fn inconsistent_animations_are_refused() {
    let template = sphere(4, 6, false);
    let frames = face_motion(&template, 5, 0.0, 6);
    assert!(Animation::new(&template, &frames, 0.0).is_err());
    assert!(Animation::new(&template, &frames, f64::NAN).is_err());
    let other = sphere(5, 6, false);
    assert!(Animation::new(&other, &frames, FPS).is_err());
    let short_pose = head_pose(&template, 4, FPS, true);
    let animation = Animation::new(&template, &frames, FPS).unwrap();
    let message = animation.with_pose(&short_pose).err().unwrap().to_string();
    assert!(message.contains("4 frames"), "{message}");
    let slow_pose = head_pose(&template, 5, 30.0, false);
    let animation = Animation::new(&template, &frames, FPS).unwrap();
    assert!(animation.with_pose(&slow_pose).is_err());
}
