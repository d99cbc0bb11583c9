//! `.npy` files: the array type shared by the whole crate ([`NpyArray`]), whole-file
//! reading and writing, and memory-mapped access to large files ([`NpyMmap`]).
//!
//! Supported: format versions 1.0, 2.0 and 3.0; dtypes bool, int8-64, uint8-64,
//! float32/64 in either byte order; C and Fortran order; 0-d and empty arrays. Headers are
//! checked against the file's real length before anything is allocated.

use std::fmt;
use std::io::Write;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::atomic::write_file;
use crate::error::{Error, Result};

const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// numpy aligns the data start to this many bytes (so mmapped f32/f64 data is aligned).
const HEADER_ALIGN: usize = 64;
const IN_MEMORY: &str = "<in-memory array>";

/// Element type of an array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DType {
    Bool,
    Int8,
    Int16,
    Int32,
    Int64,
    UInt8,
    UInt16,
    UInt32,
    UInt64,
    Float32,
    Float64,
}

/// Byte order of the values in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ByteOrder {
    Little,
    Big,
}

impl ByteOrder {
    /// The byte order of the machine running this code.
    pub const NATIVE: ByteOrder = if cfg!(target_endian = "big") {
        ByteOrder::Big
    } else {
        ByteOrder::Little
    };
}

impl DType {
    /// Bytes per element.
    pub fn item_size(self) -> usize {
        match self {
            DType::Bool | DType::Int8 | DType::UInt8 => 1,
            DType::Int16 | DType::UInt16 => 2,
            DType::Int32 | DType::UInt32 | DType::Float32 => 4,
            DType::Int64 | DType::UInt64 | DType::Float64 => 8,
        }
    }

    /// numpy's name for the type (`"float32"`, `"int64"`, `"bool"`, ...).
    pub fn name(self) -> &'static str {
        match self {
            DType::Bool => "bool",
            DType::Int8 => "int8",
            DType::Int16 => "int16",
            DType::Int32 => "int32",
            DType::Int64 => "int64",
            DType::UInt8 => "uint8",
            DType::UInt16 => "uint16",
            DType::UInt32 => "uint32",
            DType::UInt64 => "uint64",
            DType::Float32 => "float32",
            DType::Float64 => "float64",
        }
    }

    /// The little-endian descriptor numpy writes for this type (`"<f4"`, `"|b1"`, ...).
    pub fn descr(self) -> &'static str {
        match self {
            DType::Bool => "|b1",
            DType::Int8 => "|i1",
            DType::Int16 => "<i2",
            DType::Int32 => "<i4",
            DType::Int64 => "<i8",
            DType::UInt8 => "|u1",
            DType::UInt16 => "<u2",
            DType::UInt32 => "<u4",
            DType::UInt64 => "<u8",
            DType::Float32 => "<f4",
            DType::Float64 => "<f8",
        }
    }

    /// The type with numpy kind character (`'b'`, `'i'`, `'u'`, `'f'`) and size in bytes.
    pub fn from_kind_and_size(kind: char, size: usize) -> Option<DType> {
        Some(match (kind, size) {
            ('b', 1) => DType::Bool,
            ('i', 1) => DType::Int8,
            ('i', 2) => DType::Int16,
            ('i', 4) => DType::Int32,
            ('i', 8) => DType::Int64,
            ('u', 1) => DType::UInt8,
            ('u', 2) => DType::UInt16,
            ('u', 4) => DType::UInt32,
            ('u', 8) => DType::UInt64,
            ('f', 4) => DType::Float32,
            ('f', 8) => DType::Float64,
            _ => return None,
        })
    }

    /// Parses a numpy type descriptor such as `"<f4"`, `">i8"`, `"|u1"` or `"f8"`.
    pub fn parse_descr(descr: &str) -> Option<(DType, ByteOrder)> {
        let (order, rest) = match descr.as_bytes().first()? {
            b'<' => (ByteOrder::Little, &descr[1..]),
            b'>' => (ByteOrder::Big, &descr[1..]),
            b'=' | b'|' => (ByteOrder::NATIVE, &descr[1..]),
            _ => (ByteOrder::NATIVE, descr),
        };
        let mut chars = rest.chars();
        let kind = chars.next()?;
        let size: usize = chars.as_str().parse().ok()?;
        Some((DType::from_kind_and_size(kind, size)?, order))
    }
}

impl fmt::Display for DType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The values of an array, in the array's storage order (see [`NpyArray::fortran_order`]).
#[derive(Debug, Clone, PartialEq)]
pub enum ArrayData {
    Bool(Vec<bool>),
    Int8(Vec<i8>),
    Int16(Vec<i16>),
    Int32(Vec<i32>),
    Int64(Vec<i64>),
    UInt8(Vec<u8>),
    UInt16(Vec<u16>),
    UInt32(Vec<u32>),
    UInt64(Vec<u64>),
    Float32(Vec<f32>),
    Float64(Vec<f64>),
}

