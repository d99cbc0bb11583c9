//! hava's datasets: one [`Dataset`] type over every layout training and evaluation read
//! (VOCASET as VOCA ships it, the FaceFormer/CodeTalker layout, a MeshTalk/Multiface
//! layout), the standard and custom splits ([`split`]), `hava data merge` ([`merge()`]),
//! and `hava data check` ([`check()`]).
//!
//! A dataset is a list of sequences (subject, sentence, audio, vertices `T x N x 3`, the
//! subject's template, an optional head pose track `T x 3`, fps). Opening one builds only a
//! cheap index ([`SequenceInfo`]: subject, sentence, frame count, fps, audio duration);
//! vertex frames are read on demand ([`Dataset::read_frames`]) from memory-mapped arrays or
//! per-frame files, so a VOCASET-sized dataset is never held in memory. Audio is decoded on
//! demand ([`Dataset::audio`], [`Dataset::audio_16k`]).
//!
//! Sequences that cannot be used (audio without vertices, a truncated file, a vertex count
//! that disagrees with the template, ...) are skipped with a `tracing` warning and listed in
//! [`Dataset::problems`]; [`check()`] reads everything and reports all it finds.
//!
//! Layouts accepted (see each module for the details):
//! - [`vocaset`]: `data_verts.npy`, `raw_audio_fixed.pkl`, `templates.pkl`,
//!   `subj_seq_to_idx.pkl` (the folder itself or its `training_data/`). 60 fps, metres.
//! - [`faceformer`]: `wav/<subj>_<sent>.wav`, `vertices_npy/<subj>_<sent>.npy`,
//!   `templates.pkl`, optional `poses_npy/<subj>_<sent>.npy`. 60 fps (25 fps for BIWI's
//!   23370-vertex meshes; the rate in `synth.json` for corpora `hava data synth` wrote),
//!   metres.
//! - [`meshtalk`]: a folder per subject with a wav per sentence and a folder of per-frame
//!   meshes (OBJ or raw float32 `.bin`), a neutral template OBJ, weighted region masks.
//!   30 fps, millimetres.
//!
//! Vertices are returned in the dataset's units; [`Dataset::mm_per_unit`] converts them,
//! so metrics report millimetres on every dataset.
//!
//! This crate knows nothing of models or terminals (the check report's `Display` is plain
//! text).
//!
//! ```no_run
//! use hava_data::{Dataset, OpenOptions, SplitSpec};
//!
//! let data = Dataset::open_with("vocaset/training_data", &OpenOptions::downsampled_60_to_30())?;
//! let train = data.split(&SplitSpec::vocaset_standard(), "train")?;
//! for &seq in &train {
//!     let info = data.info(seq)?;
//!     let audio = data.audio_16k(seq)?; // mono f32 at 16 kHz
//!     let mut window = vec![0.0f32; 8 * info.vertices * 3];
//!     data.read_frames(seq, 0..8.min(info.frames), &mut window[..8.min(info.frames) * info.vertices * 3])?;
//!     let template = data.template(&info.subject).expect("every indexed subject has one");
//!     let _ = (audio, template, data.mm_per_unit());
//! }
//! println!("{}", hava_data::check("vocaset/training_data"));
//! # Ok::<(), hava_data::DataError>(())
//! ```

pub mod check;
mod error;
pub mod faceformer;
pub mod merge;
pub mod meshtalk;
mod problem;
pub mod split;
pub mod vocaset;
mod wav;

use std::collections::BTreeMap;
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use hava_audio::Audio;
use hava_io::{NpyArray, NpyMmap};
use hava_pose::PoseTrack;
use serde::Serialize;

pub use check::{CheckOptions, CheckReport, SubjectSummary, Verdict, check, check_with};
pub use error::{DataError, Result};
pub use merge::{MergeSummary, merge};
pub use problem::{Problem, ProblemKind, Severity};
pub use split::{SplitPattern, SplitSpec};

