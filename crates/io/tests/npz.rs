//! `.npz` reading (archives numpy's savez / savez_compressed wrote) and writing.

use std::path::{Path, PathBuf};

use hava_io::npz::{self, NpzCompression, NpzReader};
use hava_io::{ArrayData, NpyArray};
use serde_json::Value;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/python_files")
}

fn manifest() -> Value {
    serde_json::from_str(&std::fs::read_to_string(fixtures().join("manifest.json")).unwrap())
        .unwrap()
}

/// Compares an array with numpy's description of it (shape, dtype, C-order values as f64;
/// the fixtures' integers are small enough to be exact in f64).
fn assert_matches(label: &str, array: &NpyArray, expected: &Value) {
    let shape: Vec<usize> = expected["shape"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(array.shape(), shape.as_slice(), "{label}: shape");
    assert_eq!(
        array.dtype().name(),
        expected["dtype"].as_str().unwrap(),
        "{label}: dtype"
    );
    let want: Vec<f64> = expected["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(array.to_f64_vec().unwrap(), want, "{label}: values");
}

#[test]
fn reads_savez_and_savez_compressed_archives() {
    let m = manifest();
    for archive in ["stored", "compressed", "positional"] {
        let expected = &m["npz"][archive];
        let path = fixtures().join(format!("npz/{archive}.npz"));
        let mut reader = NpzReader::open(&path).unwrap();
        let order: Vec<String> = expected["_order"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .collect();
        assert_eq!(
            reader.names(),
            order.as_slice(),
            "{archive}: names in archive order"
        );
        for name in &order {
            let array = reader.read(name).unwrap();
            assert_matches(
                &format!("{archive}/{name}"),
                &array,
                &expected[name.as_str()],
            );
        }
        let all = npz::read(&path).unwrap();
        assert_eq!(all.len(), order.len());
        assert_eq!(reader.read("verts.npy").is_ok(), archive != "positional");
    }
}

#[test]
fn fortran_member_keeps_its_order_flag() {
    let mut reader = NpzReader::open(fixtures().join("npz/compressed.npz")).unwrap();
    assert!(reader.read("fortran").unwrap().fortran_order());
}

#[test]
fn write_then_read_round_trips_both_compressions() {
    let dir = tempfile::tempdir().unwrap();
    let originals = npz::read(fixtures().join("npz/stored.npz")).unwrap();
    for compression in [NpzCompression::Stored, NpzCompression::Deflated] {
        let out = dir.path().join(format!("{compression:?}.npz"));
        npz::write(
            &out,
            originals.iter().map(|(n, a)| (n.as_str(), a)),
            compression,
        )
        .unwrap();
        let back = npz::read(&out).unwrap();
        assert_eq!(back.len(), originals.len());
        for ((n1, a1), (n2, a2)) in originals.iter().zip(&back) {
            assert_eq!(n1, n2);
            assert_eq!(a1.shape(), a2.shape());
            assert_eq!(a1.data(), a2.data());
            assert_eq!(a1.fortran_order(), a2.fortran_order());
        }
    }
    // Zeros compress, so the deflated archive must be smaller than the stored one.
    let zeros = NpyArray::new(vec![1000], ArrayData::Float64(vec![0.0; 1000]), false).unwrap();
    let stored = dir.path().join("z_stored.npz");
    let deflated = dir.path().join("z_deflated.npz");
    npz::write(&stored, [("z", &zeros)], NpzCompression::Stored).unwrap();
    npz::write(&deflated, [("z", &zeros)], NpzCompression::Deflated).unwrap();
    let size = |p: &Path| std::fs::metadata(p).unwrap().len();
    assert!(size(&deflated) * 4 < size(&stored), "deflate compresses");
    let err = npz::write(
        &stored,
        [("z", &zeros), ("z.npy", &zeros)],
        NpzCompression::Stored,
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("z_stored.npz") && err.contains("twice"),
        "{err}"
    );
}

#[test]
fn bad_archives_and_missing_members_are_clear_errors() {
    for name in ["truncated.npz", "not_a_zip.npz"] {
        let path = fixtures().join("bad").join(name);
        let err = npz::read(&path).unwrap_err().to_string();
        assert!(err.contains(name) && err.contains("npz"), "{err}");
    }
    let mut reader = NpzReader::open(fixtures().join("npz/stored.npz")).unwrap();
    let err = reader.read("nope").unwrap_err().to_string();
    assert!(
        err.contains("stored.npz") && err.contains("\"nope\"") && err.contains("verts"),
        "{err}"
    );
}
