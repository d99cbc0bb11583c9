//! Structure-aware inputs: files built from their format's parts, so the fuzzer spends its
//! time past the magic numbers and length fields (which are right, or wrong on purpose).

use arbitrary::{Result, Unstructured};

/// Most of the time one of `usual`, sometimes anything.
fn usual<T: Copy + for<'a> arbitrary::Arbitrary<'a>>(
    u: &mut Unstructured,
    usual: &[T],
) -> Result<T> {
    if u.ratio(7, 8)? {
        Ok(*u.choose(usual)?)
    } else {
        u.arbitrary()
    }
}

/// Most of the time `right`, sometimes anything.
fn mostly<T: for<'a> arbitrary::Arbitrary<'a>>(u: &mut Unstructured, right: T) -> Result<T> {
    if u.ratio(7, 8)? {
        Ok(right)
    } else {
        u.arbitrary()
    }
}

fn chunk(out: &mut Vec<u8>, id: &[u8; 4], declared: u32, body: &[u8]) {
    out.extend_from_slice(id);
    out.extend_from_slice(&declared.to_le_bytes());
    out.extend_from_slice(body);
    if body.len() % 2 == 1 {
        out.push(0);
    }
}

/// A RIFF/WAVE file: fmt (PCM, float, extensible, ADPCM tags), optional extra chunks, data.
pub fn wav(u: &mut Unstructured) -> Result<Vec<u8>> {
    let tag: u16 = usual(u, &[1, 3, 0xFFFE, 2, 0x11, 6, 7])?;
    let channels: u16 = usual(u, &[1, 2, 1, 6])?;
    let rate: u32 = usual(u, &[16_000, 8_000, 22_050, 44_100, 48_000, 1, 96_000])?;
    let bits: u16 = usual(u, &[16, 8, 24, 32, 64, 4])?;
    let block_align = mostly(u, channels.wrapping_mul(bits.div_ceil(8)))?;
    let byte_rate = mostly(u, rate.wrapping_mul(u32::from(block_align)))?;
    let mut fmt = Vec::new();
    for v in [tag, channels] {
        fmt.extend_from_slice(&v.to_le_bytes());
    }
    fmt.extend_from_slice(&rate.to_le_bytes());
    fmt.extend_from_slice(&byte_rate.to_le_bytes());
    fmt.extend_from_slice(&block_align.to_le_bytes());
    fmt.extend_from_slice(&bits.to_le_bytes());
    if tag == 0xFFFE || u.ratio(1, 8)? {
        let sub: u16 = usual(u, &[1, 3])?;
        fmt.extend_from_slice(&mostly(u, 22u16)?.to_le_bytes());
        fmt.extend_from_slice(&mostly(u, bits)?.to_le_bytes());
        fmt.extend_from_slice(&u.arbitrary::<u32>()?.to_le_bytes());
        fmt.extend_from_slice(&sub.to_le_bytes());
        // The rest of KSDATAFORMAT_SUBTYPE_PCM's GUID.
        fmt.extend_from_slice(&[
            0x00, 0x00, 0x00, 0x00, 0x10, 0x00, 0x80, 0x00, 0x00, 0xAA, 0x00, 0x38, 0x9B, 0x71,
        ]);
    }
    let payload_len = u.int_in_range(0..=u.len().min(8192))?;
    let payload = u.bytes(payload_len)?.to_vec();
    let mut body = Vec::new();
    let data_first = u.ratio(1, 16)?;
    if data_first {
        chunk(&mut body, b"data", payload.len() as u32, &payload);
    }
    if u.ratio(15, 16)? {
        let declared = mostly(u, fmt.len() as u32)?;
        chunk(&mut body, b"fmt ", declared, &fmt);
    }
    if u.ratio(1, 4)? {
        let extra_len = u.int_in_range(0..=64)?;
        let extra = u.bytes(extra_len.min(u.len()))?.to_vec();
        let id = *u.choose(&[*b"LIST", *b"JUNK", *b"fact", *b"cue "])?;
        let declared = mostly(u, extra.len() as u32)?;
        chunk(&mut body, &id, declared, &extra);
    }
    if !data_first {
        let declared = usual(u, &[payload.len() as u32, u32::MAX, 0])?;
        chunk(&mut body, b"data", declared, &payload);
    }
    let mut out = b"RIFF".to_vec();
    out.extend_from_slice(&mostly(u, (body.len() + 4) as u32)?.to_le_bytes());
    out.extend_from_slice(b"WAVE");
    out.extend_from_slice(&body);
    Ok(out)
}