/// The sample rate the speech feature extractors expect.
pub const FEATURE_SAMPLE_RATE: u32 = 16_000;

/// A dataset's folder layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Layout {
    /// VOCA's `training_data`.
    #[serde(rename = "vocaset")]
    Vocaset,
    /// FaceFormer / CodeTalker's `wav/`, `vertices_npy/`, `templates.pkl`.
    #[serde(rename = "faceformer")]
    FaceFormer,
    /// Subject folders with wavs and per-frame meshes (MeshTalk / Multiface).
    #[serde(rename = "meshtalk")]
    MeshTalk,
}

impl Layout {
    /// Short name (`vocaset`, `faceformer`, `meshtalk`), as in JSON reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Vocaset => "vocaset",
            Self::FaceFormer => "faceformer",
            Self::MeshTalk => "meshtalk",
        }
    }

    /// Millimetres per stored unit when the dataset does not say otherwise.
    pub fn default_mm_per_unit(self) -> f64 {
        match self {
            Self::Vocaset | Self::FaceFormer => 1000.0,
            Self::MeshTalk => 1.0,
        }
    }
}

impl fmt::Display for Layout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Vocaset => "VOCASET (VOCA's training_data)",
            Self::FaceFormer => "FaceFormer/CodeTalker",
            Self::MeshTalk => "MeshTalk (subject folders, per-frame meshes)",
        })
    }
}

/// Which layout `dir` holds, from the files present (nothing is parsed).
pub fn detect_layout(dir: impl AsRef<Path>) -> Result<Layout> {
    let dir = dir.as_ref();
    if !dir.is_dir() {
        return Err(DataError::UnknownLayout {
            path: dir.to_path_buf(),
            reason: if dir.exists() {
                "not a folder".into()
            } else {
                "no such folder".into()
            },
        });
    }
    if vocaset::find_root(dir).is_some() {
        return Ok(Layout::Vocaset);
    }
    if dir.join(faceformer::VERTICES_DIR).is_dir() || dir.join(faceformer::WAV_DIR).is_dir() {
        return Ok(Layout::FaceFormer);
    }
    if meshtalk::looks_like(dir)? {
        return Ok(Layout::MeshTalk);
    }
    Err(DataError::UnknownLayout {
        path: dir.to_path_buf(),
        reason: "expected VOCASET's data_verts.npy + subj_seq_to_idx.pkl, FaceFormer's \
                 vertices_npy/ and wav/, or MeshTalk subject folders with wavs and mesh folders"
            .into(),
    })
}

/// How to open a dataset. The default detects the layout and uses its frame rate and units.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenOptions {
    /// Force a layout instead of detecting it.
    pub layout: Option<Layout>,
    /// The frame rate the meshes were captured at; `None`: the layout's default (VOCASET
    /// 60, FaceFormer 60 or 25 for BIWI's 23370 vertices, MeshTalk 30).
    pub fps: Option<f64>,
    /// Keep every `frame_stride`-th frame (2 turns VOCASET's 60 fps into 30 fps); audio
    /// is unchanged.
    pub frame_stride: usize,
    /// Millimetres per stored unit; `None`: the layout's default (metres, MeshTalk mm).
    pub mm_per_unit: Option<f64>,
}

impl Default for OpenOptions {
    fn default() -> Self {
        Self {
            layout: None,
            fps: None,
            frame_stride: 1,
            mm_per_unit: None,
        }
    }
}

impl OpenOptions {
    /// Options that halve the frame rate (60 -> 30 fps on VOCASET).
    pub fn downsampled_60_to_30() -> Self {
        Self {
            frame_stride: 2,
            ..Self::default()
        }
    }
}

