//! Bad files give one clear error naming the file (and line where there is one): never a
//! panic, a hang, or an allocation of whatever a header claims.

mod common;

use std::path::{Path, PathBuf};

use common::fixture;
use hava_mesh::{Mesh, MeshError};

fn write_temp(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// Loads `bytes` saved as `name`; returns the error text, which must name the file.
fn load_error(name: &str, bytes: &[u8]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = write_temp(dir.path(), name, bytes);
    let err = Mesh::load(&path).expect_err("bad input must not load");
    let text = err.to_string();
    assert!(
        text.contains(&path.display().to_string()),
        "error does not name the file: {text}"
    );
    assert!(!text.contains('\n'), "error is not one line: {text}");
    text
}

const TRIANGLE_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

#[test]
fn obj_empty_file() {
    let text = load_error("empty.obj", b"");
    assert!(text.contains("no vertices"), "{text}");
    let text = load_error("comments.obj", b"# only a comment\n\n");
    assert!(text.contains("no vertices"), "{text}");
}

#[test]
fn obj_without_faces() {
    let text = load_error("points.obj", b"v 0 0 0\nv 1 0 0\n");
    assert!(text.contains("no faces"), "{text}");
}

#[test]
fn obj_out_of_range_index_names_the_line() {
    let text = load_error("range.obj", format!("{TRIANGLE_OBJ}f 1 2 4\n").as_bytes());
    assert!(text.contains(":5:") && text.contains("vertex 4"), "{text}");
    let text = load_error("relative.obj", b"v 0 0 0\nv 1 0 0\nf -1 -2 -3\n");
    assert!(text.contains(":3:") && text.contains("-3"), "{text}");
    let text = load_error("zero.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
    assert!(text.contains(":4:") && text.contains("index 0"), "{text}");
    let text = load_error(
        "vt.obj",
        format!("{TRIANGLE_OBJ}vt 0 0\nf 1/1 2/1 3/2\n").as_bytes(),
    );
    assert!(
        text.contains(":6:") && text.contains("texture coordinate 2"),
        "{text}"
    );
}

#[test]
fn obj_non_finite_coordinates_name_the_line() {
    for bad in ["nan", "inf", "-infinity", "1e39"] {
        let file = format!("v 0 0 0\nv 1 {bad} 0\nv 0 1 0\nf 1 2 3\n");
        let text = load_error("nan.obj", file.as_bytes());
        assert!(
            text.contains(":2:") && text.contains("finite"),
            "{bad}: {text}"
        );
    }
}

#[test]
fn obj_malformed_lines() {
    let text = load_error("short.obj", b"v 0 0\n");
    assert!(
        text.contains(":1:") && text.contains("2 components"),
        "{text}"
    );
    let text = load_error("word.obj", b"v 0 zero 0\n");
    assert!(text.contains(":1:") && text.contains("`zero`"), "{text}");
    let text = load_error(
        "twocorners.obj",
        format!("{TRIANGLE_OBJ}f 1 2\n").as_bytes(),
    );
    assert!(
        text.contains(":5:") && text.contains("at least 3"),
        "{text}"
    );
    let text = load_error(
        "corner.obj",
        format!("{TRIANGLE_OBJ}f 1/2/3/4 2 3\n").as_bytes(),
    );
    assert!(text.contains(":5:"), "{text}");
}

#[test]
fn obj_binary_garbage_fails_on_the_first_line() {
    let garbage: Vec<u8> = (0..4096u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    let text = load_error("garbage.obj", &garbage);
    assert!(
        text.contains(":1:") && text.contains("unknown OBJ statement"),
        "{text}"
    );
    let text = load_error("latin1.obj", b"v 0 0 \xe9\xff 0\n");
    assert!(text.contains(":1:"), "{text}");
}

#[test]
fn obj_non_utf8_comments_and_group_names_are_fine() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = b"# caf\xe9\n".to_vec();
    bytes.extend_from_slice(TRIANGLE_OBJ.as_bytes());
    bytes.extend_from_slice(b"g t\xeate\n");
    let path = write_temp(dir.path(), "latin1_comment.obj", &bytes);
    assert_eq!(Mesh::load(&path).unwrap().num_faces(), 1);
}

/// A valid little-endian PLY triangle pair, built by hand so each test can break one part.
fn ply_bytes(header_counts: (&str, &str), body: &[u8]) -> Vec<u8> {
    let mut bytes = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\n\
         property float y\nproperty float z\nelement face {}\n\
         property list uchar int vertex_indices\nend_header\n",
        header_counts.0, header_counts.1
    )
    .into_bytes();
    bytes.extend_from_slice(body);
    bytes
}

fn ply_body(vertices: &[[f32; 3]], faces: &[[i32; 3]]) -> Vec<u8> {
    let mut body = Vec::new();
    for v in vertices {
        for c in v {
            body.extend(c.to_le_bytes());
        }
    }
    for f in faces {
        body.push(3);
        for i in f {
            body.extend(i.to_le_bytes());
        }
    }
    body
}

const QUAD: [[f32; 3]; 4] = [[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]];

#[test]
fn ply_hand_built_control_loads() {
    let dir = tempfile::tempdir().unwrap();
    let body = ply_body(&QUAD, &[[0, 1, 2], [0, 2, 3]]);
    let path = write_temp(dir.path(), "ok.ply", &ply_bytes(("4", "2"), &body));
    assert_eq!(Mesh::load(&path).unwrap().faces, vec![[0, 1, 2], [0, 2, 3]]);
}

#[test]
fn ply_empty_and_not_ply() {
    let text = load_error("empty.ply", b"");
    assert!(text.contains("empty file"), "{text}");
    let text = load_error("text.ply", b"hello world\nend_header\n");
    assert!(text.contains("not a PLY file"), "{text}");
    let text = load_error("noend.ply", b"ply\nformat ascii 1.0\nelement vertex 3\n");
    assert!(text.contains("end_header"), "{text}");
}

#[test]
fn ply_truncated_binary_body() {
    let body = ply_body(&QUAD, &[[0, 1, 2], [0, 2, 3]]);
    for cut in [0, 1, 20, body.len() - 13, body.len() - 1] {
        let text = load_error("truncated.ply", &ply_bytes(("4", "2"), &body[..cut]));
        assert!(
            text.contains("truncated"),
            "cut at {cut} of {}: {text}",
            body.len()
        );
    }
    // Truncating a real plyfile fixture anywhere in its body also fails cleanly.
    let real = std::fs::read(fixture("ply_binary_big_endian_f8_u4u2_vertex_indices.ply")).unwrap();
    let header_end = real.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    for cut in (header_end..real.len()).step_by(7) {
        load_error("truncated_real.ply", &real[..cut]);
    }
}

#[test]
fn ply_absurd_header_counts_fail_fast_without_allocating() {
    let body = ply_body(&QUAD, &[[0, 1, 2]]);
    let start = std::time::Instant::now();
    for counts in [
        ("1000000000000", "1"),
        ("4", "1000000000000"),
        ("18446744073709551615", "1"),
    ] {
        let text = load_error("huge.ply", &ply_bytes(counts, &body));
        assert!(text.contains("bytes follow the header"), "{text}");
    }
    let ascii = b"ply\nformat ascii 1.0\nelement vertex 1000000000000\nproperty float x\n\
                  property float y\nproperty float z\nelement face 0\n\
                  property list uchar int vertex_indices\nend_header\n0 0 0\n";
    let text = load_error("huge_ascii.ply", ascii);
    assert!(text.contains("bytes follow the header"), "{text}");
    // A list claiming 2^32 - 1 items in a small file.
    let header = String::from_utf8(ply_bytes(("4", "1"), &[])).unwrap();
    let mut with_list = header
        .replace("list uchar int", "list uint int")
        .into_bytes();
    with_list.extend(ply_body(&QUAD, &[]));
    with_list.extend(u32::MAX.to_le_bytes());
    with_list.extend([0u8; 12]);
    let text = load_error("huge_list.ply", &with_list);
    assert!(text.contains("truncated"), "{text}");
    assert!(
        start.elapsed().as_secs_f64() < 1.0,
        "took {:?}",
        start.elapsed()
    );
}

#[test]
fn ply_element_without_properties_is_rejected() {
    let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement junk 1000000\n".to_vec();
    bytes.extend(&ply_bytes(("4", "1"), &ply_body(&QUAD, &[[0, 1, 2]]))[36..]);
    let text = load_error("noprops.ply", &bytes);
    assert!(text.contains("no properties"), "{text}");
}

#[test]
fn ply_out_of_range_and_negative_indices() {
    let text = load_error(
        "range.ply",
        &ply_bytes(("4", "1"), &ply_body(&QUAD, &[[0, 1, 4]])),
    );
    assert!(
        text.contains("face 0 of 1") && text.contains("vertex 4"),
        "{text}"
    );
    let text = load_error(
        "neg.ply",
        &ply_bytes(("4", "1"), &ply_body(&QUAD, &[[0, -1, 2]])),
    );
    assert!(text.contains("vertex -1"), "{text}");
}

#[test]
fn ply_non_finite_coordinates() {
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut vertices = QUAD;
        vertices[2][1] = bad;
        let text = load_error(
            "nan.ply",
            &ply_bytes(("4", "1"), &ply_body(&vertices, &[[0, 1, 2]])),
        );
        assert!(
            text.contains("vertex 2 of 4") && text.contains("finite"),
            "{text}"
        );
    }
    let ascii = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\n\
                  property double z\nelement face 1\nproperty list uchar int vertex_indices\n\
                  end_header\n0 0 0\n1 1e300 0\n0 1 0\n3 0 1 2\n";
    let text = load_error("overflow.ply", ascii);
    assert!(
        text.contains("vertex 1 of 3") && text.contains("finite"),
        "{text}"
    );
}