const PLY_TYPES: [(&str, usize); 10] = [
    ("float", 4),
    ("double", 8),
    ("int", 4),
    ("uchar", 1),
    ("short", 2),
    ("uint", 4),
    ("char", 1),
    ("ushort", 2),
    ("float32", 4),
    ("int32", 4),
];

#[derive(Clone, Copy, PartialEq)]
enum PlyEncoding {
    Ascii,
    Little,
    Big,
}

/// A PLY file: `vertex` and `face` elements (and sometimes others) with typed properties,
/// counts that may lie, and a body written in the declared encoding.
pub fn ply(u: &mut Unstructured) -> Result<Vec<u8>> {
    let encoding = *u.choose(&[PlyEncoding::Ascii, PlyEncoding::Little, PlyEncoding::Big])?;
    let name = match encoding {
        PlyEncoding::Ascii => "ascii",
        PlyEncoding::Little => "binary_little_endian",
        PlyEncoding::Big => "binary_big_endian",
    };
    let mut header = format!("ply\nformat {name} 1.0\n");
    if u.ratio(1, 4)? {
        header.push_str("comment made by hava-fuzz\n");
    }
    struct Element {
        rows: usize,
        // (type size, list count type size) per property
        props: Vec<(usize, Option<usize>)>,
    }
    let mut elements = Vec::new();
    let vertex_count: u32 = usual(u, &[3, 4, 0, 1, 8, u32::MAX])?;
    header.push_str(&format!("element vertex {vertex_count}\n"));
    let mut props = Vec::new();
    for axis in ["x", "y", "z"] {
        if u.ratio(15, 16)? {
            let (ty, size) = *u.choose(&PLY_TYPES[..2])?;
            header.push_str(&format!("property {ty} {axis}\n"));
            props.push((size, None));
        }
    }
    if u.ratio(1, 4)? {
        let (ty, size) = *u.choose(&PLY_TYPES)?;
        header.push_str(&format!("property {ty} red\n"));
        props.push((size, None));
    }
    elements.push(Element {
        rows: vertex_count as usize,
        props,
    });
    if u.ratio(7, 8)? {
        let face_count: u32 = usual(u, &[1, 2, 0, 4, u32::MAX])?;
        let (count_ty, count_size) = *u.choose(&[("uchar", 1), ("uint8", 1), ("int", 4)])?;
        let (index_ty, index_size) =
            *u.choose(&[("int", 4), ("uint", 4), ("int32", 4), ("short", 2)])?;
        let name = *u.choose(&["vertex_indices", "vertex_index"])?;
        header.push_str(&format!(
            "element face {face_count}\nproperty list {count_ty} {index_ty} {name}\n"
        ));
        elements.push(Element {
            rows: face_count as usize,
            props: vec![(index_size, Some(count_size))],
        });
    }
    if u.ratio(1, 8)? {
        header.push_str("element edge 1\nproperty int vertex1\n");
        elements.push(Element {
            rows: 1,
            props: vec![(4, None)],
        });
    }
    header.push_str("end_header\n");
    let mut out = header.into_bytes();
    // Values: small integers (indices that hit, or just miss, the vertex count) and floats.
    let value = |u: &mut Unstructured, size: usize, out: &mut Vec<u8>| -> Result<()> {
        let v: i64 = if u.ratio(3, 4)? {
            u.int_in_range(-1..=9)?
        } else {
            u.arbitrary::<i32>()?.into()
        };
        match encoding {
            PlyEncoding::Ascii => out.extend_from_slice(format!("{v} ").as_bytes()),
            PlyEncoding::Little | PlyEncoding::Big => {
                let bytes: Vec<u8> = match size {
                    8 => (v as f64).to_le_bytes().to_vec(),
                    4 if u.ratio(1, 2)? => (v as f32).to_le_bytes().to_vec(),
                    _ => v.to_le_bytes()[..size].to_vec(),
                };
                if encoding == PlyEncoding::Big {
                    out.extend(bytes.iter().rev());
                } else {
                    out.extend_from_slice(&bytes);
                }
            }
        }
        Ok(())
    };
    for element in &elements {
        for _ in 0..element.rows.min(32) {
            for &(size, list) in &element.props {
                if let Some(count_size) = list {
                    let n = usual(u, &[3u8, 4, 0, 2])?;
                    write_count(count_size, i64::from(n), encoding, &mut out);
                    for _ in 0..n.min(8) {
                        value(u, size, &mut out)?;
                    }
                } else {
                    value(u, size, &mut out)?;
                }
            }
            if encoding == PlyEncoding::Ascii {
                out.push(b'\n');
            }
        }
    }
    if u.ratio(1, 8)? {
        let tail_len = u.int_in_range(0..=32)?;
        out.extend_from_slice(u.bytes(tail_len.min(u.len()))?);
    }
    Ok(out)
}

