//! A safe reader for the Python pickles research datasets ship: dicts, lists, tuples,
//! sets, strings, bytes, numbers and numpy arrays / scalars, protocols 0 to 5, Python 2
//! pickles included (their `str` values read as latin1, as `pickle.load(...,
//! encoding="latin1")` does).
//!
//! Nothing is ever executed. Pickles name Python callables ("globals") and ask for them to
//! be called; this reader recognises only a fixed whitelist of numpy array
//! reconstruction and plain-data constructors and rebuilds their results itself. Any other
//! global is a [`Error::ForbiddenGlobal`]. Lengths in the stream are checked against the
//! bytes actually present, and nesting depth and output size are bounded, so a malicious
//! or truncated pickle gives an error, never a crash or a huge allocation.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use crate::error::{Error, Result};
use crate::npy::{ArrayData, ByteOrder, DType, NpyArray};
use crate::pickle_opcodes::*;

/// Deepest nesting of containers accepted (guards the recursion that builds values).
const MAX_DEPTH: usize = 512;
/// Parts of dict keys (see `Machine::key_parts_left`) per byte of the file, beyond a fixed
/// allowance: an honest key's every part is at least one opcode.
const KEY_PARTS_PER_FILE_BYTE: usize = 1;
/// Key parts any file may have beyond those (a part takes ~64 bytes as a `Key`: 1 MiB).
const KEY_PARTS_ALLOWANCE: usize = 1 << 14;
/// Bytes of built values any file may have beyond `VALUE_BYTES_PER_FILE_BYTE` per byte.
/// With the keys' allowance and the object graph this keeps a file's peak under 4 MiB plus
/// a multiple of its size (a 48-byte tree of shared tuples held 4.26 MB with 4 MiB here).
const VALUE_ALLOWANCE: usize = 2 << 20;

/// Bytes of built values allowed per byte of the file (see [`from_bytes`]).
const VALUE_BYTES_PER_FILE_BYTE: usize = 64;

/// A decoded Python value.
#[derive(Debug, Clone, PartialEq)]
pub enum PyValue {
    None,
    Bool(bool),
    /// A Python int that fits `i64` (larger ones are rejected).
    Int(i64),
    Float(f64),
    /// A Python 3 `str`, or a Python 2 `str` decoded as latin1.
    Str(String),
    /// `bytes` or `bytearray`.
    Bytes(Vec<u8>),
    /// A list, set or frozenset.
    List(Vec<PyValue>),
    Tuple(Vec<PyValue>),
    /// A dict (or OrderedDict) in insertion order.
    Dict(Vec<(PyValue, PyValue)>),
    /// A numpy array; numpy scalars (`np.float32(1.5)`) are 0-d arrays.
    Array(NpyArray),
}

impl PyValue {
    /// Python's name for the value's type, for messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            PyValue::None => "None",
            PyValue::Bool(_) => "bool",
            PyValue::Int(_) => "int",
            PyValue::Float(_) => "float",
            PyValue::Str(_) => "str",
            PyValue::Bytes(_) => "bytes",
            PyValue::List(_) => "list",
            PyValue::Tuple(_) => "tuple",
            PyValue::Dict(_) => "dict",
            PyValue::Array(a) if a.shape().is_empty() => "numpy scalar",
            PyValue::Array(_) => "numpy.ndarray",
        }
    }

    /// Whether the value is `None`.
    pub fn is_none(&self) -> bool {
        matches!(self, PyValue::None)
    }

    /// A bool (or a numpy bool scalar).
    pub fn as_bool(&self) -> Option<bool> {
        match self {
            PyValue::Bool(b) => Some(*b),
            PyValue::Array(a) if a.shape().is_empty() => match a.data() {
                ArrayData::Bool(v) => Some(v[0]),
                _ => None,
            },
            _ => None,
        }
    }

    /// An int, bool, or numpy integer scalar as `i64`.
    pub fn as_i64(&self) -> Option<i64> {
        match self {
            PyValue::Int(i) => Some(*i),
            PyValue::Bool(b) => Some(*b as i64),
            PyValue::Array(a) if a.shape().is_empty() && !is_float(a.dtype()) => {
                a.to_i64_vec().ok().map(|v| v[0])
            }
            _ => None,
        }
    }

    /// A float, int, bool, or numpy numeric scalar as `f64`.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            PyValue::Float(f) => Some(*f),
            PyValue::Int(i) => Some(*i as f64),
            PyValue::Bool(b) => Some(*b as u8 as f64),
            PyValue::Array(a) if a.shape().is_empty() => a.to_f64_vec().ok().map(|v| v[0]),
            _ => None,
        }
    }

    /// A string.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            PyValue::Str(s) => Some(s),
            _ => None,
        }
    }

    /// Bytes or a bytearray.
    pub fn as_bytes(&self) -> Option<&[u8]> {
        match self {
            PyValue::Bytes(b) => Some(b),
            _ => None,
        }
    }

    /// The items of a list, set or tuple.
    pub fn as_list(&self) -> Option<&[PyValue]> {
        match self {
            PyValue::List(v) | PyValue::Tuple(v) => Some(v),
            _ => None,
        }
    }

    /// The (key, value) pairs of a dict, in insertion order.
    pub fn as_dict(&self) -> Option<&[(PyValue, PyValue)]> {
        match self {
            PyValue::Dict(items) => Some(items),
            _ => None,
        }
    }

    /// A numpy array (or numpy scalar, as a 0-d array).
    pub fn as_array(&self) -> Option<&NpyArray> {
        match self {
            PyValue::Array(a) => Some(a),
            _ => None,
        }
    }

    /// The numpy array, by value.
    pub fn into_array(self) -> Option<NpyArray> {
        match self {
            PyValue::Array(a) => Some(a),
            _ => None,
        }
    }

    /// In a dict, the value under the string key `key`.
    pub fn get(&self, key: &str) -> Option<&PyValue> {
        self.as_dict()?
            .iter()
            .find(|(k, _)| k.as_str() == Some(key))
            .map(|(_, v)| v)
    }

    /// In a dict, the value under the integer key `key`.
    pub fn get_int(&self, key: i64) -> Option<&PyValue> {
        self.as_dict()?
            .iter()
            .find(|(k, _)| matches!(k, PyValue::Int(i) if *i == key))
            .map(|(_, v)| v)
    }

    /// In a dict, the string keys in insertion order (other keys are skipped).
    pub fn str_keys(&self) -> Vec<&str> {
        self.as_dict()
            .map(|items| items.iter().filter_map(|(k, _)| k.as_str()).collect())
            .unwrap_or_default()
    }
}