/// The index entry of one sequence: everything known without reading vertices or audio.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SequenceInfo {
    pub subject: String,
    pub sentence: String,
    /// Frames after downsampling ([`OpenOptions::frame_stride`]).
    pub frames: usize,
    /// Frames as stored.
    pub source_frames: usize,
    /// Frames per second after downsampling.
    pub fps: f64,
    /// Vertices per frame.
    pub vertices: usize,
    pub audio_duration_s: f64,
    pub audio_sample_rate: u32,
    /// Whether a head pose track is available ([`Dataset::pose`]).
    pub has_pose: bool,
}

impl SequenceInfo {
    /// `<subject>_<sentence>`, the file stem FaceFormer uses and the key in problem reports.
    pub fn key(&self) -> String {
        sequence_key(&self.subject, &self.sentence)
    }

    /// Duration of the mesh frames in seconds.
    pub fn mesh_duration_s(&self) -> f64 {
        self.frames as f64 / self.fps
    }
}

pub(crate) fn sequence_key(subject: &str, sentence: &str) -> String {
    format!("{subject}_{sentence}")
}

/// One fully loaded sequence.
#[derive(Debug, Clone)]
pub struct Sequence {
    pub info: SequenceInfo,
    /// Mono audio at its stored rate.
    pub audio: Audio,
    /// `frames x vertices x 3` values, frame after frame, in dataset units.
    pub vertices: Vec<f32>,
    /// The subject's neutral template.
    pub template: Vec<[f32; 3]>,
    /// Head pose (rotation vectors, radians) per frame, at the sequence's fps.
    pub pose: Option<PoseTrack>,
}

impl Sequence {
    /// The vertices of frame `i` (`vertices x 3` values).
    pub fn frame(&self, i: usize) -> &[f32] {
        let len = self.info.vertices * 3;
        &self.vertices[i * len..(i + 1) * len]
    }
}

/// A per-vertex weight mask of a face region (MeshTalk's `weighted_mouth_mask.txt`, ...).
#[derive(Debug, Clone, PartialEq)]
pub struct RegionMask {
    /// Region name from the file name (`mouth`, `eye`, `forehead`, ...).
    pub name: String,
    pub path: PathBuf,
    /// One weight per template vertex.
    pub weights: Vec<f32>,
}

impl RegionMask {
    /// Indices of the vertices whose weight is at least `threshold`.
    pub fn vertices_above(&self, threshold: f32) -> Vec<usize> {
        (0..self.weights.len())
            .filter(|&i| self.weights[i] >= threshold)
            .collect()
    }
}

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

/// An opened dataset: the sequence index, templates, and on-demand readers.
///
/// `Dataset` is `Send + Sync`: data loaders may read frames from several threads.
#[derive(Debug)]
pub struct Dataset {
    root: PathBuf,
    layout: Layout,
    native_fps: f64,
    frame_stride: usize,
    mm_per_unit: f64,
    infos: Vec<SequenceInfo>,
    entries: Vec<Entry>,
    templates: BTreeMap<String, Vec<[f32; 3]>>,
    faces: Option<Vec<[u32; 3]>>,
    masks: Vec<RegionMask>,
    verts: Option<NpyMmap>,
    problems: Vec<Problem>,
}

/// Pose files are in the dataset root's `poses_npy/<subject>_<sentence>.npy` in every
/// layout (our own addition; T x 3 rotation vectors, radians).
pub const POSES_DIR: &str = "poses_npy";

/// BIWI's vertex count (FaceFormer's BIWI data is 25 fps).
pub const BIWI_VERTICES: usize = 23370;

impl Dataset {
    /// Opens the dataset in `dir` with default options (layout detected).
    pub fn open(dir: impl AsRef<Path>) -> Result<Self> {
        Self::open_with(dir, &OpenOptions::default())
    }