/// A list's count, `n`, in the element's encoding.
fn write_count(size: usize, n: i64, encoding: PlyEncoding, out: &mut Vec<u8>) {
    match encoding {
        PlyEncoding::Ascii => out.extend_from_slice(format!("{n} ").as_bytes()),
        PlyEncoding::Little => out.extend_from_slice(&n.to_le_bytes()[..size]),
        PlyEncoding::Big => out.extend(n.to_le_bytes()[..size].iter().rev()),
    }
}

/// An npy file: magic, version, a header dict from its parts, data of the claimed size or not.
pub fn npy(u: &mut Unstructured) -> Result<Vec<u8>> {
    let descrs: [(&str, usize); 14] = [
        ("<f4", 4),
        ("<f8", 8),
        (">f4", 4),
        ("<i8", 8),
        ("|u1", 1),
        ("|b1", 1),
        ("<i2", 2),
        (">u4", 4),
        ("<f2", 2),
        ("<c8", 8),
        ("<U3", 12),
        ("|O", 8),
        ("|V4", 4),
        ("<f16", 16),
    ];
    let (descr, item) = *u.choose(&descrs)?;
    let fortran = *u.choose(&["False", "True", "0", "None"])?;
    let dims = u.int_in_range(0..=4)?;
    let mut shape = Vec::new();
    for _ in 0..dims {
        shape.push(usual(u, &[0u64, 1, 2, 3, 7, 16, 1 << 31, u64::MAX])?);
    }
    let shape_text = match shape.len() {
        1 if u.ratio(7, 8)? => format!("({},)", shape[0]),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut entries = vec![
        format!("'descr': '{descr}'"),
        format!("'fortran_order': {fortran}"),
        format!("'shape': {shape_text}"),
    ];
    if u.ratio(1, 8)? {
        entries.remove(u.choose_index(entries.len())?);
    }
    if u.ratio(1, 8)? {
        entries.push("'extra': 1".into());
    }
    if u.ratio(1, 4)? {
        let i = u.choose_index(entries.len().max(1))?;
        let j = u.choose_index(entries.len().max(1))?;
        if i < entries.len() && j < entries.len() {
            entries.swap(i, j);
        }
    }
    let mut dict = format!("{{{}, }}", entries.join(", "));
    let version: u8 = usual(u, &[1, 2, 3, 1])?;
    let len_bytes = if version == 1 { 2 } else { 4 };
    let unpadded = 6 + 2 + len_bytes + dict.len() + 1;
    dict.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    dict.push('\n');
    let mut out = b"\x93NUMPY".to_vec();
    out.push(version);
    out.push(0);
    let declared = mostly(u, dict.len() as u32)?;
    if len_bytes == 2 {
        out.extend_from_slice(&(declared as u16).to_le_bytes());
    } else {
        out.extend_from_slice(&declared.to_le_bytes());
    }
    out.extend_from_slice(dict.as_bytes());
    let claimed = shape
        .iter()
        .try_fold(item as u64, |a, &d| a.checked_mul(d))
        .unwrap_or(u64::MAX);
    let data_len = if claimed <= 4096 && u.ratio(3, 4)? {
        claimed as usize
    } else {
        u.int_in_range(0..=256)?
    };
    let data = u.bytes(data_len.min(u.len()))?;
    out.extend_from_slice(data);
    Ok(out)
}

/// A pickle: a protocol header and opcodes with arguments of their types, ending in STOP.
pub fn pickle(u: &mut Unstructured) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    if u.ratio(3, 4)? {
        out.push(0x80);
        out.push(u.int_in_range(2..=5)?);
    }
    let ops = u.int_in_range(0..=64)?;
    for _ in 0..ops {
        if u.is_empty() {
            break;
        }
        pickle_op(u, &mut out)?;
    }
    if u.ratio(15, 16)? {
        out.push(b'.');
    }
    Ok(out)
}