/// Applies `$body` to the typed vector inside an [`ArrayData`], whatever its type.
macro_rules! with_data {
    ($data:expr, $v:ident => $body:expr) => {
        match $data {
            ArrayData::Bool($v) => $body,
            ArrayData::Int8($v) => $body,
            ArrayData::Int16($v) => $body,
            ArrayData::Int32($v) => $body,
            ArrayData::Int64($v) => $body,
            ArrayData::UInt8($v) => $body,
            ArrayData::UInt16($v) => $body,
            ArrayData::UInt32($v) => $body,
            ArrayData::UInt64($v) => $body,
            ArrayData::Float32($v) => $body,
            ArrayData::Float64($v) => $body,
        }
    };
}

/// Applies `$body` to the typed vector of a numeric (non-bool) [`ArrayData`]; bool data
/// takes the `$bool` arm.
macro_rules! with_numeric {
    ($data:expr, $v:ident => $body:expr, $b:ident => $bool:expr) => {
        match $data {
            ArrayData::Bool($b) => $bool,
            ArrayData::Int8($v) => $body,
            ArrayData::Int16($v) => $body,
            ArrayData::Int32($v) => $body,
            ArrayData::Int64($v) => $body,
            ArrayData::UInt8($v) => $body,
            ArrayData::UInt16($v) => $body,
            ArrayData::UInt32($v) => $body,
            ArrayData::UInt64($v) => $body,
            ArrayData::Float32($v) => $body,
            ArrayData::Float64($v) => $body,
        }
    };
}

/// Decodes `bytes` (a whole number of elements) into a vector of `$t`.
macro_rules! decode_vec {
    ($t:ty, $bytes:expr, $order:expr) => {{
        const N: usize = std::mem::size_of::<$t>();
        $bytes
            .chunks_exact(N)
            .map(|c| {
                let a: [u8; N] = c.try_into().expect("chunk has element size");
                match $order {
                    ByteOrder::Little => <$t>::from_le_bytes(a),
                    ByteOrder::Big => <$t>::from_be_bytes(a),
                }
            })
            .collect::<Vec<$t>>()
    }};
}

impl ArrayData {
    /// The element type.
    pub fn dtype(&self) -> DType {
        match self {
            ArrayData::Bool(_) => DType::Bool,
            ArrayData::Int8(_) => DType::Int8,
            ArrayData::Int16(_) => DType::Int16,
            ArrayData::Int32(_) => DType::Int32,
            ArrayData::Int64(_) => DType::Int64,
            ArrayData::UInt8(_) => DType::UInt8,
            ArrayData::UInt16(_) => DType::UInt16,
            ArrayData::UInt32(_) => DType::UInt32,
            ArrayData::UInt64(_) => DType::UInt64,
            ArrayData::Float32(_) => DType::Float32,
            ArrayData::Float64(_) => DType::Float64,
        }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        with_data!(self, v => v.len())
    }

    /// Whether there are no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Decodes raw element bytes; `bytes.len()` must be a multiple of the item size.
    pub(crate) fn from_raw(dtype: DType, order: ByteOrder, bytes: &[u8]) -> ArrayData {
        debug_assert_eq!(bytes.len() % dtype.item_size(), 0);
        match dtype {
            DType::Bool => ArrayData::Bool(bytes.iter().map(|&b| b != 0).collect()),
            DType::Int8 => ArrayData::Int8(bytes.iter().map(|&b| b as i8).collect()),
            DType::UInt8 => ArrayData::UInt8(bytes.to_vec()),
            DType::Int16 => ArrayData::Int16(decode_vec!(i16, bytes, order)),
            DType::Int32 => ArrayData::Int32(decode_vec!(i32, bytes, order)),
            DType::Int64 => ArrayData::Int64(decode_vec!(i64, bytes, order)),
            DType::UInt16 => ArrayData::UInt16(decode_vec!(u16, bytes, order)),
            DType::UInt32 => ArrayData::UInt32(decode_vec!(u32, bytes, order)),
            DType::UInt64 => ArrayData::UInt64(decode_vec!(u64, bytes, order)),
            DType::Float32 => ArrayData::Float32(decode_vec!(f32, bytes, order)),
            DType::Float64 => ArrayData::Float64(decode_vec!(f64, bytes, order)),
        }
    }

    /// Writes the values little-endian.
    fn write_le(&self, w: &mut impl Write) -> std::io::Result<()> {
        match self {
            ArrayData::Bool(v) => w.write_all(&v.iter().map(|&b| b as u8).collect::<Vec<_>>()),
            ArrayData::UInt8(v) => w.write_all(v),
            _ => with_data!(self, v => {
                for x in v.iter() {
                    w.write_all(&le_bytes(x))?;
                }
                Ok(())
            }),
        }
    }