    /// Opens the dataset in `dir`: builds the index, loads templates, skips (and lists in
    /// [`Dataset::problems`]) sequences it cannot use. Errors only when the dataset as a
    /// whole cannot be read (unknown layout, missing or corrupt shared files).
    pub fn open_with(dir: impl AsRef<Path>, options: &OpenOptions) -> Result<Self> {
        let dir = dir.as_ref();
        if options.frame_stride == 0 {
            return Err(DataError::InvalidOption(
                "frame stride must be at least 1".into(),
            ));
        }
        if let Some(fps) = options.fps
            && !(fps.is_finite() && fps > 0.0)
        {
            return Err(DataError::InvalidOption(format!(
                "fps must be finite and > 0 (got {fps})"
            )));
        }
        if let Some(mm) = options.mm_per_unit
            && !(mm.is_finite() && mm > 0.0)
        {
            return Err(DataError::InvalidOption(format!(
                "millimetres per unit must be finite and > 0 (got {mm})"
            )));
        }
        let layout = match options.layout {
            Some(layout) => layout,
            None => detect_layout(dir)?,
        };
        let (root, mut scan) = match layout {
            Layout::Vocaset => {
                let root = vocaset::find_root(dir).unwrap_or_else(|| dir.to_path_buf());
                let scan = vocaset::scan(&root)?;
                (root, scan)
            }
            Layout::FaceFormer => (dir.to_path_buf(), faceformer::scan(dir)?),
            Layout::MeshTalk => (dir.to_path_buf(), meshtalk::scan(dir)?),
        };
        attach_poses(&root, &mut scan);
        let native_fps = options.fps.unwrap_or_else(|| match layout {
            Layout::Vocaset => 60.0,
            Layout::FaceFormer => {
                let biwi = scan.entries.iter().any(|e| e.vertices == BIWI_VERTICES);
                match faceformer::manifest_fps(dir) {
                    Some(fps) => fps,
                    None if biwi => 25.0,
                    None => 60.0,
                }
            }
            Layout::MeshTalk => 30.0,
        });
        let stride = options.frame_stride;
        let fps = native_fps / stride as f64;
        scan.entries
            .sort_by(|a, b| (&a.subject, &a.sentence).cmp(&(&b.subject, &b.sentence)));
        let infos = scan
            .entries
            .iter()
            .map(|e| SequenceInfo {
                subject: e.subject.clone(),
                sentence: e.sentence.clone(),
                frames: e.source_frames.div_ceil(stride),
                source_frames: e.source_frames,
                fps,
                vertices: e.vertices,
                audio_duration_s: e.audio_frames as f64 / f64::from(e.audio_sample_rate),
                audio_sample_rate: e.audio_sample_rate,
                has_pose: e.pose.is_some(),
            })
            .collect::<Vec<_>>();
        if let Some(problem) = frame_rate_problem(&scan.entries, native_fps) {
            scan.problems.push(problem);
        }
        for problem in &scan.problems {
            tracing::warn!("{}: {problem}", root.display());
        }
        Ok(Self {
            root,
            layout,
            native_fps,
            frame_stride: stride,
            mm_per_unit: options
                .mm_per_unit
                .unwrap_or_else(|| layout.default_mm_per_unit()),
            infos,
            entries: scan.entries,
            templates: scan.templates,
            faces: scan.faces,
            masks: scan.masks,
            verts: scan.verts,
            problems: scan.problems,
        })
    }

    /// The folder the dataset's files are in.
    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Frames per second of the sequences as returned (after downsampling).
    pub fn fps(&self) -> f64 {
        self.native_fps / self.frame_stride as f64
    }

    /// Frames per second as stored.
    pub fn native_fps(&self) -> f64 {
        self.native_fps
    }

    /// Every how many stored frames one is returned.
    pub fn frame_stride(&self) -> usize {
        self.frame_stride
    }

    /// Millimetres per stored unit (1000 for metres).
    pub fn mm_per_unit(&self) -> f64 {
        self.mm_per_unit
    }

    /// Metres per stored unit (1 for metres, 0.001 for millimetres).
    pub fn metres_per_unit(&self) -> f64 {
        self.mm_per_unit / 1000.0
    }