fn short_text(u: &mut Unstructured) -> Result<String> {
    let choices = [
        "x",
        "lips",
        "FaceTalk_170725_00137_TA",
        "",
        "\u{e9}t\u{e9}",
        "1.5",
        "nan",
    ];
    if u.ratio(3, 4)? {
        Ok((*u.choose(&choices)?).to_owned())
    } else {
        let len = u.int_in_range(0..=12)?;
        Ok(String::from_utf8_lossy(u.bytes(len.min(u.len()))?).into_owned())
    }
}

fn pickle_op(u: &mut Unstructured, out: &mut Vec<u8>) -> Result<()> {
    // Opcodes without arguments: MARK, POP, POP_MARK, DUP, NONE, REDUCE, APPEND, BUILD, DICT,
    // EMPTY_DICT, APPENDS, LIST, EMPTY_LIST, OBJ, SETITEM, TUPLE, EMPTY_TUPLE, SETITEMS,
    // NEWOBJ, TUPLE1-3, NEWTRUE, NEWFALSE, EMPTY_SET, ADDITEMS, FROZENSET, NEWOBJ_EX,
    // STACK_GLOBAL, MEMOIZE, NEXT_BUFFER, READONLY_BUFFER, BINPERSID.
    const BARE: &[u8] =
        b"(012NRabd}el]ostu)\x81\x85\x86\x87\x88\x89\x8f\x90\x91\x92\x93\x94\x97\x98Q";
    match u.int_in_range(0..=17)? {
        0..=5 => out.push(*u.choose(BARE)?),
        6 => {
            out.push(b'K');
            out.push(u.arbitrary()?);
        }
        7 => {
            out.push(b'J');
            out.extend_from_slice(&usual(u, &[0i32, 1, -1, 468, i32::MAX])?.to_le_bytes());
        }
        8 => {
            out.push(b'G');
            out.extend_from_slice(&u.arbitrary::<f64>()?.to_be_bytes());
        }
        9 => {
            let text = short_text(u)?;
            out.push(0x8c);
            out.push(text.len() as u8);
            out.extend_from_slice(text.as_bytes());
        }
        10 => {
            // BINUNICODE / BINBYTES / BINSTRING with a length that may lie.
            let op = *u.choose(b"XBT")?;
            let text = short_text(u)?;
            out.push(op);
            let declared = usual(u, &[text.len() as u32, u32::MAX, 1 << 30])?;
            out.extend_from_slice(&declared.to_le_bytes());
            out.extend_from_slice(text.as_bytes());
        }
        11 => {
            let op = *u.choose(b"hqp")?;
            out.push(op);
            if op == b'p' {
                out.extend_from_slice(format!("{}\n", u.int_in_range(0..=8)?).as_bytes());
            } else {
                out.push(u.int_in_range(0..=8)?);
            }
        }
        12 => {
            let op = *u.choose(b"jr")?;
            out.push(op);
            out.extend_from_slice(&usual(u, &[0u32, 1, 2, u32::MAX])?.to_le_bytes());
        }
        13 => {
            // GLOBAL: the classes real files name, and ones that must be refused.
            let (module, name) = *u.choose(&[
                ("numpy.core.multiarray", "_reconstruct"),
                ("numpy", "ndarray"),
                ("numpy", "dtype"),
                ("numpy._core.multiarray", "_reconstruct"),
                ("collections", "OrderedDict"),
                ("_codecs", "encode"),
                ("builtins", "eval"),
                ("os", "system"),
                ("copy_reg", "_reconstructor"),
            ])?;
            out.push(b'c');
            out.extend_from_slice(format!("{module}\n{name}\n").as_bytes());
        }
        14 => {
            // Text-argument opcodes of protocol 0: INT, LONG, FLOAT, STRING, UNICODE, GET, PUT.
            let op = *u.choose(b"ILFSVgP")?;
            out.push(op);
            let arg = match op {
                b'S' => format!("'{}'", short_text(u)?),
                b'F' => format!("{}", u.arbitrary::<f64>()?),
                _ => format!("{}", usual(u, &[0i64, 1, 2, -1, i64::MAX])?),
            };
            out.extend_from_slice(arg.replace('\n', " ").as_bytes());
            out.push(b'\n');
        }
        15 => {
            // LONG1 / LONG4 (little-endian two's complement of the given length).
            let len = u.int_in_range(0..=9)?;
            if u.ratio(1, 2)? {
                out.push(0x8a);
                out.push(len);
            } else {
                out.push(0x8b);
                out.extend_from_slice(&usual(u, &[u32::from(len), u32::MAX])?.to_le_bytes());
            }
            out.extend_from_slice(u.bytes(usize::from(len).min(u.len()))?);
        }
        16 => {
            // FRAME, BINBYTES8 / BINUNICODE8 / BYTEARRAY8 with an 8-byte length.
            let op = *u.choose(&[0x95u8, 0x8e, 0x8d, 0x96])?;
            out.push(op);
            let len = u.int_in_range(0..=16)?;
            out.extend_from_slice(&usual(u, &[len as u64, u64::MAX, 1 << 40])?.to_le_bytes());
            if op != 0x95 {
                out.extend_from_slice(u.bytes(len.min(u.len()))?);
            }
        }
        _ => {
            // SHORT_BINBYTES / SHORT_BINSTRING of raw bytes (array data).
            let op = *u.choose(b"CU")?;
            let len = u.int_in_range(0..=48)?.min(u.len());
            out.push(op);
            out.push(len as u8);
            out.extend_from_slice(u.bytes(len)?);
        }
    }
    Ok(())
}

