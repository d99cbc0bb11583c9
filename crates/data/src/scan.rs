//! What a layout module's scan finds, before [`crate::Dataset`] adds the open options: the
//! shared vocabulary of the layout modules (kept here, below them, so they do not import
//! from the crate root).

use std::collections::BTreeMap;
use std::path::PathBuf;

use hava_io::{NpyArray, NpyMmap};

use crate::problem::Problem;
use crate::sequence::RegionMask;

/// Where a sequence's frames are stored.
#[derive(Debug)]
pub(crate) enum FrameStore {
    /// Rows of VOCASET's shared `data_verts.npy`, one per stored frame.
    Rows(Vec<usize>),
    /// One npy per sequence, `T x N*3` or `T x N x 3`.
    Npy(PathBuf),
    /// One file per frame (`.obj`, or `.bin`: N*3 little-endian float32).
    FrameFiles(Vec<PathBuf>),
}

/// Where a sequence's audio is stored.
#[derive(Debug)]
pub(crate) enum AudioStore {
    /// A 1-D numpy array from VOCASET's audio pickle and its rate; `origin` names it.
    InMemory {
        samples: NpyArray,
        sample_rate: u32,
        origin: PathBuf,
    },
    File(PathBuf),
}

/// Everything a layout module finds; [`Dataset`] adds the options on top.
#[derive(Debug, Default)]
pub(crate) struct Scan {
    pub entries: Vec<Entry>,
    pub templates: BTreeMap<String, Vec<[f32; 3]>>,
    pub faces: Option<Vec<[u32; 3]>>,
    pub masks: Vec<RegionMask>,
    pub verts: Option<NpyMmap>,
    pub problems: Vec<Problem>,
}

#[derive(Debug)]
pub(crate) struct Entry {
    pub subject: String,
    pub sentence: String,
    pub source_frames: usize,
    pub vertices: usize,
    pub audio_frames: usize,
    pub audio_sample_rate: u32,
    pub frames: FrameStore,
    pub audio: AudioStore,
    pub pose: Option<PathBuf>,
}