    /// Number of usable sequences.
    pub fn len(&self) -> usize {
        self.infos.len()
    }

    pub fn is_empty(&self) -> bool {
        self.infos.is_empty()
    }

    /// The index, sorted by subject then sentence.
    pub fn sequences(&self) -> &[SequenceInfo] {
        &self.infos
    }

    /// The index entry of sequence `seq`.
    pub fn info(&self, seq: usize) -> Result<&SequenceInfo> {
        self.infos.get(seq).ok_or_else(|| {
            DataError::OutOfRange(format!(
                "sequence {seq} does not exist (the dataset has {})",
                self.infos.len()
            ))
        })
    }

    /// The position of a sequence in the index.
    pub fn find(&self, subject: &str, sentence: &str) -> Option<usize> {
        self.infos
            .iter()
            .position(|i| i.subject == subject && i.sentence == sentence)
    }

    /// Subjects with at least one usable sequence, sorted.
    pub fn subjects(&self) -> Vec<&str> {
        let mut subjects: Vec<&str> = self.infos.iter().map(|i| i.subject.as_str()).collect();
        subjects.dedup();
        subjects
    }

    /// Every template the dataset ships, by subject (including subjects without usable
    /// sequences).
    pub fn templates(&self) -> &BTreeMap<String, Vec<[f32; 3]>> {
        &self.templates
    }

    /// A subject's neutral template.
    pub fn template(&self, subject: &str) -> Option<&[[f32; 3]]> {
        self.templates.get(subject).map(Vec::as_slice)
    }

    /// Triangles of the dataset's topology, when the layout ships them (MeshTalk's
    /// template OBJ); VOCASET and FaceFormer store vertices only (FLAME's faces come from
    /// its template file).
    pub fn faces(&self) -> Option<&[[u32; 3]]> {
        self.faces.as_deref()
    }

    /// Region weight masks shipped with the dataset (MeshTalk).
    pub fn region_masks(&self) -> &[RegionMask] {
        &self.masks
    }

    /// What was skipped or looked wrong while opening.
    pub fn problems(&self) -> &[Problem] {
        &self.problems
    }

    /// Reads frames `frames` (after downsampling) of sequence `seq` into `out`, which must
    /// hold `frames.len() * vertices * 3` values. Only those frames are read from disk.
    pub fn read_frames(&self, seq: usize, frames: Range<usize>, out: &mut [f32]) -> Result<()> {
        let info = self.info(seq)?;
        if frames.start > frames.end || frames.end > info.frames {
            return Err(DataError::OutOfRange(format!(
                "{}: frames {}..{} are out of range (the sequence has {})",
                info.key(),
                frames.start,
                frames.end,
                info.frames
            )));
        }
        let frame_len = info.vertices * 3;
        if out.len() != frames.len() * frame_len {
            return Err(DataError::OutOfRange(format!(
                "{}: output buffer holds {} values, frames {}..{} need {}",
                info.key(),
                out.len(),
                frames.start,
                frames.end,
                frames.len() * frame_len
            )));
        }
        let stride = self.frame_stride;
        let stored: Vec<usize> = frames.map(|i| i * stride).collect();
        match &self.entries[seq].frames {
            FrameStore::Rows(rows) => {
                let verts = self.verts.as_ref().ok_or_else(|| {
                    DataError::OutOfRange("VOCASET rows without data_verts.npy".into())
                })?;
                let rows: Vec<usize> = stored.iter().map(|&f| rows[f]).collect();
                read_row_runs(verts, &rows, out)
            }
            FrameStore::Npy(path) => {
                let array = open_vertex_npy(path, info.vertices)?;
                read_row_runs(&array, &stored, out)
            }
            FrameStore::FrameFiles(files) => {
                for (chunk, &f) in out.chunks_exact_mut(frame_len).zip(&stored) {
                    meshtalk::read_frame_file(&files[f], info.vertices, chunk)?;
                }
                Ok(())
            }
        }
    }