    fn reorder<F: Fn(&[usize]) -> Vec<usize>>(&self, permutation: F, shape: &[usize]) -> Self {
        let order = permutation(shape);
        macro_rules! pick {
            ($v:expr) => {
                order.iter().map(|&i| $v[i]).collect()
            };
        }
        match self {
            ArrayData::Bool(v) => ArrayData::Bool(pick!(v)),
            ArrayData::Int8(v) => ArrayData::Int8(pick!(v)),
            ArrayData::Int16(v) => ArrayData::Int16(pick!(v)),
            ArrayData::Int32(v) => ArrayData::Int32(pick!(v)),
            ArrayData::Int64(v) => ArrayData::Int64(pick!(v)),
            ArrayData::UInt8(v) => ArrayData::UInt8(pick!(v)),
            ArrayData::UInt16(v) => ArrayData::UInt16(pick!(v)),
            ArrayData::UInt32(v) => ArrayData::UInt32(pick!(v)),
            ArrayData::UInt64(v) => ArrayData::UInt64(pick!(v)),
            ArrayData::Float32(v) => ArrayData::Float32(pick!(v)),
            ArrayData::Float64(v) => ArrayData::Float64(pick!(v)),
        }
    }
}

/// Little-endian bytes of any element type (bool as one byte).
trait LeBytes {
    fn le(&self) -> Vec<u8>;
}
macro_rules! impl_le {
    ($($t:ty),*) => {$(impl LeBytes for $t { fn le(&self) -> Vec<u8> { self.to_le_bytes().to_vec() } })*};
}
impl_le!(i8, i16, i32, i64, u8, u16, u32, u64, f32, f64);
impl LeBytes for bool {
    fn le(&self) -> Vec<u8> {
        vec![*self as u8]
    }
}
fn le_bytes<T: LeBytes>(x: &T) -> Vec<u8> {
    x.le()
}

/// For each position in C (row-major) order, the position of that element in Fortran
/// (column-major) storage.
fn fortran_positions_in_c_order(shape: &[usize]) -> Vec<usize> {
    let count: usize = shape.iter().product();
    let mut fortran_strides = vec![1usize; shape.len()];
    for axis in 1..shape.len() {
        fortran_strides[axis] = fortran_strides[axis - 1] * shape[axis - 1];
    }
    let mut index = vec![0usize; shape.len()];
    let mut positions = Vec::with_capacity(count);
    for _ in 0..count {
        positions.push(index.iter().zip(&fortran_strides).map(|(i, s)| i * s).sum());
        for axis in (0..shape.len()).rev() {
            index[axis] += 1;
            if index[axis] < shape[axis] {
                break;
            }
            index[axis] = 0;
        }
    }
    positions
}

/// An n-dimensional numpy array held in memory: shape, storage order and typed values.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    shape: Vec<usize>,
    fortran_order: bool,
    data: ArrayData,
    /// File the array came from, so conversion errors can name it.
    origin: Option<Arc<Path>>,
}

impl NpyArray {
    /// Builds an array; `data` holds the values in C order, or Fortran order if
    /// `fortran_order`. Fails when the shape's element count differs from `data.len()`.
    pub fn new(shape: Vec<usize>, data: ArrayData, fortran_order: bool) -> Result<Self> {
        let count = shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or_else(|| Error::InvalidArray(format!("shape {shape:?} overflows")))?;
        if count != data.len() {
            return Err(Error::InvalidArray(format!(
                "shape {shape:?} has {count} elements but {} values were given",
                data.len()
            )));
        }
        Ok(NpyArray {
            shape,
            fortran_order,
            data,
            origin: None,
        })
    }