/// `base` (a valid checkpoint) with a few edits to its header and data.
pub fn checkpoint(u: &mut Unstructured, base: &[u8]) -> Result<Vec<u8>> {
    let header_len = u64::from_le_bytes(base[..8].try_into().expect("8 bytes")) as usize;
    let mut header: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(&base[8..8 + header_len]).expect("the base header is JSON");
    let mut data = base[8 + header_len..].to_vec();
    let tensors: Vec<String> = header
        .keys()
        .filter(|k| *k != "__metadata__")
        .cloned()
        .collect();
    let edits = u.int_in_range(1..=4)?;
    for _ in 0..edits {
        match u.int_in_range(0..=7)? {
            0 | 1 => edit_metadata(u, &mut header)?,
            2 => {
                let name = u.choose(&tensors)?;
                let dtype =
                    *u.choose(&["F16", "BF16", "F64", "I64", "U8", "BOOL", "F8_E4M3", "X"])?;
                if let Some(t) = header.get_mut(name) {
                    t["dtype"] = dtype.into();
                }
            }
            3 => {
                let name = u.choose(&tensors)?;
                if let Some(shape) = header
                    .get_mut(name)
                    .and_then(|t| t.get_mut("shape"))
                    .and_then(|s| s.as_array_mut())
                {
                    let new: u64 = usual(u, &[0, 1, 2, 3, 1 << 20, u64::from(u32::MAX)])?;
                    if shape.is_empty() || u.ratio(1, 8)? {
                        shape.push(new.into());
                    } else {
                        let i = u.choose_index(shape.len())?;
                        shape[i] = new.into();
                    }
                }
            }
            4 => {
                let name = u.choose(&tensors)?;
                let start: u64 = u.int_in_range(0..=data.len() as u64 + 8)?;
                let end: u64 = u.int_in_range(0..=data.len() as u64 + 8)?;
                if let Some(t) = header.get_mut(name) {
                    t["data_offsets"] = serde_json::json!([start, end]);
                }
            }
            5 => {
                let name = u.choose(&tensors)?;
                header.remove(name);
            }
            6 => {
                let name = u.choose(&tensors)?;
                if let Some(t) = header.remove(name) {
                    header.insert(format!("{name}.x"), t);
                }
            }
            _ => {
                let len = u.int_in_range(0..=data.len())?;
                data.truncate(len);
            }
        }
    }
    let text = serde_json::to_string(&header).expect("JSON serialises");
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(text.as_bytes());
    out.extend_from_slice(&data);
    Ok(out)
}