    /// The file that holds stored frame `frame` of sequence `seq`, for messages.
    pub(crate) fn frame_file(&self, seq: usize, frame: usize) -> Option<&Path> {
        match &self.entries.get(seq)?.frames {
            FrameStore::Rows(_) => self.verts.as_ref().map(NpyMmap::path),
            FrameStore::Npy(path) => Some(path),
            FrameStore::FrameFiles(files) => files.get(frame).map(PathBuf::as_path),
        }
    }

    /// All frames of sequence `seq` (`frames x vertices x 3` values).
    pub fn read_vertices(&self, seq: usize) -> Result<Vec<f32>> {
        let info = self.info(seq)?;
        let mut out = vec![0.0; info.frames * info.vertices * 3];
        self.read_frames(seq, 0..info.frames, &mut out)?;
        Ok(out)
    }

    /// The sequence's audio, mono, at its stored rate.
    pub fn audio(&self, seq: usize) -> Result<Audio> {
        self.info(seq)?;
        match &self.entries[seq].audio {
            AudioStore::InMemory {
                samples,
                sample_rate,
                origin,
            } => Ok(Audio::from_mono(
                vocaset::audio_samples(samples, origin)?,
                *sample_rate,
            )),
            AudioStore::File(path) => Ok(hava_audio::load_mono(path, None)?),
        }
    }

    /// The sequence's audio, mono, resampled to `rate` Hz.
    pub fn audio_at(&self, seq: usize, rate: u32) -> Result<Audio> {
        let audio = self.audio(seq)?;
        if audio.sample_rate == rate {
            return Ok(audio);
        }
        let samples = hava_audio::resample::resample(&audio.samples, audio.sample_rate, rate)?;
        Ok(Audio {
            samples,
            sample_rate: rate,
            ..audio
        })
    }

    /// The sequence's audio, mono, at the 16 kHz the feature extractors expect.
    pub fn audio_16k(&self, seq: usize) -> Result<Audio> {
        self.audio_at(seq, FEATURE_SAMPLE_RATE)
    }

    /// The sequence's head pose track (downsampled like the frames), if it has one.
    pub fn pose(&self, seq: usize) -> Result<Option<PoseTrack>> {
        let info = self.info(seq)?;
        let Some(path) = &self.entries[seq].pose else {
            return Ok(None);
        };
        let values = read_pose_values(path, info.source_frames)?;
        let rotvecs: Vec<[f64; 3]> = values
            .chunks_exact(3)
            .step_by(self.frame_stride)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        PoseTrack::new(rotvecs, info.fps)
            .map(Some)
            .map_err(|source| DataError::Pose {
                path: path.clone(),
                source,
            })
    }

    /// Loads a whole sequence: audio, vertices, template and pose.
    pub fn load(&self, seq: usize) -> Result<Sequence> {
        let info = self.info(seq)?.clone();
        let template = self
            .template(&info.subject)
            .map(<[_]>::to_vec)
            .ok_or_else(|| {
                DataError::OutOfRange(format!("{}: no template for the subject", info.key()))
            })?;
        Ok(Sequence {
            audio: self.audio(seq)?,
            vertices: self.read_vertices(seq)?,
            template,
            pose: self.pose(seq)?,
            info,
        })
    }

    /// Indices of the sequences in split `name` of `spec`, in index order.
    pub fn split(&self, spec: &SplitSpec, name: &str) -> Result<Vec<usize>> {
        let patterns = spec.patterns(name)?;
        Ok((0..self.infos.len())
            .filter(|&i| {
                let info = &self.infos[i];
                patterns
                    .iter()
                    .any(|p| p.matches(&info.subject, &info.sentence))
            })
            .collect())
    }
}