    /// Reads a whole `.npy` file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_bytes(&bytes, path)
    }

    /// Parses the bytes of a `.npy` file; `origin` names it in errors.
    pub fn from_bytes(bytes: &[u8], origin: &Path) -> Result<Self> {
        let header = Header::parse(bytes, origin)?;
        let data_bytes = &bytes[header.data_offset..];
        header.check_data(data_bytes.len(), origin)?;
        let data = ArrayData::from_raw(header.dtype, header.order, data_bytes);
        Ok(NpyArray {
            shape: header.shape,
            fortran_order: header.fortran_order,
            data,
            origin: Some(Arc::from(origin)),
        })
    }

    /// Dimensions (empty for a 0-d array).
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Element type.
    pub fn dtype(&self) -> DType {
        self.data.dtype()
    }

    /// Whether [`data`](Self::data) is stored in Fortran (column-major) order.
    pub fn fortran_order(&self) -> bool {
        self.fortran_order
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the array has no elements.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The typed values in storage order (see [`fortran_order`](Self::fortran_order)).
    pub fn data(&self) -> &ArrayData {
        &self.data
    }

    /// The file the array was read from, if any.
    pub fn origin(&self) -> Option<&Path> {
        self.origin.as_deref()
    }

    pub(crate) fn set_origin(&mut self, origin: Arc<Path>) {
        self.origin = Some(origin);
    }

    /// Moves the array out of `self` if `take`, leaving an empty array, else clones it.
    pub(crate) fn clone_or_take(&mut self, take: bool) -> Self {
        if take {
            let empty = NpyArray {
                shape: vec![0],
                fortran_order: false,
                data: ArrayData::UInt8(Vec::new()),
                origin: None,
            };
            std::mem::replace(self, empty)
        } else {
            self.clone()
        }
    }

    /// Whether storage order and C order coincide (C order, or at most one axis longer
    /// than 1).
    fn storage_is_c_order(&self) -> bool {
        !self.fortran_order || self.shape.iter().filter(|&&d| d > 1).count() <= 1
    }

    /// The same array with its data in C order.
    pub fn into_c_order(self) -> Self {
        if self.storage_is_c_order() {
            return NpyArray {
                fortran_order: false,
                ..self
            };
        }
        let data = self.data.reorder(fortran_positions_in_c_order, &self.shape);
        NpyArray {
            data,
            fortran_order: false,
            ..self
        }
    }

    /// The data as `&[f32]` in C order, without copying, if it is float32 in C order.
    pub fn as_f32_slice(&self) -> Option<&[f32]> {
        match &self.data {
            ArrayData::Float32(v) if self.storage_is_c_order() => Some(v),
            _ => None,
        }
    }

    /// The data as `&[f64]` in C order, without copying, if it is float64 in C order.
    pub fn as_f64_slice(&self) -> Option<&[f64]> {
        match &self.data {
            ArrayData::Float64(v) if self.storage_is_c_order() => Some(v),
            _ => None,
        }
    }

    /// The data as `&[i64]` in C order, without copying, if it is int64 in C order.
    pub fn as_i64_slice(&self) -> Option<&[i64]> {
        match &self.data {
            ArrayData::Int64(v) if self.storage_is_c_order() => Some(v),
            _ => None,
        }
    }

    fn origin_path(&self) -> PathBuf {
        self.origin
            .as_deref()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from(IN_MEMORY))
    }

    fn conversion_error(&self, message: String) -> Error {
        Error::Conversion {
            path: self.origin_path(),
            message,
        }
    }

    /// Values in C order as `f64` in storage order (private helper of the public
    /// conversions, which then reorder).
    fn c_ordered<T: Copy>(&self, storage: Vec<T>) -> Vec<T> {
        if self.storage_is_c_order() {
            storage
        } else {
            fortran_positions_in_c_order(&self.shape)
                .into_iter()
                .map(|i| storage[i])
                .collect()
        }
    }

    /// All values as `f64`, in C order (integers and bools convert; u64/i64 beyond 2^53
    /// round as numpy's `astype` does).
    #[allow(clippy::unnecessary_cast)] // the generic cast is the identity for float64
    pub fn to_f64_vec(&self) -> Result<Vec<f64>> {
        let storage: Vec<f64> = with_numeric!(&self.data,
            v => v.iter().map(|&x| x as f64).collect(),
            b => b.iter().map(|&x| x as u8 as f64).collect());
        Ok(self.c_ordered(storage))
    }

    /// All values as `f32`, in C order. Integers convert (rounding as numpy does);
    /// a finite float64 too large for float32 is an error rather than a silent infinity.
    #[allow(clippy::unnecessary_cast)] // the generic cast is the identity for float32
    pub fn to_f32_vec(&self) -> Result<Vec<f32>> {
        let storage: Vec<f32> = match &self.data {
            ArrayData::Float64(v) => {
                let mut out = Vec::with_capacity(v.len());
                for (i, &x) in v.iter().enumerate() {
                    let y = x as f32;
                    if y.is_infinite() && x.is_finite() {
                        return Err(self.conversion_error(format!(
                            "float64 value {x} (element {i} in storage order) does not fit float32"
                        )));
                    }
                    out.push(y);
                }
                out
            }
            other => with_numeric!(other,
                v => v.iter().map(|&x| x as f32).collect(),
                b => b.iter().map(|&x| x as u8 as f32).collect()),
        };
        Ok(self.c_ordered(storage))
    }

    /// All values as `i64`, in C order. Floats must be whole numbers in range; uint64
    /// values above `i64::MAX` are an error.
    pub fn to_i64_vec(&self) -> Result<Vec<i64>> {
        let storage: Vec<i64> = match &self.data {
            ArrayData::Bool(v) => v.iter().map(|&b| b as i64).collect(),
            ArrayData::Int8(v) => v.iter().map(|&x| x as i64).collect(),
            ArrayData::Int16(v) => v.iter().map(|&x| x as i64).collect(),
            ArrayData::Int32(v) => v.iter().map(|&x| x as i64).collect(),
            ArrayData::Int64(v) => v.clone(),
            ArrayData::UInt8(v) => v.iter().map(|&x| x as i64).collect(),
            ArrayData::UInt16(v) => v.iter().map(|&x| x as i64).collect(),
            ArrayData::UInt32(v) => v.iter().map(|&x| x as i64).collect(),
            ArrayData::UInt64(v) => v
                .iter()
                .map(|&x| {
                    i64::try_from(x).map_err(|_| {
                        self.conversion_error(format!("uint64 value {x} does not fit int64"))
                    })
                })
                .collect::<Result<_>>()?,
            ArrayData::Float32(v) => v
                .iter()
                .map(|&x| self.float_to_i64(x as f64))
                .collect::<Result<_>>()?,
            ArrayData::Float64(v) => v
                .iter()
                .map(|&x| self.float_to_i64(x))
                .collect::<Result<_>>()?,
        };
        Ok(self.c_ordered(storage))
    }

    fn float_to_i64(&self, x: f64) -> Result<i64> {
        // 2^63 is exactly representable; anything >= it does not fit.
        if x.fract() == 0.0 && x >= -(2f64.powi(63)) && x < 2f64.powi(63) {
            Ok(x as i64)
        } else {
            Err(self.conversion_error(format!("value {x} is not a whole number fitting int64")))
        }
    }

    /// The file contents of this array as `.npy` (format 1.0 unless the header needs 2.0;
    /// values little-endian, storage order kept).
    pub fn to_npy_bytes(&self) -> Vec<u8> {
        let mut out = npy_header(self.dtype(), self.fortran_order, &self.shape);
        out.reserve(self.len() * self.dtype().item_size());
        self.data
            .write_le(&mut out)
            .expect("writing to a Vec cannot fail");
        out
    }

    /// Writes the array as a `.npy` file (atomically).
    pub fn write(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let header = npy_header(self.dtype(), self.fortran_order, &self.shape);
        write_file(path, |w| {
            w.write_all(&header)?;
            self.data.write_le(w)
        })
    }
}

