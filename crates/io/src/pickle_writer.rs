//! A small pickle writer (protocol 2) for the plain data research datasets ship: dicts,
//! lists, tuples, strings, bytes, numbers and numpy arrays, e.g. a FaceFormer-layout
//! `templates.pkl` (dict subject -> (N, 3) float array).
//!
//! Arrays are written exactly as numpy pickles them under protocol 2:
//! `numpy.core.multiarray._reconstruct(numpy.ndarray, (0,), b'b')` followed by BUILD with
//! the state `(1, shape, dtype, is_fortran, raw_bytes)`, the dtype itself reduced as
//! `numpy.dtype(descr, False, True)` with its own BUILD state, and every `bytes` value as
//! `_codecs.encode(latin1_str, 'latin1')` (protocol 2 has no bytes opcode that Python 3
//! reads as `bytes`). `numpy.core` rather than numpy 2's `numpy._core` is named so that both
//! numpy 1.x and 2.x load the file. The result is read by Python's `pickle.load` (with numpy
//! installed) and by this crate's safe reader ([`crate::pickle`]).

use std::io::Write;
use std::path::Path;

use crate::atomic::write_file;
use crate::error::{Error, Result};
use crate::npy::{ArrayData, DType, NpyArray};
use crate::pickle::PyValue;
use crate::pickle_opcodes::{
    APPENDS, BINFLOAT, BININT, BININT1, BININT2, BINUNICODE, BUILD, EMPTY_DICT, EMPTY_LIST,
    EMPTY_TUPLE, GLOBAL, LONG1, MARK, NEWFALSE, NEWTRUE, NONE, PROTO, REDUCE, SETITEMS, STOP,
    TUPLE, TUPLE1, TUPLE2, TUPLE3,
};

/// Python batches SETITEMS / APPENDS in groups of this many; readers don't care, but the
/// stack stays small.
const BATCH: usize = 1000;

/// The pickle (protocol 2) of `value`. Errors: a string longer than 4 GiB (protocol 2 cannot
/// carry it in one opcode).
pub fn to_bytes(value: &PyValue) -> Result<Vec<u8>> {
    let mut out = vec![PROTO, 2];
    encode(value, &mut out).map_err(Error::InvalidArray)?;
    out.push(STOP);
    Ok(out)
}