fn is_float(dtype: DType) -> bool {
    matches!(dtype, DType::Float32 | DType::Float64)
}

/// Reads and decodes a pickle file.
pub fn read(path: impl AsRef<Path>) -> Result<PyValue> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    from_bytes(&bytes, path)
}

/// Decodes pickle bytes; `origin` names the source in errors.
pub fn from_bytes(bytes: &[u8], origin: &Path) -> Result<PyValue> {
    let mut machine = Machine {
        input: bytes,
        pos: 0,
        op_start: 0,
        origin,
        origin_arc: Arc::from(origin),
        objects: Vec::new(),
        stack: Vec::new(),
        marks: Vec::new(),
        memo: HashMap::new(),
        key_parts_left: bytes
            .len()
            .saturating_mul(KEY_PARTS_PER_FILE_BYTE)
            .saturating_add(KEY_PARTS_ALLOWANCE),
    };
    let root = machine.run()?;
    let refs = machine.reference_counts(root);
    // Shared references (memo GETs) are copied when values are built; bound the bytes the
    // built values take so that a pickle referencing one object many times cannot expand
    // without limit. Unshared values take at most a few dozen bytes per byte of the file (a
    // 2-byte BININT1 becomes one PyValue), so honest files stay far inside this.
    let mut budget = bytes
        .len()
        .saturating_mul(VALUE_BYTES_PER_FILE_BYTE)
        .saturating_add(VALUE_ALLOWANCE);
    machine.value(root, 0, &mut budget, &refs)
}

type Id = usize;

/// Callables from the whitelist.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Callable {
    /// `numpy.core.multiarray._reconstruct(ndarray, shape, typecode)`: an empty array
    /// whose state BUILD then sets.
    Reconstruct,
    /// The `numpy.ndarray` class (argument of `_reconstruct`).
    NdArray,
    /// `numpy.dtype(descr, align, copy)`.
    DTypeClass,
    /// `numpy.core.numeric._frombuffer(buffer, dtype, shape, order)` (protocol 5).
    FromBuffer,
    /// `numpy.core.multiarray.scalar(dtype, bytes)`: a numpy scalar.
    Scalar,
    /// `_codecs.encode(str, "latin1")`: how protocol 2 carries Python 3 bytes.
    CodecsEncode,
    OrderedDict,
    Set,
    FrozenSet,
    Bytes,
    ByteArray,
}

fn whitelisted(module: &str, name: &str) -> Option<Callable> {
    Some(match (module, name) {
        ("numpy.core.multiarray" | "numpy._core.multiarray", "_reconstruct") => {
            Callable::Reconstruct
        }
        ("numpy.core.multiarray" | "numpy._core.multiarray", "scalar") => Callable::Scalar,
        ("numpy.core.numeric" | "numpy._core.numeric", "_frombuffer") => Callable::FromBuffer,
        ("numpy", "ndarray") => Callable::NdArray,
        ("numpy", "dtype") => Callable::DTypeClass,
        ("_codecs", "encode") => Callable::CodecsEncode,
        ("collections", "OrderedDict") => Callable::OrderedDict,
        ("builtins" | "__builtin__", "set") => Callable::Set,
        ("builtins" | "__builtin__", "frozenset") => Callable::FrozenSet,
        ("builtins" | "__builtin__", "bytes") => Callable::Bytes,
        ("builtins" | "__builtin__", "bytearray") => Callable::ByteArray,
        _ => return None,
    })
}

/// Objects as the machine builds them; containers refer to other objects by id so that
/// memoised objects can be filled in after they are first referenced, as pickle does.
#[derive(Debug)]
enum Obj {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    /// A Python 3 `str` from a binary opcode, as UTF-8 not yet validated.
    Utf8(Vec<u8>),
    /// A Python 2 `str`: raw bytes, text (latin1) as a value, bytes as array data.
    Py2Str(Vec<u8>),
    Bytes(Vec<u8>),
    List(Vec<Id>),
    Tuple(Vec<Id>),
    Set(Vec<Id>),
    Dict(DictObj),
    Array(NpyArray),
    Callable(Callable),
    DType(DType, ByteOrder),
    /// An ndarray made by `_reconstruct`, waiting for BUILD to set its contents.
    PendingArray,
}

#[derive(Debug, Default)]
struct DictObj {
    items: Vec<(Id, Id)>,
    /// Position of each hashable key in `items`, so repeated keys replace as in Python.
    index: HashMap<Key, usize>,
}

/// Python equality for the key types datasets use (1 == 1.0 == True).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Key {
    None,
    Int(i64),
    FloatBits(u64),
    Str(String),
    Bytes(Vec<u8>),
    Tuple(Vec<Key>),
}

struct Machine<'a> {
    input: &'a [u8],
    pos: usize,
    /// Offset of the opcode being executed, for messages.
    op_start: usize,
    origin: &'a Path,
    origin_arc: Arc<Path>,
    objects: Vec<Obj>,
    stack: Vec<Id>,
    /// Stack lengths at each MARK.
    marks: Vec<usize>,
    memo: HashMap<u64, Id>,
    /// Dict keys are compared by value, so a tuple key is expanded into a [`Key`]; a key
    /// made of shared references (a tuple of a tuple of ... the same tuple, 2^depth parts
    /// from a few bytes) must not expand without limit. Counts down the parts of all keys.
    key_parts_left: usize,
}