#[test]
fn ply_header_errors_name_the_line() {
    let text = load_error(
        "type.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n",
    );
    assert!(text.contains(":4:") && text.contains("`quad`"), "{text}");
    let text = load_error(
        "fmt.ply",
        b"ply\nformat binary_middle_endian 1.0\nend_header\n",
    );
    assert!(text.contains(":2:"), "{text}");
    let text = load_error(
        "prop.ply",
        b"ply\nformat ascii 1.0\nproperty float x\nend_header\n",
    );
    assert!(
        text.contains(":3:") && text.contains("before any"),
        "{text}"
    );
    let text = load_error(
        "nox.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nelement face 0\n\
          property list uchar int vertex_indices\nend_header\n0\n",
    );
    assert!(
        text.contains(":3:") && text.contains("no property `x`"),
        "{text}"
    );
}

#[test]
fn ply_garbage_and_non_utf8() {
    let garbage: Vec<u8> = (0..4096u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 11) as u8)
        .collect();
    let text = load_error("garbage.ply", &garbage);
    assert!(text.contains("not a PLY file"), "{text}");
    let mut bytes = b"ply\nformat ascii 1.0\ncomment ok\nelement vertex 3\n\xff\xfe\n".to_vec();
    bytes.extend(b"end_header\n");
    let text = load_error("latin1.ply", &bytes);
    assert!(text.contains(":5:"), "{text}");
    let ascii = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                  property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
                  end_header\n0 0 0\n1 0 0\n0 \xff 0\n3 0 1 2\n";
    let text = load_error("ascii_garbage.ply", ascii);
    assert!(text.contains("line 12"), "{text}");
}

#[test]
fn unknown_extension_and_missing_file() {
    let err = Mesh::load("head.stl").unwrap_err();
    assert!(
        matches!(err, MeshError::UnsupportedExtension { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("head.stl"));
    let err = Mesh::load("/nonexistent/dir/head.obj").unwrap_err();
    assert!(matches!(err, MeshError::Io { .. }), "{err}");
    assert!(err.to_string().contains("/nonexistent/dir/head.obj"));
}

#[test]
fn writers_refuse_invalid_meshes_and_leave_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = Mesh {
        vertices: vec![[0.0; 3]; 3],
        faces: vec![[0, 1, 3]],
        uvs: None,
        normals: None,
    };
    for name in ["bad.obj", "bad.ply"] {
        let path = dir.path().join(name);
        let err = mesh.save(&path).unwrap_err();
        assert!(
            err.to_string().contains(name) && err.to_string().contains("vertex 3"),
            "{err}"
        );
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    assert!(Mesh::new(vec![[f32::NAN, 0.0, 0.0]; 3], vec![[0, 1, 2]]).is_err());
}