/// Writes `value` as a protocol-2 pickle to `path`, atomically.
pub fn write(path: impl AsRef<Path>, value: &PyValue) -> Result<()> {
    let path = path.as_ref();
    let bytes = to_bytes(value).map_err(|e| Error::InvalidInput {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    write_file(path, |w| w.write_all(&bytes))
}

/// A dict of name -> `(N, 3)` float32 array, in the order given: what `templates.pkl`
/// holds (subject -> rest template) in the VOCASET and FaceFormer layouts.
pub fn points_dict<K: Into<String>, P: AsRef<[[f32; 3]]>>(
    items: impl IntoIterator<Item = (K, P)>,
) -> Result<PyValue> {
    let mut entries = Vec::new();
    for (key, points) in items {
        let points = points.as_ref();
        let data = ArrayData::Float32(points.as_flattened().to_vec());
        entries.push((
            key,
            PyValue::Array(NpyArray::new(vec![points.len(), 3], data, false)?),
        ));
    }
    Ok(str_dict(entries))
}

/// A dict with string keys (the common case: `templates.pkl`, region masks), in the order given.
pub fn str_dict<K: Into<String>>(items: impl IntoIterator<Item = (K, PyValue)>) -> PyValue {
    PyValue::Dict(
        items
            .into_iter()
            .map(|(k, v)| (PyValue::Str(k.into()), v))
            .collect(),
    )
}

fn encode(value: &PyValue, out: &mut Vec<u8>) -> std::result::Result<(), String> {
    match value {
        PyValue::None => out.push(NONE),
        PyValue::Bool(b) => out.push(if *b { NEWTRUE } else { NEWFALSE }),
        PyValue::Int(i) => encode_int(*i, out),
        PyValue::Float(f) => {
            out.push(BINFLOAT);
            out.extend_from_slice(&f.to_be_bytes());
        }
        PyValue::Str(s) => encode_str(s, out)?,
        PyValue::Bytes(b) => encode_bytes(b, out)?,
        PyValue::List(items) => {
            out.push(EMPTY_LIST);
            for chunk in items.chunks(BATCH) {
                out.push(MARK);
                for item in chunk {
                    encode(item, out)?;
                }
                out.push(APPENDS);
            }
        }
        PyValue::Tuple(items) => encode_tuple(items, out)?,
        PyValue::Dict(items) => {
            out.push(EMPTY_DICT);
            for chunk in items.chunks(BATCH) {
                out.push(MARK);
                for (k, v) in chunk {
                    encode(k, out)?;
                    encode(v, out)?;
                }
                out.push(SETITEMS);
            }
        }
        PyValue::Array(array) => encode_array(array, out)?,
    }
    Ok(())
}

fn encode_int(i: i64, out: &mut Vec<u8>) {
    if (0..=0xff).contains(&i) {
        out.extend_from_slice(&[BININT1, i as u8]);
    } else if (0..=0xffff).contains(&i) {
        out.push(BININT2);
        out.extend_from_slice(&(i as u16).to_le_bytes());
    } else if let Ok(small) = i32::try_from(i) {
        out.push(BININT);
        out.extend_from_slice(&small.to_le_bytes());
    } else {
        // LONG1: little-endian two's complement, shortest form (8 bytes always suffice).
        let bytes = i.to_le_bytes();
        let mut len = 8;
        while len > 1 {
            let top = bytes[len - 1];
            let next_sign = bytes[len - 2] & 0x80;
            if (top == 0 && next_sign == 0) || (top == 0xff && next_sign != 0) {
                len -= 1;
            } else {
                break;
            }
        }
        out.extend_from_slice(&[LONG1, len as u8]);
        out.extend_from_slice(&bytes[..len]);
    }
}

fn encode_str(s: &str, out: &mut Vec<u8>) -> std::result::Result<(), String> {
    let len = u32::try_from(s.len())
        .map_err(|_| format!("string of {} bytes is too long for protocol 2", s.len()))?;
    out.push(BINUNICODE);
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(s.as_bytes());
    Ok(())
}

fn encode_global(module: &str, name: &str, out: &mut Vec<u8>) {
    out.push(GLOBAL);
    out.extend_from_slice(module.as_bytes());
    out.push(b'\n');
    out.extend_from_slice(name.as_bytes());
    out.push(b'\n');
}

/// `_codecs.encode(str, 'latin1')`: each byte becomes the code point of the same value.
fn encode_bytes(bytes: &[u8], out: &mut Vec<u8>) -> std::result::Result<(), String> {
    encode_global("_codecs", "encode", out);
    let latin1: String = bytes.iter().map(|&b| char::from(b)).collect();
    encode_str(&latin1, out)?;
    encode_str("latin1", out)?;
    out.push(TUPLE2);
    out.push(REDUCE);
    Ok(())
}

fn encode_tuple(items: &[PyValue], out: &mut Vec<u8>) -> std::result::Result<(), String> {
    match items.len() {
        0 => out.push(EMPTY_TUPLE),
        1..=3 => {
            for item in items {
                encode(item, out)?;
            }
            out.push([TUPLE1, TUPLE2, TUPLE3][items.len() - 1]);
        }
        _ => {
            out.push(MARK);
            for item in items {
                encode(item, out)?;
            }
            out.push(TUPLE);
        }
    }
    Ok(())
}

/// The raw element bytes (little endian, storage order) of `array`: its `.npy` image minus
/// the header, whose length the header itself states.
fn raw_data(array: &NpyArray) -> Vec<u8> {
    let mut npy = array.to_npy_bytes();
    let data_start = if npy[6] == 1 {
        10 + u16::from_le_bytes([npy[8], npy[9]]) as usize
    } else {
        12 + u32::from_le_bytes([npy[8], npy[9], npy[10], npy[11]]) as usize
    };
    npy.drain(..data_start);
    npy
}

fn encode_array(array: &NpyArray, out: &mut Vec<u8>) -> std::result::Result<(), String> {
    let dtype = array.dtype();
    // _reconstruct(ndarray, (0,), b'b')
    encode_global("numpy.core.multiarray", "_reconstruct", out);
    encode_global("numpy", "ndarray", out);
    encode_tuple(&[PyValue::Int(0)], out)?;
    encode_bytes(b"b", out)?;
    out.push(TUPLE3);
    out.push(REDUCE);
    // state: (1, shape, dtype, is_fortran, raw)
    out.push(MARK);
    encode_int(1, out);
    let shape: Vec<PyValue> = array
        .shape()
        .iter()
        .map(|&d| PyValue::Int(d as i64))
        .collect();
    encode_tuple(&shape, out)?;
    encode_dtype(dtype, out)?;
    out.push(if array.fortran_order() {
        NEWTRUE
    } else {
        NEWFALSE
    });
    encode_bytes(&raw_data(array), out)?;
    out.push(TUPLE);
    out.push(BUILD);
    Ok(())
}

/// `numpy.dtype('f4', False, True)` with BUILD state `(3, '<', None, None, None, -1, -1, 0)`
/// (`'|'` for one-byte types), as numpy reduces a dtype.
fn encode_dtype(dtype: DType, out: &mut Vec<u8>) -> std::result::Result<(), String> {
    let descr = dtype.descr();
    let (order, code) = descr.split_at(1);
    encode_global("numpy", "dtype", out);
    encode_str(code, out)?;
    out.push(NEWFALSE);
    out.push(NEWTRUE);
    out.push(TUPLE3);
    out.push(REDUCE);
    out.push(MARK);
    encode_int(3, out);
    encode_str(order, out)?;
    out.extend_from_slice(&[NONE, NONE, NONE]);
    encode_int(-1, out);
    encode_int(-1, out);
    encode_int(0, out);
    out.push(TUPLE);
    out.push(BUILD);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::npy::ArrayData;
    use crate::pickle;

    fn sample() -> PyValue {
        let verts = NpyArray::new(
            vec![4, 3],
            ArrayData::Float32((0..12).map(|i| i as f32 * 0.25 - 1.0).collect()),
            false,
        )
        .unwrap();
        let fortran = NpyArray::new(
            vec![2, 3],
            ArrayData::Float64(vec![1.0, 4.0, 2.0, 5.0, 3.0, 6.0]),
            true,
        )
        .unwrap();
        let bytes_with_high = NpyArray::new(
            vec![5],
            ArrayData::UInt8(vec![0, 127, 128, 200, 255]),
            false,
        )
        .unwrap();
        let ints = NpyArray::new(vec![3], ArrayData::Int64(vec![-5, 0, 1 << 40]), false).unwrap();
        let flags = NpyArray::new(vec![2], ArrayData::Bool(vec![true, false]), false).unwrap();
        str_dict([
            ("subj_a", PyValue::Array(verts)),
            ("fortran", PyValue::Array(fortran)),
            ("u8", PyValue::Array(bytes_with_high)),
            ("i8", PyValue::Array(ints)),
            ("b1", PyValue::Array(flags)),
            (
                "misc",
                PyValue::List(vec![
                    PyValue::Int(7),
                    PyValue::Int(300),
                    PyValue::Int(70000),
                    PyValue::Int(-3),
                    PyValue::Int(1 << 40),
                    PyValue::Int(i64::MIN),
                    PyValue::Float(-2.5e-7),
                    PyValue::Str("héllo ✓".into()),
                    PyValue::Bool(true),
                    PyValue::None,
                    PyValue::Bytes(vec![0, 255, 10]),
                    PyValue::Tuple(vec![]),
                    PyValue::Tuple(vec![PyValue::Int(1); 5]),
                ]),
            ),
        ])
    }

    #[test]
    fn round_trips_through_the_safe_reader() {
        let value = sample();
        let bytes = to_bytes(&value).unwrap();
        let back = pickle::from_bytes(&bytes, Path::new("mem.pkl")).unwrap();
        // The reader attaches an origin to arrays; compare contents instead of identity.
        let (a, b) = (value.as_dict().unwrap(), back.as_dict().unwrap());
        assert_eq!(a.len(), b.len());
        for ((ka, va), (kb, vb)) in a.iter().zip(b) {
            assert_eq!(ka, kb);
            match (va, vb) {
                (PyValue::Array(x), PyValue::Array(y)) => {
                    assert_eq!(x.shape(), y.shape());
                    assert_eq!(x.dtype(), y.dtype());
                    assert_eq!(
                        x.clone().into_c_order().data(),
                        y.clone().into_c_order().data()
                    );
                }
                _ => assert_eq!(va, vb),
            }
        }
    }

    #[test]
    fn many_items_are_batched() {
        let list = PyValue::List((0..2500).map(PyValue::Int).collect());
        let back = pickle::from_bytes(&to_bytes(&list).unwrap(), Path::new("mem.pkl")).unwrap();
        assert_eq!(back, list);
    }

    #[test]
    fn write_is_atomic_and_names_the_file_on_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.pkl");
        write(&path, &sample()).unwrap();
        assert!(pickle::read(&path).is_ok());
        let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "no temporary file left behind");
        let missing = dir.path().join("no/such/dir/t.pkl");
        let err = write(&missing, &sample()).unwrap_err().to_string();
        assert!(err.contains("no/such/dir/t.pkl"), "{err}");
    }

    /// Python with numpy reads what we write, values and dtypes exact.
    #[test]
    fn python_pickle_load_gives_numpy_arrays() {
        let has_numpy = std::process::Command::new("python3")
            .args(["-c", "import numpy"])
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false);
        if !has_numpy {
            eprintln!(
                "SKIPPED: python3 with numpy not found; pickle_writer not checked against Python"
            );
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.pkl");
        write(&path, &sample()).unwrap();
        let script = r#"
import pickle, sys, warnings, numpy as np
warnings.simplefilter("error")
d = pickle.load(open(sys.argv[1], "rb"))
a = d["subj_a"]
assert type(a) is np.ndarray and a.dtype == np.float32 and a.shape == (4, 3), (type(a), a.dtype, a.shape)
assert np.array_equal(a.ravel(), np.arange(12, dtype=np.float32) * 0.25 - 1.0)
f = d["fortran"]
assert f.dtype == np.float64 and f.flags.f_contiguous and np.array_equal(f, [[1, 2, 3], [4, 5, 6]]), f
assert d["u8"].dtype == np.uint8 and d["u8"].tolist() == [0, 127, 128, 200, 255]
assert d["i8"].dtype == np.int64 and d["i8"].tolist() == [-5, 0, 1 << 40]
assert d["b1"].dtype == np.bool_ and d["b1"].tolist() == [True, False]
m = d["misc"]
expect = [7, 300, 70000, -3, 1 << 40, -(1 << 63), -2.5e-7, "héllo ✓", True, None, bytes([0, 255, 10]), (), (1,) * 5]
assert m == expect, m
assert list(d) == ["subj_a", "fortran", "u8", "i8", "b1", "misc"]
print("ok")
"#;
        let output = std::process::Command::new("python3")
            .args(["-c", script])
            .arg(&path)
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "python failed: {}{}",
            String::from_utf8_lossy(&output.stdout),
            String::from_utf8_lossy(&output.stderr)
        );
    }
}