/// Reads rows `rows` (in any order) of a memory-mapped array, one read per run of
/// consecutive rows.
fn read_row_runs(array: &NpyMmap, rows: &[usize], out: &mut [f32]) -> Result<()> {
    let row_len = array.row_len();
    let mut start = 0;
    while start < rows.len() {
        let mut end = start + 1;
        while end < rows.len() && rows[end] == rows[end - 1] + 1 {
            end += 1;
        }
        let first = rows[start];
        array.read_rows_f32(
            first..first + (end - start),
            &mut out[start * row_len..end * row_len],
        )?;
        start = end;
    }
    Ok(())
}

/// Opens a per-sequence vertex npy (`T x N*3` or `T x N x 3`) and checks its shape.
pub(crate) fn open_vertex_npy(path: &Path, vertices: usize) -> Result<NpyMmap> {
    let array = NpyMmap::open(path)?;
    let n = vertex_count_of_shape(array.shape()).map_err(|m| DataError::format(path, m))?;
    if n != vertices {
        return Err(DataError::format(
            path,
            format!("holds {n} vertices per frame, expected {vertices}"),
        ));
    }
    Ok(array)
}

/// Vertices per frame of a vertex array shaped `T x N*3` or `T x N x 3`.
pub(crate) fn vertex_count_of_shape(shape: &[usize]) -> std::result::Result<usize, String> {
    match shape {
        [_, cols] if cols % 3 == 0 => Ok(cols / 3),
        [_, n, 3] => Ok(*n),
        other => Err(format!(
            "vertex array of shape {other:?}: expected frames x (vertices*3) or frames x vertices x 3"
        )),
    }
}

/// Values of a pose file: `frames x 3` rotation vectors.
fn read_pose_values(path: &Path, frames: usize) -> Result<Vec<f64>> {
    let array = NpyArray::read(path)?;
    check_pose_shape(array.shape(), frames).map_err(|m| DataError::format(path, m))?;
    Ok(array.into_c_order().to_f64_vec()?)
}

pub(crate) fn check_pose_shape(shape: &[usize], frames: usize) -> std::result::Result<(), String> {
    match shape {
        [t, 3] if *t == frames => Ok(()),
        [t, 3] => Err(format!(
            "pose track has {t} frames but the sequence has {frames}"
        )),
        other => Err(format!(
            "pose track of shape {other:?}: expected frames x 3 rotation vectors"
        )),
    }
}

/// Finds `poses_npy/<subject>_<sentence>.npy` for each entry; a pose of the wrong shape is
/// ignored with a problem.
fn attach_poses(root: &Path, scan: &mut Scan) {
    let dir = root.join(POSES_DIR);
    if !dir.is_dir() {
        return;
    }
    for entry in &mut scan.entries {
        let key = sequence_key(&entry.subject, &entry.sentence);
        let path = dir.join(format!("{key}.npy"));
        if !path.is_file() {
            continue;
        }
        let verdict = NpyMmap::open(&path)
            .map_err(|e| e.to_string())
            .and_then(|a| check_pose_shape(a.shape(), entry.source_frames));
        match verdict {
            Ok(()) => entry.pose = Some(path),
            Err(message) => scan.problems.push(
                Problem::new(
                    ProblemKind::PoseMismatch,
                    format!("{}: {message}; pose ignored", path.display()),
                )
                .sequence(key)
                .path(&path),
            ),
        }
    }
}

/// Frame counts against audio durations: if their median ratio is far from `fps`, the
/// frame rate is probably wrong (e.g. BIWI's 25 fps read as 60).
fn frame_rate_problem(entries: &[Entry], fps: f64) -> Option<Problem> {
    let mut ratios: Vec<f64> = entries
        .iter()
        .filter(|e| e.audio_frames > 0 && e.source_frames > 1)
        .map(|e| e.source_frames as f64 * f64::from(e.audio_sample_rate) / e.audio_frames as f64)
        .collect();
    if ratios.is_empty() {
        return None;
    }
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    ((median / fps - 1.0).abs() > 0.15).then(|| {
        Problem::new(
            ProblemKind::FrameRate,
            format!(
                "frame counts against audio durations suggest {median:.1} fps, but the dataset is read at {fps} fps (set the fps option)"
            ),
        )
    })
}