const METADATA_KEYS: [&str; 6] = [
    "hava.format",
    "hava.config",
    "hava.feature",
    "hava.vertex_count",
    "hava.topology_hash",
    "hava.provenance",
];

fn edit_metadata(
    u: &mut Unstructured,
    header: &mut serde_json::Map<String, serde_json::Value>,
) -> Result<()> {
    let Some(meta) = header
        .get_mut("__metadata__")
        .and_then(|m| m.as_object_mut())
    else {
        return Ok(());
    };
    let key = *u.choose(&METADATA_KEYS)?;
    if u.ratio(1, 8)? {
        meta.remove(key);
        return Ok(());
    }
    let numbers = [
        "0",
        "1",
        "2",
        "3",
        "7",
        "64",
        "4096",
        "65535",
        "2147483648",
        "18446744073709551615",
        "-1",
        "1e30",
        "nan",
    ];
    let old = meta
        .get(key)
        .and_then(|v| v.as_str())
        .unwrap_or_default()
        .to_owned();
    let new = match key {
        // One number of the config changed: widths, depths, window, strides.
        "hava.config" => {
            let spots: Vec<(usize, usize)> = number_spans(&old);
            if spots.is_empty() {
                old
            } else {
                let (start, end) = *u.choose(&spots)?;
                format!("{}{}{}", &old[..start], u.choose(&numbers)?, &old[end..])
            }
        }
        "hava.vertex_count" => (*u.choose(&numbers)?).to_owned(),
        _ => short_text(u)?,
    };
    meta.insert(key.to_owned(), new.into());
    Ok(())
}

/// Byte ranges of the unsigned integers in `text` that follow `= ` or `[`/`, ` (TOML values).
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut spans = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i].is_ascii_digit() && i > 0 && matches!(bytes[i - 1], b' ' | b'[') {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_digit() || bytes[i] == b'.') {
                i += 1;
            }
            spans.push((start, i));
        } else {
            i += 1;
        }
    }
    spans
}