macro_rules! typed_writer {
    ($(#[$doc:meta])* $name:ident, $t:ty, $variant:ident) => {
        $(#[$doc])*
        pub fn $name(path: impl AsRef<Path>, shape: &[usize], data: &[$t]) -> Result<()> {
            let path = path.as_ref();
            let array = NpyArray::new(shape.to_vec(), ArrayData::$variant(data.to_vec()), false)
                .map_err(|e| Error::InvalidInput {
                    path: path.to_path_buf(),
                    message: e.to_string(),
                })?;
            array.write(path)
        }
    };
}

typed_writer!(
    /// Writes C-order float32 values of the given shape as `.npy` (atomically).
    write_f32, f32, Float32
);
typed_writer!(
    /// Writes C-order float64 values of the given shape as `.npy` (atomically).
    write_f64, f64, Float64
);
typed_writer!(
    /// Writes C-order int64 values of the given shape as `.npy` (atomically).
    write_i64, i64, Int64
);
typed_writer!(
    /// Writes C-order int32 values of the given shape as `.npy` (atomically).
    write_i32, i32, Int32
);

/// Python repr of a shape tuple: `()`, `(5,)`, `(2, 3)`.
fn shape_repr(shape: &[usize]) -> String {
    match shape {
        [] => "()".to_string(),
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Magic, version, length and padded header dict, as numpy writes them.
/// The `.npy` header (magic, version, length, dict, padding) for an array of `dtype` and
/// `shape`: format 1.0 unless the dict needs 2.0's longer length field, padded to 64 bytes
/// as numpy pads it. For writers that stream the data after it.
pub fn npy_header(dtype: DType, fortran_order: bool, shape: &[usize]) -> Vec<u8> {
    let dict = format!(
        "{{'descr': '{}', 'fortran_order': {}, 'shape': {}, }}",
        dtype.descr(),
        if fortran_order { "True" } else { "False" },
        shape_repr(shape)
    );
    let padded = |prefix: usize| {
        let unpadded = prefix + dict.len() + 1;
        dict.len() + 1 + (HEADER_ALIGN - unpadded % HEADER_ALIGN) % HEADER_ALIGN
    };
    let (version, prefix) = if padded(10) <= u16::MAX as usize {
        (1u8, 10)
    } else {
        (2u8, 12)
    };
    let header_len = padded(prefix);
    let mut out = Vec::with_capacity(prefix + header_len);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[version, 0]);
    if version == 1 {
        out.extend_from_slice(&(header_len as u16).to_le_bytes());
    } else {
        out.extend_from_slice(&(header_len as u32).to_le_bytes());
    }
    out.extend_from_slice(dict.as_bytes());
    out.resize(prefix + header_len - 1, b' ');
    out.push(b'\n');
    out
}

/// A parsed `.npy` header.
#[derive(Debug, Clone)]
pub(crate) struct Header {
    pub dtype: DType,
    pub order: ByteOrder,
    pub fortran_order: bool,
    pub shape: Vec<usize>,
    /// Byte offset of the first element.
    pub data_offset: usize,
}

impl Header {
    /// Parses the header at the start of `bytes` (which may be just a prefix of the file).
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Header> {
        if bytes.len() < 10 || &bytes[..6] != MAGIC {
            return Err(Error::npy(
                path,
                "not an npy file (missing \\x93NUMPY magic)",
            ));
        }
        let (major, minor) = (bytes[6], bytes[7]);
        let (len_size, utf8) = match (major, minor) {
            (1, 0) => (2, false),
            (2, 0) => (4, false),
            (3, 0) => (4, true),
            _ => {
                return Err(Error::npy(
                    path,
                    format!("unsupported format version {major}.{minor}"),
                ));
            }
        };
        let prefix = 8 + len_size;
        if bytes.len() < prefix {
            return Err(Error::npy(path, "file ends inside the header"));
        }
        let header_len = if len_size == 2 {
            u16::from_le_bytes([bytes[8], bytes[9]]) as usize
        } else {
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize
        };
        let data_offset = prefix
            .checked_add(header_len)
            .filter(|&end| end <= bytes.len())
            .ok_or_else(|| {
                Error::npy(
                    path,
                    format!(
                        "header claims {header_len} bytes but the file holds only {}",
                        bytes.len() - prefix
                    ),
                )
            })?;
        let raw = &bytes[prefix..data_offset];
        let text: String = if utf8 {
            std::str::from_utf8(raw)
                .map_err(|_| Error::npy(path, "header is not valid UTF-8"))?
                .to_string()
        } else {
            raw.iter().map(|&b| b as char).collect()
        };
        let dict = HeaderDict::parse(&text).map_err(|m| {
            Error::npy(path, format!("malformed header {:?}: {m}", text.trim_end()))
        })?;
        let (dtype, order) =
            DType::parse_descr(&dict.descr).ok_or_else(|| Error::UnsupportedDtype {
                path: path.to_path_buf(),
                descr: dict.descr.clone(),
            })?;
        Ok(Header {
            dtype,
            order,
            fortran_order: dict.fortran_order,
            shape: dict.shape,
            data_offset,
        })
    }

    /// Number of elements the header claims.
    pub fn count(&self, path: &Path) -> Result<usize> {
        // The dimensions other than zeros must multiply without overflow too, as numpy
        // requires: a row of (0, 2^32, 2^32) would otherwise hold 2^64 elements.
        let overflow = || Error::npy(path, format!("shape {:?} overflows", self.shape));
        self.shape
            .iter()
            .filter(|&&d| d != 0)
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or_else(overflow)?;
        Ok(self.shape.iter().product())
    }

    /// Number of data bytes the header claims.
    pub fn data_len(&self, path: &Path) -> Result<usize> {
        self.count(path)?
            .checked_mul(self.dtype.item_size())
            .ok_or_else(|| Error::npy(path, format!("shape {:?} overflows", self.shape)))
    }

    /// Checks that the `available` bytes after the header are exactly the data the header
    /// claims (both readers, so they accept the same files).
    pub fn check_data(&self, available: usize, path: &Path) -> Result<()> {
        let expected = self.data_len(path)?;
        if available < expected {
            return Err(Error::npy(
                path,
                format!(
                    "header claims {expected} bytes of data (shape {:?}, {}) but the file holds only {available} (truncated?)",
                    self.shape, self.dtype
                ),
            ));
        }
        if available > expected {
            return Err(Error::npy(
                path,
                format!(
                    "{} unexpected bytes after the {expected} bytes of data (shape {:?}, {})",
                    available - expected,
                    self.shape,
                    self.dtype
                ),
            ));
        }
        Ok(())
    }
}

/// The three keys of a header dict.
struct HeaderDict {
    descr: String,
    fortran_order: bool,
    shape: Vec<usize>,
}

/// A Python literal, as far as npy headers use them.
enum Literal {
    Str(String),
    Bool(bool),
    Int(usize),
    Tuple(Vec<Literal>),
    /// A list (structured dtype descriptors); never supported, kept for the message.
    List,
}

impl HeaderDict {
    fn parse(text: &str) -> std::result::Result<HeaderDict, String> {
        let mut parser = LiteralParser {
            chars: text.chars().collect(),
            pos: 0,
        };
        parser.skip_ws();
        parser.expect('{')?;
        let (mut descr, mut fortran_order, mut shape) = (None, None, None);
        loop {
            parser.skip_ws();
            if parser.eat('}') {
                break;
            }
            let key = match parser.literal()? {
                Literal::Str(s) => s,
                _ => return Err("dict keys must be strings".into()),
            };
            parser.skip_ws();
            parser.expect(':')?;
            parser.skip_ws();
            let value = parser.literal()?;
            match (key.as_str(), value) {
                ("descr", Literal::Str(s)) => descr = Some(s),
                ("descr", Literal::List) => {
                    return Err("structured dtypes are not supported".into());
                }
                ("fortran_order", Literal::Bool(b)) => fortran_order = Some(b),
                ("shape", Literal::Tuple(items)) => {
                    let dims = items
                        .into_iter()
                        .map(|item| match item {
                            Literal::Int(n) => Ok(n),
                            _ => Err("shape entries must be non-negative integers".to_string()),
                        })
                        .collect::<std::result::Result<Vec<_>, _>>()?;
                    shape = Some(dims);
                }
                (k @ ("descr" | "fortran_order" | "shape"), _) => {
                    return Err(format!("key '{k}' has a value of the wrong type"));
                }
                (k, _) => return Err(format!("unexpected key '{k}'")),
            }
            parser.skip_ws();
            if !parser.eat(',') {
                parser.skip_ws();
                parser.expect('}')?;
                break;
            }
        }
        Ok(HeaderDict {
            descr: descr.ok_or("missing 'descr'")?,
            fortran_order: fortran_order.ok_or("missing 'fortran_order'")?,
            shape: shape.ok_or("missing 'shape'")?,
        })
    }
}

struct LiteralParser {
    chars: Vec<char>,
    pos: usize,
}

impl LiteralParser {
    fn peek(&self) -> Option<char> {
        self.chars.get(self.pos).copied()
    }

    fn skip_ws(&mut self) {
        while self.peek().is_some_and(char::is_whitespace) {
            self.pos += 1;
        }
    }

    fn eat(&mut self, c: char) -> bool {
        if self.peek() == Some(c) {
            self.pos += 1;
            true
        } else {
            false
        }
    }

    fn expect(&mut self, c: char) -> std::result::Result<(), String> {
        if self.eat(c) {
            Ok(())
        } else {
            Err(match self.peek() {
                Some(found) => format!("expected '{c}' at position {}, found '{found}'", self.pos),
                None => format!("expected '{c}' but the header ended"),
            })
        }
    }

    fn literal(&mut self) -> std::result::Result<Literal, String> {
        match self.peek() {
            Some(q @ ('\'' | '"')) => {
                self.pos += 1;
                let start = self.pos;
                while self.peek().is_some_and(|c| c != q) {
                    self.pos += 1;
                }
                let s: String = self.chars[start..self.pos].iter().collect();
                self.expect(q)?;
                Ok(Literal::Str(s))
            }
            Some('(') => {
                self.pos += 1;
                let mut items = Vec::new();
                loop {
                    self.skip_ws();
                    if self.eat(')') {
                        break;
                    }
                    items.push(self.literal()?);
                    self.skip_ws();
                    if !self.eat(',') {
                        self.skip_ws();
                        self.expect(')')?;
                        break;
                    }
                }
                Ok(Literal::Tuple(items))
            }
            Some('[') => Ok(Literal::List),
            Some(c) if c.is_ascii_digit() => {
                let start = self.pos;
                while self.peek().is_some_and(|c| c.is_ascii_digit()) {
                    self.pos += 1;
                }
                let digits: String = self.chars[start..self.pos].iter().collect();
                // Python 2 wrote long integers with an `L` suffix.
                self.eat('L');
                digits
                    .parse()
                    .map(Literal::Int)
                    .map_err(|_| format!("integer {digits} is too large"))
            }
            _ => {
                for (word, value) in [("True", true), ("False", false)] {
                    let end = self.pos + word.len();
                    if end <= self.chars.len()
                        && self.chars[self.pos..end].iter().copied().eq(word.chars())
                    {
                        self.pos = end;
                        return Ok(Literal::Bool(value));
                    }
                }
                Err(format!("unexpected value at position {}", self.pos))
            }
        }
    }
}

/// A memory-mapped `.npy` file: opening reads only the header, rows of the first axis
/// are read (or borrowed) on demand. For data sets too large to load, such as VOCASET's
/// `data_verts.npy` (123341 x 5023 x 3 float32).
pub struct NpyMmap {
    path: PathBuf,
    mmap: memmap2::Mmap,
    header: Header,
    /// Elements per row of the first axis (product of the other dimensions).
    row_len: usize,
}

impl fmt::Debug for NpyMmap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("NpyMmap")
            .field("path", &self.path)
            .field("shape", &self.header.shape)
            .field("dtype", &self.header.dtype)
            .field("fortran_order", &self.header.fortran_order)
            .finish()
    }
}

impl NpyMmap {
    /// Maps the file and checks its header against its length.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        // SAFETY: the map is read-only; as with any mmap, another process truncating the
        // file while it is mapped would be undefined behaviour, which we accept for
        // read-only dataset files.
        let mmap = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
        let header = Header::parse(&mmap, path)?;
        header.check_data(mmap.len() - header.data_offset, path)?;
        let row_len = header.shape.iter().skip(1).product();
        Ok(NpyMmap {
            path: path.to_path_buf(),
            mmap,
            header,
            row_len,
        })
    }

    /// The mapped file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Dimensions (empty for a 0-d array).
    pub fn shape(&self) -> &[usize] {
        &self.header.shape
    }

    /// Element type.
    pub fn dtype(&self) -> DType {
        self.header.dtype
    }

    /// Byte order of the stored values.
    pub fn byte_order(&self) -> ByteOrder {
        self.header.order
    }

    /// Whether the file stores values in Fortran order.
    pub fn fortran_order(&self) -> bool {
        self.header.fortran_order
    }

    /// Number of rows (length of the first axis; 1 for a 0-d array).
    pub fn len(&self) -> usize {
        self.header.shape.first().copied().unwrap_or(1)
    }

    /// Whether the first axis is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Elements per row (product of all dimensions but the first).
    pub fn row_len(&self) -> usize {
        self.row_len
    }

    fn data(&self) -> &[u8] {
        let end =
            self.header.data_offset + self.row_len * self.len() * self.header.dtype.item_size();
        &self.mmap[self.header.data_offset..end]
    }

    fn check_rows(&self, rows: &Range<usize>) -> Result<()> {
        if rows.start > rows.end || rows.end > self.len() {
            return Err(Error::npy(
                &self.path,
                format!(
                    "rows {}..{} are out of range for {} rows",
                    rows.start,
                    rows.end,
                    self.len()
                ),
            ));
        }
        Ok(())
    }

    /// Rows `rows` as a borrowed `&[f32]` (C order), without copying, when the file is
    /// little-endian float32 in C order (the common case); `None` otherwise, or if the
    /// range is out of bounds.
    pub fn rows_f32_slice(&self, rows: Range<usize>) -> Option<&[f32]> {
        if self.check_rows(&rows).is_err()
            || self.header.dtype != DType::Float32
            || self.header.order != ByteOrder::Little
            || ByteOrder::NATIVE != ByteOrder::Little
            || (self.header.fortran_order
                && self.header.shape.iter().filter(|&&d| d > 1).count() > 1)
        {
            return None;
        }
        let bytes = &self.data()[rows.start * self.row_len * 4..rows.end * self.row_len * 4];
        // SAFETY: every bit pattern is a valid f32; align_to only reinterprets the aligned
        // middle part, and we use it only if there is no unaligned prefix or suffix.
        let (prefix, floats, suffix) = unsafe { bytes.align_to::<f32>() };
        (prefix.is_empty() && suffix.is_empty()).then_some(floats)
    }

    /// Copies rows `rows` into `out` as f32 in C order, converting from the file's dtype,
    /// byte order and storage order. `out.len()` must be `rows.len() * row_len()`.
    pub fn read_rows_f32(&self, rows: Range<usize>, out: &mut [f32]) -> Result<()> {
        self.check_rows(&rows)?;
        let wanted = (rows.end - rows.start) * self.row_len;
        if out.len() != wanted {
            return Err(Error::npy(
                &self.path,
                format!(
                    "output buffer holds {} values but rows {}..{} have {wanted}",
                    out.len(),
                    rows.start,
                    rows.end
                ),
            ));
        }
        if rows.is_empty() {
            // Found by fuzzing: with no rows, the trailing dimensions may multiply to 2^32
            // with no data behind them; their positions are not needed.
            return Ok(());
        }
        if let Some(slice) = self.rows_f32_slice(rows.clone()) {
            out.copy_from_slice(slice);
            return Ok(());
        }
        let item = self.header.dtype.item_size();
        let data = self.data();
        let fortran =
            self.header.fortran_order && self.header.shape.iter().filter(|&&d| d > 1).count() > 1;
        if !fortran {
            let bytes = &data[rows.start * self.row_len * item..rows.end * self.row_len * item];
            for (dst, src) in out.iter_mut().zip(bytes.chunks_exact(item)) {
                *dst = element_as_f64(self.header.dtype, self.header.order, src) as f32;
            }
            return Ok(());
        }
        // Fortran order: element (i, j) of the (rows x row_len) view sits at i + n_rows * f(j),
        // where f(j) is j's Fortran position within the trailing dimensions.
        let n_rows = self.len();
        let trailing = fortran_positions_in_c_order(&self.header.shape[1..]);
        for (k, row) in rows.enumerate() {
            for (j, &f) in trailing.iter().enumerate() {
                let offset = (row + n_rows * f) * item;
                out[k * self.row_len + j] = element_as_f64(
                    self.header.dtype,
                    self.header.order,
                    &data[offset..offset + item],
                ) as f32;
            }
        }
        Ok(())
    }

    /// Copies row `row` of the first axis into `out` (`row_len()` values) as f32.
    pub fn row_f32(&self, row: usize, out: &mut [f32]) -> Result<()> {
        self.read_rows_f32(row..row + 1, out)
    }

    /// Loads the whole array into memory.
    pub fn to_array(&self) -> NpyArray {
        let data = ArrayData::from_raw(self.header.dtype, self.header.order, self.data_all());
        NpyArray {
            shape: self.header.shape.clone(),
            fortran_order: self.header.fortran_order,
            data,
            origin: Some(Arc::from(self.path.as_path())),
        }
    }

    fn data_all(&self) -> &[u8] {
        let n = self.header.shape.iter().product::<usize>() * self.header.dtype.item_size();
        &self.mmap[self.header.data_offset..self.header.data_offset + n]
    }
}

/// Decodes one element's bytes as f64.
fn element_as_f64(dtype: DType, order: ByteOrder, bytes: &[u8]) -> f64 {
    macro_rules! get {
        ($t:ty) => {{
            let a = bytes.try_into().expect("element size");
            (match order {
                ByteOrder::Little => <$t>::from_le_bytes(a),
                ByteOrder::Big => <$t>::from_be_bytes(a),
            }) as f64
        }};
    }
    match dtype {
        DType::Bool => (bytes[0] != 0) as u8 as f64,
        DType::Int8 => bytes[0] as i8 as f64,
        DType::UInt8 => bytes[0] as f64,
        DType::Int16 => get!(i16),
        DType::Int32 => get!(i32),
        DType::Int64 => get!(i64),
        DType::UInt16 => get!(u16),
        DType::UInt32 => get!(u32),
        DType::UInt64 => get!(u64),
        DType::Float32 => get!(f32),
        DType::Float64 => get!(f64),
    }
}