impl<'a> Machine<'a> {
    fn error(&self, message: impl std::fmt::Display) -> Error {
        Error::Pickle {
            path: self.origin.to_path_buf(),
            message: format!("at byte {}: {message}", self.op_start),
        }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.input.len());
        match end {
            Some(end) => {
                let slice = &self.input[self.pos..end];
                self.pos = end;
                Ok(slice)
            }
            None => Err(self.error(format!(
                "needs {n} more bytes but only {} remain (truncated?)",
                self.input.len() - self.pos
            ))),
        }
    }

    fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }

    fn u16(&mut self) -> Result<u16> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().unwrap()))
    }

    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }

    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }

    fn len_u64(&mut self) -> Result<usize> {
        let n = self.u64()?;
        usize::try_from(n).map_err(|_| self.error(format!("length {n} is too large")))
    }

    /// A text-protocol argument: bytes up to (not including) the next newline.
    fn line(&mut self) -> Result<&'a [u8]> {
        let rest = &self.input[self.pos..];
        match rest.iter().position(|&b| b == b'\n') {
            Some(n) => {
                self.pos += n + 1;
                Ok(&rest[..n])
            }
            None => Err(self.error("missing end of line (truncated?)")),
        }
    }

    fn line_str(&mut self) -> Result<&'a str> {
        let line = self.line()?;
        std::str::from_utf8(line).map_err(|_| self.error("text argument is not valid UTF-8"))
    }

    fn alloc(&mut self, obj: Obj) -> Id {
        self.objects.push(obj);
        self.objects.len() - 1
    }

    fn push(&mut self, obj: Obj) {
        let id = self.alloc(obj);
        self.stack.push(id);
    }

    fn pop(&mut self) -> Result<Id> {
        if self.marks.last().is_some_and(|&m| m >= self.stack.len()) {
            return Err(self.error("stack underflow (pops past a MARK)"));
        }
        self.stack
            .pop()
            .ok_or_else(|| self.error("stack underflow"))
    }

    fn top(&self) -> Result<Id> {
        self.stack
            .last()
            .copied()
            .ok_or_else(|| self.error("stack is empty"))
    }

    /// Pops everything above the topmost MARK, and the mark.
    fn pop_mark(&mut self) -> Result<Vec<Id>> {
        let mark = self
            .marks
            .pop()
            .ok_or_else(|| self.error("no MARK on the stack"))?;
        Ok(self.stack.split_off(mark))
    }

    fn memo_put(&mut self, index: u64) -> Result<()> {
        let id = self.top()?;
        self.memo.insert(index, id);
        Ok(())
    }

    fn memo_get(&mut self, index: u64) -> Result<()> {
        let id = *self
            .memo
            .get(&index)
            .ok_or_else(|| self.error(format!("memo entry {index} was never stored")))?;
        self.stack.push(id);
        Ok(())
    }

    fn text_index(&mut self) -> Result<u64> {
        let line = self.line_str()?;
        line.trim()
            .parse()
            .map_err(|_| self.error(format!("bad memo index {line:?}")))
    }

    fn run(&mut self) -> Result<Id> {
        loop {
            self.op_start = self.pos;
            let op = self
                .take(1)
                .map_err(|_| self.error("pickle ends without STOP (truncated?)"))?[0];
            if op == STOP {
                return self.pop();
            }
            // Each group handles its own opcodes and says whether `op` was one of them.
            let handled = self.control_op(op)?
                || self.memo_op(op)?
                || self.number_op(op)?
                || self.string_op(op)?
                || self.container_op(op)?
                || self.call_op(op)?;
            if !handled {
                return Err(self.refusal(op));
            }
        }
    }

    /// Protocol framing and stack control (STOP is handled by [`Machine::run`]).
    fn control_op(&mut self, op: u8) -> Result<bool> {
        match op {
            PROTO => {
                let version = self.u8()?;
                if version > 5 {
                    return Err(self.error(format!("unsupported pickle protocol {version}")));
                }
            }
            FRAME => {
                // Only a read-ahead hint; the ops inside follow inline.
                self.u64()?;
            }
            MARK => self.marks.push(self.stack.len()),
            POP => {
                if self.marks.last() == Some(&self.stack.len()) {
                    self.marks.pop();
                } else {
                    self.pop()?;
                }
            }
            POP_MARK => {
                self.pop_mark()?;
            }
            DUP => {
                let id = self.top()?;
                self.stack.push(id);
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    fn memo_op(&mut self, op: u8) -> Result<bool> {
        match op {
            PUT => {
                let index = self.text_index()?;
                self.memo_put(index)?;
            }
            BINPUT => {
                let index = self.u8()? as u64;
                self.memo_put(index)?;
            }
            LONG_BINPUT => {
                let index = self.u32()? as u64;
                self.memo_put(index)?;
            }
            MEMOIZE => {
                let index = self.memo.len() as u64;
                self.memo_put(index)?;
            }
            GET => {
                let index = self.text_index()?;
                self.memo_get(index)?;
            }
            BINGET => {
                let index = self.u8()? as u64;
                self.memo_get(index)?;
            }
            LONG_BINGET => {
                let index = self.u32()? as u64;
                self.memo_get(index)?;
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// None, booleans, integers and floats.
    fn number_op(&mut self, op: u8) -> Result<bool> {
        match op {
            NONE => self.push(Obj::None),
            NEWTRUE => self.push(Obj::Bool(true)),
            NEWFALSE => self.push(Obj::Bool(false)),
            INT => {
                let line = self.line_str()?;
                let obj = match line {
                    "00" => Obj::Bool(false),
                    "01" => Obj::Bool(true),
                    _ => Obj::Int(self.parse_int_text(line)?),
                };
                self.push(obj);
            }
            LONG => {
                let line = self.line_str()?;
                let value = self.parse_int_text(line.strip_suffix('L').unwrap_or(line))?;
                self.push(Obj::Int(value));
            }
            BININT => {
                let v = i32::from_le_bytes(self.take(4)?.try_into().unwrap());
                self.push(Obj::Int(v as i64));
            }
            BININT1 => {
                let v = self.u8()?;
                self.push(Obj::Int(v as i64));
            }
            BININT2 => {
                let v = self.u16()?;
                self.push(Obj::Int(v as i64));
            }
            LONG1 => {
                let n = self.u8()? as usize;
                let bytes = self.take(n)?;
                let value = self.long_bytes(bytes)?;
                self.push(Obj::Int(value));
            }
            LONG4 => {
                let n = i32::from_le_bytes(self.take(4)?.try_into().unwrap());
                let n =
                    usize::try_from(n).map_err(|_| self.error("LONG4 with a negative length"))?;
                let bytes = self.take(n)?;
                let value = self.long_bytes(bytes)?;
                self.push(Obj::Int(value));
            }
            FLOAT => {
                let line = self.line_str()?;
                let value: f64 = line
                    .trim()
                    .parse()
                    .map_err(|_| self.error(format!("bad float {line:?}")))?;
                self.push(Obj::Float(value));
            }
            BINFLOAT => {
                let v = f64::from_be_bytes(self.take(8)?.try_into().unwrap());
                self.push(Obj::Float(v));
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// Python 2 strings, unicode strings and bytes.
    fn string_op(&mut self, op: u8) -> Result<bool> {
        match op {
            STRING => {
                let line = self.line()?;
                let bytes = self.python2_string_literal(line)?;
                self.push(Obj::Py2Str(bytes));
            }
            BINSTRING => {
                let n = self.u32()? as usize;
                let bytes = self.take(n)?.to_vec();
                self.push(Obj::Py2Str(bytes));
            }
            SHORT_BINSTRING => {
                let n = self.u8()? as usize;
                let bytes = self.take(n)?.to_vec();
                self.push(Obj::Py2Str(bytes));
            }
            UNICODE => {
                let line = self.line()?;
                let text = self.raw_unicode_escape(line)?;
                self.push(Obj::Str(text));
            }
            BINUNICODE => {
                let n = self.u32()? as usize;
                self.push_utf8(n)?;
            }
            SHORT_BINUNICODE => {
                let n = self.u8()? as usize;
                self.push_utf8(n)?;
            }
            BINUNICODE8 => {
                let n = self.len_u64()?;
                self.push_utf8(n)?;
            }
            SHORT_BINBYTES => {
                let n = self.u8()? as usize;
                let bytes = self.take(n)?.to_vec();
                self.push(Obj::Bytes(bytes));
            }
            BINBYTES => {
                let n = self.u32()? as usize;
                let bytes = self.take(n)?.to_vec();
                self.push(Obj::Bytes(bytes));
            }
            // Protocol 5 in-band buffers.
            BINBYTES8 | BYTEARRAY8 => {
                let n = self.len_u64()?;
                let bytes = self.take(n)?.to_vec();
                self.push(Obj::Bytes(bytes));
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// Building lists, tuples, sets and dicts.
    fn container_op(&mut self, op: u8) -> Result<bool> {
        match op {
            EMPTY_LIST => self.push(Obj::List(Vec::new())),
            EMPTY_DICT => self.push(Obj::Dict(DictObj::default())),
            EMPTY_TUPLE => self.push(Obj::Tuple(Vec::new())),
            EMPTY_SET => self.push(Obj::Set(Vec::new())),
            LIST => {
                let items = self.pop_mark()?;
                self.push(Obj::List(items));
            }
            TUPLE => {
                let items = self.pop_mark()?;
                self.push(Obj::Tuple(items));
            }
            TUPLE1..=TUPLE3 => {
                let n = (op - TUPLE1 + 1) as usize;
                let mut items = Vec::with_capacity(n);
                for _ in 0..n {
                    items.push(self.pop()?);
                }
                items.reverse();
                self.push(Obj::Tuple(items));
            }
            FROZENSET => {
                let items = self.pop_mark()?;
                self.push(Obj::Set(items));
            }
            DICT => {
                let items = self.pop_mark()?;
                let dict = self.alloc(Obj::Dict(DictObj::default()));
                self.set_items(dict, &items)?;
                self.stack.push(dict);
            }
            APPEND => {
                let item = self.pop()?;
                let list = self.top()?;
                self.append(list, &[item])?;
            }
            APPENDS => {
                let items = self.pop_mark()?;
                let list = self.top()?;
                self.append(list, &items)?;
            }
            ADDITEMS => {
                let items = self.pop_mark()?;
                let set = self.top()?;
                match &mut self.objects[set] {
                    Obj::Set(v) => v.extend(items),
                    _ => return Err(self.error("ADDITEMS on something that is not a set")),
                }
            }
            SETITEM => {
                let value = self.pop()?;
                let key = self.pop()?;
                let dict = self.top()?;
                self.set_items(dict, &[key, value])?;
            }
            SETITEMS => {
                let items = self.pop_mark()?;
                let dict = self.top()?;
                self.set_items(dict, &items)?;
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// Globals and calls: only the whitelist, rebuilt here, never executed.
    fn call_op(&mut self, op: u8) -> Result<bool> {
        match op {
            GLOBAL => {
                let module = self.line_str()?;
                let name = self.line_str()?;
                let callable = self.global(module, name)?;
                self.push(Obj::Callable(callable));
            }
            STACK_GLOBAL => {
                let name = self.pop()?;
                let module = self.pop()?;
                let (Some(module), Some(name)) = (self.text(module), self.text(name)) else {
                    return Err(self.error("STACK_GLOBAL needs two strings"));
                };
                let callable = self.global(&module, &name)?;
                self.push(Obj::Callable(callable));
            }
            REDUCE => {
                let args = self.pop()?;
                let callable = self.pop()?;
                let result = self.call(callable, args)?;
                self.push(result);
            }
            NEWOBJ => {
                let args = self.pop()?;
                let class = self.pop()?;
                let result = self.call(class, args)?;
                self.push(result);
            }
            NEWOBJ_EX => {
                let kwargs = self.pop()?;
                let args = self.pop()?;
                let class = self.pop()?;
                if !matches!(&self.objects[kwargs], Obj::Dict(d) if d.items.is_empty()) {
                    return Err(self.error("NEWOBJ_EX with keyword arguments is not supported"));
                }
                let result = self.call(class, args)?;
                self.push(result);
            }
            BUILD => {
                let state = self.pop()?;
                let target = self.top()?;
                self.build(target, state)?;
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// Why an opcode no group handles is refused.
    fn refusal(&self, op: u8) -> Error {
        match op {
            NEXT_BUFFER | READONLY_BUFFER => {
                self.error("out-of-band buffers (NEXT_BUFFER/READONLY_BUFFER) are not supported")
            }
            INST | OBJ => self.error("INST/OBJ (instantiating arbitrary classes) is not allowed"),
            PERSID | BINPERSID => self.error("persistent ids are not supported"),
            EXT1 | EXT2 | EXT4 => {
                self.error("extension registry codes (EXT1/2/4) are not supported")
            }
            other => self.error(format!("unknown opcode 0x{other:02x}")),
        }
    }

    fn global(&self, module: &str, name: &str) -> Result<Callable> {
        whitelisted(module, name).ok_or_else(|| Error::ForbiddenGlobal {
            path: self.origin.to_path_buf(),
            module: module.to_string(),
            name: name.to_string(),
        })
    }

    fn push_utf8(&mut self, n: usize) -> Result<()> {
        // Validated when used: protocol 2 carries array data as latin1 text, which is
        // decoded straight to bytes (see `latin1_bytes`) without a separate UTF-8 pass.
        let bytes = self.take(n)?.to_vec();
        self.push(Obj::Utf8(bytes));
        Ok(())
    }

    fn utf8<'b>(&self, bytes: &'b [u8]) -> Result<&'b str> {
        std::str::from_utf8(bytes).map_err(|_| Error::Pickle {
            path: self.origin.to_path_buf(),
            message: "a string is not valid UTF-8".to_string(),
        })
    }

    fn parse_int_text(&self, text: &str) -> Result<i64> {
        text.trim()
            .parse()
            .map_err(|_| self.error(format!("integer {text:?} is not a number that fits i64")))
    }

    /// A little-endian two's complement integer (LONG1/LONG4) that must fit i64.
    fn long_bytes(&self, bytes: &[u8]) -> Result<i64> {
        if bytes.is_empty() {
            return Ok(0);
        }
        let negative = bytes[bytes.len() - 1] & 0x80 != 0;
        let fill = if negative { 0xff } else { 0x00 };
        // Bytes beyond 8 must be pure sign extension.
        if bytes.len() > 8 && bytes[8..].iter().any(|&b| b != fill)
            || bytes.len() > 8 && (bytes[7] & 0x80 != 0) != negative
        {
            return Err(self.error(format!("integer of {} bytes does not fit i64", bytes.len())));
        }
        let mut buf = [fill; 8];
        let n = bytes.len().min(8);
        buf[..n].copy_from_slice(&bytes[..n]);
        Ok(i64::from_le_bytes(buf))
    }

    /// Decodes a protocol-0 STRING argument: a quoted Python 2 string literal.
    fn python2_string_literal(&self, line: &[u8]) -> Result<Vec<u8>> {
        let quoted = line.len() >= 2
            && line[0] == line[line.len() - 1]
            && (line[0] == b'\'' || line[0] == b'"');
        if !quoted {
            return Err(self.error("STRING argument is not a quoted string"));
        }
        let body = &line[1..line.len() - 1];
        let mut out = Vec::with_capacity(body.len());
        let mut i = 0;
        while i < body.len() {
            let b = body[i];
            i += 1;
            if b != b'\\' {
                out.push(b);
                continue;
            }
            let Some(&e) = body.get(i) else {
                return Err(self.error("STRING ends with a lone backslash"));
            };
            i += 1;
            match e {
                b'\\' => out.push(b'\\'),
                b'\'' => out.push(b'\''),
                b'"' => out.push(b'"'),
                b'n' => out.push(b'\n'),
                b'r' => out.push(b'\r'),
                b't' => out.push(b'\t'),
                b'a' => out.push(0x07),
                b'b' => out.push(0x08),
                b'f' => out.push(0x0c),
                b'v' => out.push(0x0b),
                b'\n' => {}
                b'x' => {
                    let hex = body
                        .get(i..i + 2)
                        .and_then(|h| std::str::from_utf8(h).ok())
                        .and_then(|h| u8::from_str_radix(h, 16).ok())
                        .ok_or_else(|| self.error("bad \\x escape in STRING"))?;
                    out.push(hex);
                    i += 2;
                }
                b'0'..=b'7' => {
                    let mut value = (e - b'0') as u32;
                    for _ in 0..2 {
                        match body.get(i) {
                            Some(&d @ b'0'..=b'7') => {
                                value = value * 8 + (d - b'0') as u32;
                                i += 1;
                            }
                            _ => break,
                        }
                    }
                    out.push((value & 0xff) as u8);
                }
                other => {
                    // Python keeps unknown escapes verbatim.
                    out.push(b'\\');
                    out.push(other);
                }
            }
        }
        Ok(out)
    }

    /// Decodes a protocol-0 UNICODE argument (raw-unicode-escape).
    fn raw_unicode_escape(&self, line: &[u8]) -> Result<String> {
        let mut out = String::with_capacity(line.len());
        let mut i = 0;
        while i < line.len() {
            if line[i] == b'\\' && matches!(line.get(i + 1), Some(b'u' | b'U')) {
                let digits = if line[i + 1] == b'u' { 4 } else { 8 };
                let c = line
                    .get(i + 2..i + 2 + digits)
                    .and_then(|h| std::str::from_utf8(h).ok())
                    .and_then(|h| u32::from_str_radix(h, 16).ok())
                    .and_then(char::from_u32)
                    .ok_or_else(|| self.error("bad \\u escape in UNICODE"))?;
                out.push(c);
                i += 2 + digits;
            } else {
                out.push(line[i] as char);
                i += 1;
            }
        }
        Ok(out)
    }

    fn append(&mut self, list: Id, items: &[Id]) -> Result<()> {
        match &mut self.objects[list] {
            Obj::List(v) => {
                v.extend_from_slice(items);
                Ok(())
            }
            _ => Err(self.error("APPEND to something that is not a list")),
        }
    }

    fn key(&mut self, id: Id, depth: usize) -> Result<Key> {
        if depth > MAX_DEPTH {
            return Err(self.error("dict key nested too deeply"));
        }
        self.key_parts_left = self
            .key_parts_left
            .checked_sub(1)
            .ok_or_else(|| self.error("dict keys expand to far more parts than the file holds"))?;
        Ok(match &self.objects[id] {
            Obj::None => Key::None,
            Obj::Bool(b) => Key::Int(*b as i64),
            Obj::Int(i) => Key::Int(*i),
            Obj::Float(f) if f.fract() == 0.0 && f.abs() < 9.2e18 => Key::Int(*f as i64),
            Obj::Float(f) => Key::FloatBits(f.to_bits()),
            Obj::Str(s) => Key::Str(s.clone()),
            Obj::Utf8(b) => Key::Str(self.utf8(b)?.to_string()),
            Obj::Py2Str(b) => Key::Str(latin1(b)),
            Obj::Bytes(b) => Key::Bytes(b.clone()),
            Obj::Tuple(items) => {
                let items = items.clone();
                Key::Tuple(
                    items
                        .into_iter()
                        .map(|i| self.key(i, depth + 1))
                        .collect::<Result<_>>()?,
                )
            }
            other => {
                return Err(self.error(format!("unsupported dict key type {}", obj_kind(other))));
            }
        })
    }

    /// SETITEM(S): `pairs` alternates keys and values.
    fn set_items(&mut self, dict: Id, pairs: &[Id]) -> Result<()> {
        if !pairs.len().is_multiple_of(2) {
            return Err(self.error("odd number of items for a dict"));
        }
        if !matches!(self.objects[dict], Obj::Dict(_)) {
            return Err(self.error("SETITEM on something that is not a dict"));
        }
        for pair in pairs.chunks_exact(2) {
            let key = self.key(pair[0], 0)?;
            let Obj::Dict(d) = &mut self.objects[dict] else {
                unreachable!("checked above")
            };
            match d.index.get(&key) {
                Some(&at) => d.items[at].1 = pair[1],
                None => {
                    d.index.insert(key, d.items.len());
                    d.items.push((pair[0], pair[1]));
                }
            }
        }
        Ok(())
    }

    fn tuple_items(&self, id: Id, what: &str) -> Result<Vec<Id>> {
        match &self.objects[id] {
            Obj::Tuple(items) => Ok(items.clone()),
            other => Err(self.error(format!(
                "{what}: expected a tuple, found {}",
                obj_kind(other)
            ))),
        }
    }

    fn text(&self, id: Id) -> Option<String> {
        match &self.objects[id] {
            Obj::Str(s) => Some(s.clone()),
            Obj::Utf8(b) => std::str::from_utf8(b).ok().map(str::to_string),
            Obj::Py2Str(b) => Some(latin1(b)),
            _ => None,
        }
    }

    /// Raw bytes: bytes, a Python 2 str, or (numpy's latin1 convention) a str of chars
    /// below 256.
    fn raw_bytes(&self, id: Id, what: &str) -> Result<Cow<'_, [u8]>> {
        match &self.objects[id] {
            Obj::Bytes(b) | Obj::Py2Str(b) => Ok(Cow::Borrowed(b)),
            Obj::Str(s) => latin1_bytes(s.as_bytes())
                .map(Cow::Owned)
                .ok_or_else(|| self.error(format!("{what}: text is not latin1"))),
            Obj::Utf8(b) => latin1_bytes(b)
                .map(Cow::Owned)
                .ok_or_else(|| self.error(format!("{what}: text is not latin1"))),
            other => Err(self.error(format!("{what}: expected bytes, found {}", obj_kind(other)))),
        }
    }

    fn int(&self, id: Id, what: &str) -> Result<i64> {
        match &self.objects[id] {
            Obj::Int(i) => Ok(*i),
            Obj::Bool(b) => Ok(*b as i64),
            other => Err(self.error(format!(
                "{what}: expected an int, found {}",
                obj_kind(other)
            ))),
        }
    }

    fn truthy(&self, id: Id, what: &str) -> Result<bool> {
        match &self.objects[id] {
            Obj::Bool(b) => Ok(*b),
            Obj::Int(i) => Ok(*i != 0),
            other => Err(self.error(format!(
                "{what}: expected a bool, found {}",
                obj_kind(other)
            ))),
        }
    }

    fn shape(&self, id: Id, what: &str) -> Result<Vec<usize>> {
        let items = match &self.objects[id] {
            Obj::Tuple(items) | Obj::List(items) => items.clone(),
            // numpy accepts a bare int as a 1-d shape.
            Obj::Int(_) => vec![id],
            other => {
                return Err(self.error(format!(
                    "{what}: expected a shape, found {}",
                    obj_kind(other)
                )));
            }
        };
        items
            .iter()
            .map(|&i| {
                let d = self.int(i, what)?;
                usize::try_from(d)
                    .map_err(|_| self.error(format!("{what}: negative dimension {d}")))
            })
            .collect()
    }

    fn dtype(&self, id: Id, what: &str) -> Result<(DType, ByteOrder)> {
        match &self.objects[id] {
            Obj::DType(d, o) => Ok((*d, *o)),
            other => Err(self.error(format!(
                "{what}: expected a numpy dtype, found {}",
                obj_kind(other)
            ))),
        }
    }

    /// Builds an array from raw element bytes, checking their length against the shape.
    fn array(
        &self,
        (dtype, order): (DType, ByteOrder),
        shape: Vec<usize>,
        fortran_order: bool,
        raw: &[u8],
    ) -> Result<NpyArray> {
        let count = shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .and_then(|c| c.checked_mul(dtype.item_size()));
        if count != Some(raw.len()) {
            return Err(self.error(format!(
                "array of shape {shape:?} and dtype {dtype} needs {} bytes but the pickle holds {}",
                count.map_or("more than usize::MAX".to_string(), |c| c.to_string()),
                raw.len()
            )));
        }
        let data = ArrayData::from_raw(dtype, order, raw);
        let mut array = NpyArray::new(shape, data, fortran_order).map_err(|e| self.error(e))?;
        array.set_origin(self.origin_arc.clone());
        Ok(array)
    }

    fn call(&mut self, callable: Id, args: Id) -> Result<Obj> {
        let Obj::Callable(callable) = self.objects[callable] else {
            return Err(self.error(format!(
                "cannot call a {}",
                obj_kind(&self.objects[callable])
            )));
        };
        let args = self.tuple_items(args, "call arguments")?;
        let arity = |n: usize| -> Result<()> {
            if args.len() == n {
                Ok(())
            } else {
                Err(self.error(format!(
                    "{callable:?} expects {n} arguments, got {}",
                    args.len()
                )))
            }
        };
        Ok(match callable {
            Callable::Reconstruct => {
                arity(3)?;
                if !matches!(self.objects[args[0]], Obj::Callable(Callable::NdArray)) {
                    return Err(self.error("_reconstruct of a class other than numpy.ndarray"));
                }
                Obj::PendingArray
            }
            Callable::NdArray => {
                return Err(self.error("calling numpy.ndarray directly is not supported"));
            }
            Callable::DTypeClass => {
                if args.is_empty() {
                    return Err(self.error("numpy.dtype without a type"));
                }
                let descr = self
                    .text(args[0])
                    .ok_or_else(|| self.error("numpy.dtype: type is not a string"))?;
                let (dtype, order) =
                    DType::parse_descr(&descr).ok_or_else(|| Error::UnsupportedDtype {
                        path: self.origin.to_path_buf(),
                        descr: descr.clone(),
                    })?;
                Obj::DType(dtype, order)
            }
            Callable::FromBuffer => {
                arity(4)?;
                let raw = self.raw_bytes(args[0], "_frombuffer buffer")?;
                let dtype = self.dtype(args[1], "_frombuffer dtype")?;
                let shape = self.shape(args[2], "_frombuffer shape")?;
                let fortran = match self.text(args[3]).as_deref() {
                    Some("C") => false,
                    Some("F") => true,
                    other => {
                        return Err(self.error(format!("_frombuffer: unknown order {other:?}")));
                    }
                };
                Obj::Array(self.array(dtype, shape, fortran, &raw)?)
            }
            Callable::Scalar => {
                arity(2)?;
                let dtype = self.dtype(args[0], "numpy scalar dtype")?;
                let raw = self.raw_bytes(args[1], "numpy scalar value")?;
                Obj::Array(self.array(dtype, Vec::new(), false, &raw)?)
            }
            Callable::CodecsEncode => {
                let encoding = match args.len() {
                    1 => "utf-8".to_string(),
                    2 => self.text(args[1]).unwrap_or_default(),
                    _ => return Err(self.error("_codecs.encode expects 1 or 2 arguments")),
                };
                match encoding.to_ascii_lowercase().replace('_', "-").as_str() {
                    "latin1" | "latin-1" | "iso-8859-1" => {
                        Obj::Bytes(self.raw_bytes(args[0], "_codecs.encode")?.into_owned())
                    }
                    "utf-8" | "utf8" => Obj::Bytes(
                        self.text(args[0])
                            .ok_or_else(|| self.error("_codecs.encode of a non-string"))?
                            .into_bytes(),
                    ),
                    other => {
                        return Err(self.error(format!(
                            "_codecs.encode with unsupported encoding {other:?}"
                        )));
                    }
                }
            }
            Callable::OrderedDict => {
                if !args.is_empty() {
                    return Err(
                        self.error("OrderedDict with constructor arguments is not supported")
                    );
                }
                Obj::Dict(DictObj::default())
            }
            Callable::Set | Callable::FrozenSet => match args.as_slice() {
                [] => Obj::Set(Vec::new()),
                [items] => match &self.objects[*items] {
                    Obj::List(v) | Obj::Tuple(v) | Obj::Set(v) => Obj::Set(v.clone()),
                    other => return Err(self.error(format!("set of a {}", obj_kind(other)))),
                },
                _ => return Err(self.error("set expects at most one argument")),
            },
            Callable::Bytes | Callable::ByteArray => match args.as_slice() {
                [] => Obj::Bytes(Vec::new()),
                [data] => Obj::Bytes(self.raw_bytes(*data, "bytes")?.into_owned()),
                [data, _encoding] => Obj::Bytes(self.raw_bytes(*data, "bytearray")?.into_owned()),
                _ => return Err(self.error("bytes expects at most two arguments")),
            },
        })
    }

    fn build(&mut self, target: Id, state: Id) -> Result<()> {
        match self.objects[target] {
            Obj::PendingArray => {
                let mut items = self.tuple_items(state, "ndarray state")?;
                // (version, shape, dtype, is_fortran, data); very old numpy omitted version.
                if items.len() == 5 {
                    items.remove(0);
                }
                if items.len() != 4 {
                    return Err(self.error(format!(
                        "ndarray state has {} items, expected 4 or 5",
                        items.len()
                    )));
                }
                let shape = self.shape(items[0], "ndarray shape")?;
                let dtype = self.dtype(items[1], "ndarray dtype")?;
                let fortran = self.truthy(items[2], "ndarray is_fortran")?;
                if matches!(self.objects[items[3]], Obj::List(_)) {
                    return Err(self.error("object arrays (data as a list) are not supported"));
                }
                let raw = self.raw_bytes(items[3], "ndarray data")?;
                let array = self.array(dtype, shape, fortran, &raw)?;
                self.objects[target] = Obj::Array(array);
            }
            Obj::DType(dtype, _) => {
                let items = self.tuple_items(state, "dtype state")?;
                // (version, byteorder, subdtype, names, fields, elsize, alignment, flags[, metadata])
                if items.len() < 2 {
                    return Err(self.error("dtype state is too short"));
                }
                if items.len() >= 5
                    && !(matches!(self.objects[items[3]], Obj::None)
                        && matches!(self.objects[items[4]], Obj::None))
                {
                    return Err(Error::UnsupportedDtype {
                        path: self.origin.to_path_buf(),
                        descr: "structured dtype".to_string(),
                    });
                }
                let order = match self.text(items[1]).as_deref() {
                    Some("<") => ByteOrder::Little,
                    Some(">") => ByteOrder::Big,
                    Some("|" | "=") => ByteOrder::NATIVE,
                    other => {
                        return Err(self.error(format!("dtype state: bad byte order {other:?}")));
                    }
                };
                self.objects[target] = Obj::DType(dtype, order);
            }
            Obj::Dict(_) => {
                // OrderedDict and dict subclasses may carry an instance dict; empty is fine.
                let empty = match &self.objects[state] {
                    Obj::None => true,
                    Obj::Dict(d) => d.items.is_empty(),
                    _ => false,
                };
                if !empty {
                    return Err(self.error("BUILD with attributes on a dict is not supported"));
                }
            }
            ref other => {
                return Err(self.error(format!("BUILD on a {} is not supported", obj_kind(other))));
            }
        }
        Ok(())
    }

    /// How many references each object has from containers (plus one for the root), so
    /// that singly referenced arrays and strings can be moved into the result, not copied.
    fn reference_counts(&self, root: Id) -> Vec<u32> {
        let mut counts = vec![0u32; self.objects.len()];
        counts[root] = 1;
        for obj in &self.objects {
            let children: &[Id] = match obj {
                Obj::List(v) | Obj::Tuple(v) | Obj::Set(v) => v,
                _ => &[],
            };
            for &c in children {
                counts[c] = counts[c].saturating_add(1);
            }
            if let Obj::Dict(d) = obj {
                for &(k, v) in &d.items {
                    counts[k] = counts[k].saturating_add(1);
                    counts[v] = counts[v].saturating_add(1);
                }
            }
        }
        counts
    }

    /// Converts the object graph under `id` into a [`PyValue`] tree.
    fn value(&mut self, id: Id, depth: usize, budget: &mut usize, refs: &[u32]) -> Result<PyValue> {
        if depth > MAX_DEPTH {
            return Err(Error::Pickle {
                path: self.origin.to_path_buf(),
                message: format!("values nested deeper than {MAX_DEPTH} levels"),
            });
        }
        let payload = match &self.objects[id] {
            Obj::Str(s) => s.len(),
            Obj::Utf8(b) => b.len(),
            Obj::Py2Str(b) | Obj::Bytes(b) => b.len(),
            Obj::Array(a) => a.len() * a.dtype().item_size(),
            Obj::List(v) | Obj::Tuple(v) | Obj::Set(v) => v.len() * size_of::<PyValue>(),
            Obj::Dict(d) => d.items.len() * 2 * size_of::<PyValue>(),
            _ => 0,
        };
        *budget = budget
            .checked_sub(payload.saturating_add(size_of::<PyValue>()))
            .ok_or_else(|| Error::Pickle {
                path: self.origin.to_path_buf(),
                message: "shared references expand to far more data than the file holds"
                    .to_string(),
            })?;
        let unshared = refs[id] <= 1;
        let seq = |this: &mut Self, items: Vec<Id>, budget: &mut usize| -> Result<Vec<PyValue>> {
            items
                .into_iter()
                .map(|i| this.value(i, depth + 1, budget, refs))
                .collect()
        };
        Ok(match &mut self.objects[id] {
            Obj::None => PyValue::None,
            Obj::Bool(b) => PyValue::Bool(*b),
            Obj::Int(i) => PyValue::Int(*i),
            Obj::Float(f) => PyValue::Float(*f),
            Obj::Str(s) if unshared => PyValue::Str(std::mem::take(s)),
            Obj::Str(s) => PyValue::Str(s.clone()),
            Obj::Utf8(b) => {
                let text = if unshared {
                    std::mem::take(b)
                } else {
                    b.clone()
                };
                PyValue::Str(String::from_utf8(text).map_err(|_| Error::Pickle {
                    path: self.origin.to_path_buf(),
                    message: "a string is not valid UTF-8".to_string(),
                })?)
            }
            Obj::Py2Str(b) => PyValue::Str(latin1(b)),
            Obj::Bytes(b) if unshared => PyValue::Bytes(std::mem::take(b)),
            Obj::Bytes(b) => PyValue::Bytes(b.clone()),
            Obj::Array(a) => {
                let array = a.clone_or_take(unshared);
                PyValue::Array(array)
            }
            Obj::List(items) | Obj::Set(items) => {
                let items = items.clone();
                PyValue::List(seq(self, items, budget)?)
            }
            Obj::Tuple(items) => {
                let items = items.clone();
                PyValue::Tuple(seq(self, items, budget)?)
            }
            Obj::Dict(d) => {
                let pairs = d.items.clone();
                let mut out = Vec::with_capacity(pairs.len());
                for (k, v) in pairs {
                    let key = self.value(k, depth + 1, budget, refs)?;
                    let value = self.value(v, depth + 1, budget, refs)?;
                    out.push((key, value));
                }
                PyValue::Dict(out)
            }
            other => {
                return Err(Error::Pickle {
                    path: self.origin.to_path_buf(),
                    message: format!("contains a {} where data was expected", obj_kind(other)),
                });
            }
        })
    }
}

/// The latin1 encoding of UTF-8 text, `None` if it has a character above U+00FF or is
/// not valid UTF-8. Decodes and validates in one pass: protocol 2 carries array data as
/// such text, so this is on the hot path for large pickles.
fn latin1_bytes(utf8: &[u8]) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(utf8.len());
    let mut i = 0;
    while i < utf8.len() {
        let b = utf8[i];
        if b < 0x80 {
            out.push(b);
            i += 1;
        } else if b == 0xc2 || b == 0xc3 {
            let next = *utf8.get(i + 1)?;
            if next & 0xc0 != 0x80 {
                return None;
            }
            out.push(((b & 0x1f) << 6) | (next & 0x3f));
            i += 2;
        } else {
            return None;
        }
    }
    Some(out)
}

fn latin1(bytes: &[u8]) -> String {
    bytes.iter().map(|&b| b as char).collect()
}

fn obj_kind(obj: &Obj) -> &'static str {
    match obj {
        Obj::None => "None",
        Obj::Bool(_) => "bool",
        Obj::Int(_) => "int",
        Obj::Float(_) => "float",
        Obj::Str(_) | Obj::Utf8(_) | Obj::Py2Str(_) => "str",
        Obj::Bytes(_) => "bytes",
        Obj::List(_) => "list",
        Obj::Tuple(_) => "tuple",
        Obj::Set(_) => "set",
        Obj::Dict(_) => "dict",
        Obj::Array(_) => "numpy array",
        Obj::Callable(_) => "class or function reference",
        Obj::DType(..) => "numpy dtype object",
        Obj::PendingArray => "numpy array without state",
    }
}
