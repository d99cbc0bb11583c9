//! Readers and writers for the Python data files research datasets ship: `.npy` arrays
//! (read whole or memory-mapped), `.npz` archives, and pickles of numpy arrays (read by a
//! small safe pickle machine that never executes code).
//!
//! One array type, [`npy::NpyArray`], is shared by every format. Every error names the
//! file it concerns ([`Error`]).

pub mod atomic;
pub mod child;
mod error;
pub mod npy;
pub mod npz;
pub mod pickle;
mod pickle_opcodes;
pub mod pickle_writer;

pub use error::{Error, Result, one_line};
pub use npy::{ArrayData, ByteOrder, DType, NpyArray, NpyMmap, npy_header};
pub use npz::{NpzCompression, NpzReader};
pub use pickle::PyValue;