/// Compares file names with digit runs as numbers (`frame_2` before `frame_10`).
pub(crate) fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    use std::cmp::Ordering;
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return Ordering::Equal,
            (None, Some(_)) => return Ordering::Less,
            (Some(_), None) => return Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let da = a.iter().take_while(|c| c.is_ascii_digit()).count();
                let db = b.iter().take_while(|c| c.is_ascii_digit()).count();
                let (na, nb) = (&a[..da], &b[..db]);
                let strip = |s: &[u8]| -> usize { s.iter().take_while(|&&c| c == b'0').count() };
                let (ta, tb) = (&na[strip(na)..], &nb[strip(nb)..]);
                let order = ta.len().cmp(&tb.len()).then_with(|| ta.cmp(tb));
                if order != Ordering::Equal {
                    return order;
                }
                a = &a[da..];
                b = &b[db..];
            }
            (Some(x), Some(y)) => {
                if x != y {
                    return x.cmp(y);
                }
                a = &a[1..];
                b = &b[1..];
            }
        }
    }
}

/// Converts a template array (`N x 3`, or `N*3` flat) to points; a descriptive error
/// otherwise.
pub(crate) fn template_points(
    array: &NpyArray,
    path: &Path,
    subject: &str,
) -> Result<Vec<[f32; 3]>> {
    let n = match array.shape() {
        [n, 3] => *n,
        [len] if len % 3 == 0 => len / 3,
        other => {
            return Err(DataError::format(
                path,
                format!("template of {subject} has shape {other:?}, expected (vertices, 3)"),
            ));
        }
    };
    let values = array.clone().into_c_order().to_f32_vec()?;
    Ok((0..n)
        .map(|i| [values[3 * i], values[3 * i + 1], values[3 * i + 2]])
        .collect())
}

/// The index of the first non-finite coordinate, if any.
pub(crate) fn first_non_finite(points: &[[f32; 3]]) -> Option<usize> {
    points.iter().position(|p| p.iter().any(|c| !c.is_finite()))
}

/// Lists a folder's entries (sorted naturally by name); missing folder: empty.
pub(crate) fn list_dir(dir: &Path) -> Result<Vec<PathBuf>> {
    let read = match std::fs::read_dir(dir) {
        Ok(read) => read,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(DataError::io(dir, e)),
    };
    let mut paths = Vec::new();
    for entry in read {
        paths.push(entry.map_err(|e| DataError::io(dir, e))?.path());
    }
    paths.sort_by(|a, b| natural_cmp(&file_name(a), &file_name(b)));
    Ok(paths)
}

pub(crate) fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

pub(crate) fn file_stem(path: &Path) -> String {
    path.file_stem()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

pub(crate) fn has_extension(path: &Path, ext: &str) -> bool {
    path.extension()
        .is_some_and(|e| e.to_string_lossy().eq_ignore_ascii_case(ext))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_sorts_numbers_by_value() {
        let mut names = vec!["frame_10", "frame_2", "frame_1", "frame_002b", "a"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(names, ["a", "frame_1", "frame_2", "frame_002b", "frame_10"]);
    }

    #[test]
    fn vertex_shapes_accept_flat_and_3d() {
        assert_eq!(vertex_count_of_shape(&[4, 15069]), Ok(5023));
        assert_eq!(vertex_count_of_shape(&[4, 5023, 3]), Ok(5023));
        assert!(vertex_count_of_shape(&[4, 7]).is_err());
        assert!(vertex_count_of_shape(&[4]).is_err());
    }

    #[test]
    fn dataset_is_send_and_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<Dataset>();
    }
}
