//! `.npy` reading, writing and memory mapping, checked against files numpy wrote
//! (scripts/fixtures/python_files.py) and the values numpy reported for them.

use std::path::{Path, PathBuf};

use hava_io::npy::{self, ArrayData, NpyArray, NpyMmap};
use serde_json::Value;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/python_files")
}

fn manifest() -> Value {
    let text = std::fs::read_to_string(fixtures().join("manifest.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Asserts that the array's values, in C order, are exactly the ones numpy listed.
fn assert_values(name: &str, array: &NpyArray, expected: &[Value]) {
    let c = array.clone().into_c_order();
    assert_eq!(c.len(), expected.len(), "{name}: element count");
    macro_rules! check {
        ($v:expr, $conv:expr) => {
            for (i, (got, want)) in $v.iter().zip(expected).enumerate() {
                let want =
                    $conv(want).unwrap_or_else(|| panic!("{name}: bad manifest value {want}"));
                assert!(
                    *got == want,
                    "{name}[{i}]: got {got:?}, numpy says {want:?}"
                );
            }
        };
    }
    match c.data() {
        ArrayData::Bool(v) => check!(v, |w: &Value| w.as_i64().map(|x| x != 0)),
        ArrayData::Int8(v) => check!(v, |w: &Value| w.as_i64().map(|x| x as i8)),
        ArrayData::Int16(v) => check!(v, |w: &Value| w.as_i64().map(|x| x as i16)),
        ArrayData::Int32(v) => check!(v, |w: &Value| w.as_i64().map(|x| x as i32)),
        ArrayData::Int64(v) => check!(v, |w: &Value| w.as_i64()),
        ArrayData::UInt8(v) => check!(v, |w: &Value| w.as_u64().map(|x| x as u8)),
        ArrayData::UInt16(v) => check!(v, |w: &Value| w.as_u64().map(|x| x as u16)),
        ArrayData::UInt32(v) => check!(v, |w: &Value| w.as_u64().map(|x| x as u32)),
        ArrayData::UInt64(v) => check!(v, |w: &Value| w.as_u64()),
        ArrayData::Float32(v) => check!(v, |w: &Value| w.as_f64().map(|x| x as f32)),
        ArrayData::Float64(v) => check!(v, |w: &Value| w.as_f64()),
    }
}

fn npy_entries() -> Vec<(String, Value)> {
    let m = manifest();
    let entries = m["npy"].as_object().unwrap();
    assert!(entries.len() > 40, "manifest lists the numpy-written files");
    entries
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect()
}

#[test]
fn reads_every_numpy_written_file_exactly() {
    for (name, entry) in npy_entries() {
        let path = fixtures().join("npy").join(format!("{name}.npy"));
        let array = NpyArray::read(&path).unwrap_or_else(|e| panic!("{e}"));
        let shape: Vec<usize> = entry["shape"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d.as_u64().unwrap() as usize)
            .collect();
        assert_eq!(array.shape(), shape.as_slice(), "{name}: shape");
        assert_eq!(
            array.dtype().name(),
            entry["dtype"].as_str().unwrap(),
            "{name}: dtype"
        );
        assert_eq!(
            array.fortran_order(),
            entry["fortran_order"].as_bool().unwrap(),
            "{name}: fortran_order"
        );
        assert_values(&name, &array, entry["values"].as_array().unwrap());
    }
}

#[test]
fn float_conversions_follow_c_order() {
    for (name, entry) in npy_entries() {
        let path = fixtures().join("npy").join(format!("{name}.npy"));
        let array = NpyArray::read(&path).unwrap();
        let values = entry["values"].as_array().unwrap();
        if array.dtype() == hava_io::DType::UInt64 || array.dtype() == hava_io::DType::Int64 {
            // Exactness of 64-bit integers is checked by to_i64 / data(); f64 rounds them.
            continue;
        }
        let as_f64 = array.to_f64_vec().unwrap();
        let as_f32 = array.to_f32_vec().unwrap();
        for (i, want) in values.iter().enumerate() {
            let want = want.as_f64().unwrap();
            assert_eq!(as_f64[i], want, "{name}[{i}] as f64");
            assert_eq!(as_f32[i], want as f32, "{name}[{i}] as f32");
        }
    }
}

#[test]
fn int_conversion_is_exact_and_checked() {
    let path = fixtures().join("npy/int64_f_be.npy");
    let array = NpyArray::read(&path).unwrap();
    let m = manifest();
    let want: Vec<i64> = m["npy"]["int64_f_be"]["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_i64().unwrap())
        .collect();
    assert_eq!(array.to_i64_vec().unwrap(), want);
    let too_big = NpyArray::read(fixtures().join("npy/uint64_c_le.npy")).unwrap();
    let err = too_big.to_i64_vec().unwrap_err().to_string();
    assert!(
        err.contains("uint64_c_le.npy") && err.contains("does not fit int64"),
        "{err}"
    );
    let fractional = NpyArray::read(fixtures().join("npy/float32_1d.npy")).unwrap();
    assert!(fractional.to_i64_vec().is_err());
}

#[test]
fn write_then_read_round_trips_and_numpy_layout() {
    let dir = tempfile::tempdir().unwrap();
    for (name, _) in npy_entries() {
        let original = NpyArray::read(fixtures().join("npy").join(format!("{name}.npy"))).unwrap();
        let out = dir.path().join(format!("{name}.npy"));
        original.write(&out).unwrap();
        let back = NpyArray::read(&out).unwrap();
        assert_eq!(back.shape(), original.shape(), "{name}");
        assert_eq!(back.fortran_order(), original.fortran_order(), "{name}");
        assert_eq!(back.data(), original.data(), "{name}");
        // numpy pads the header so data starts on a 64-byte boundary.
        let bytes = std::fs::read(&out).unwrap();
        let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0, "{name}: data alignment");
    }
    // Byte-identical to what numpy wrote for little-endian files in version 1.0.
    for name in [
        "float32_c_le",
        "int64_f_le",
        "bool_c_le",
        "float64_0d",
        "int16_empty_2x0x4",
    ] {
        let src = fixtures().join("npy").join(format!("{name}.npy"));
        let array = NpyArray::read(&src).unwrap();
        assert_eq!(
            array.to_npy_bytes(),
            std::fs::read(&src).unwrap(),
            "{name}: bytes"
        );
    }
}

#[test]
fn typed_writers_write_c_order_and_reject_bad_shapes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.npy");
    let data: Vec<f32> = (0..6).map(|i| i as f32 * 0.5).collect();
    npy::write_f32(&path, &[2, 3], &data).unwrap();
    let back = NpyArray::read(&path).unwrap();
    assert_eq!(back.shape(), &[2, 3]);
    assert_eq!(back.as_f32_slice().unwrap(), data.as_slice());
    npy::write_f64(&path, &[3], &[1.0, 2.0, 3.0]).unwrap();
    assert_eq!(
        NpyArray::read(&path).unwrap().to_f64_vec().unwrap(),
        vec![1.0, 2.0, 3.0]
    );
    npy::write_i64(&path, &[], &[42]).unwrap();
    assert_eq!(
        NpyArray::read(&path).unwrap().to_i64_vec().unwrap(),
        vec![42]
    );
    let err = npy::write_f32(&path, &[4, 3], &data)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("a.npy") && err.contains("12 elements"),
        "{err}"
    );
    // No temporary files are left behind.
    let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(leftovers.len(), 1);
}

#[test]
fn mmap_rows_match_whole_file_reads() {
    for (name, _) in npy_entries() {
        let path = fixtures().join("npy").join(format!("{name}.npy"));
        let array = NpyArray::read(&path).unwrap();
        let mmap = NpyMmap::open(&path).unwrap();
        assert_eq!(mmap.shape(), array.shape(), "{name}");
        assert_eq!(mmap.to_array().data(), array.data(), "{name}");
        if array.shape().is_empty() {
            continue;
        }
        let all = array.to_f32_vec().unwrap();
        let row_len = mmap.row_len();
        let mut out = vec![0f32; row_len];
        for row in 0..mmap.len() {
            mmap.row_f32(row, &mut out).unwrap();
            assert_eq!(
                out,
                all[row * row_len..(row + 1) * row_len],
                "{name} row {row}"
            );
        }
        if mmap.len() >= 2 {
            let mut two = vec![0f32; 2 * row_len];
            mmap.read_rows_f32(mmap.len() - 2..mmap.len(), &mut two)
                .unwrap();
            assert_eq!(two, all[(mmap.len() - 2) * row_len..], "{name} last rows");
        }
    }
}

#[test]
fn mmap_borrows_little_endian_c_order_f32_without_copying() {
    let path = fixtures().join("npy/verts_c.npy");
    let mmap = NpyMmap::open(&path).unwrap();
    let all = NpyArray::read(&path).unwrap().to_f32_vec().unwrap();
    assert_eq!(mmap.rows_f32_slice(0..mmap.len()).unwrap(), all.as_slice());
    assert_eq!(mmap.rows_f32_slice(2..3).unwrap(), &all[2 * 15..3 * 15]);
    assert!(mmap.rows_f32_slice(5..7).is_none(), "out of range");
    let fortran = NpyMmap::open(fixtures().join("npy/verts_f.npy")).unwrap();
    assert!(
        fortran.rows_f32_slice(0..1).is_none(),
        "Fortran order needs a copy"
    );
    let mut out = vec![0f32; 15];
    let err = mmap.row_f32(6, &mut out).unwrap_err().to_string();
    assert!(
        err.contains("verts_c.npy") && err.contains("out of range"),
        "{err}"
    );
}

#[test]
fn malformed_files_give_errors_naming_file_and_problem() {
    let m = manifest();
    let bad = m["bad_npy"].as_object().unwrap();
    assert!(bad.len() >= 10);
    for (name, problem) in bad {
        let path = fixtures().join("bad").join(format!("{name}.npy"));
        let problem = problem.as_str().unwrap();
        let read_err = NpyArray::read(&path).unwrap_err().to_string();
        let map_err = NpyMmap::open(&path).unwrap_err().to_string();
        for err in [read_err, map_err] {
            assert!(
                err.contains(&format!("{name}.npy")),
                "{name}: error does not name the file: {err}"
            );
            assert!(
                err.contains(problem),
                "{name}: error does not mention {problem:?}: {err}"
            );
            assert!(!err.contains('\n'), "{name}: one line: {err}");
        }
    }
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let err = NpyArray::read("/nonexistent/dir/x.npy")
        .unwrap_err()
        .to_string();
    assert!(err.contains("/nonexistent/dir/x.npy"), "{err}");
}

/// A VOCASET-sized file (123341 x 5023 x 3 float32, 7.4 GB) opens instantly by mapping:
/// the test file is sparse, so only the header and the touched rows occupy disk.
#[test]
fn mmap_opens_a_vocaset_sized_file_without_reading_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("data_verts.npy");
    let shape = [123_341usize, 5023, 3];
    let row_len = 5023 * 3;
    // Take numpy's header layout from a small file written the same way, then patch in the
    // big shape (same header length after padding).
    let dict = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}, {}), }}",
        shape[0], shape[1], shape[2]
    );
    let mut header = dict.into_bytes();
    let pad = (64 - (10 + header.len() + 1) % 64) % 64;
    header.extend(std::iter::repeat_n(b' ', pad));
    header.push(b'\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(&header);
    let data_offset = bytes.len() as u64;
    let total = data_offset + (shape.iter().product::<usize>() * 4) as u64;
    {
        use std::io::{Seek, SeekFrom, Write};
        let mut file = std::fs::File::create(&path).unwrap();
        file.write_all(&bytes).unwrap();
        file.set_len(total).unwrap();
        // Row 100000: values 0, 1, 2, ...
        let row: Vec<u8> = (0..row_len)
            .flat_map(|i| (i as f32).to_le_bytes())
            .collect();
        file.seek(SeekFrom::Start(data_offset + 100_000 * row_len as u64 * 4))
            .unwrap();
        file.write_all(&row).unwrap();
    }
    let started = std::time::Instant::now();
    let mmap = NpyMmap::open(&path).unwrap();
    assert_eq!(mmap.shape(), &shape);
    assert_eq!(mmap.row_len(), row_len);
    let row = mmap.rows_f32_slice(100_000..100_001).unwrap();
    assert_eq!(row[0], 0.0);
    assert_eq!(row[row_len - 1], (row_len - 1) as f32);
    let mut copy = vec![0f32; row_len];
    mmap.row_f32(99_999, &mut copy).unwrap();
    assert!(copy.iter().all(|&v| v == 0.0));
    assert!(
        started.elapsed().as_secs_f64() < 2.0,
        "open + two rows took {:?}",
        started.elapsed()
    );
    // The whole-file reader refuses to pretend: truncating the file makes both fail.
    std::fs::OpenOptions::new()
        .write(true)
        .open(&path)
        .unwrap()
        .set_len(total - 1)
        .unwrap();
    let err = NpyMmap::open(&path).unwrap_err().to_string();
    assert!(
        err.contains("data_verts.npy") && err.contains("truncated"),
        "{err}"
    );
}
