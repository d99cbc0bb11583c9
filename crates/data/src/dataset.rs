//! [`Dataset`]: an opened dataset's index, templates and on-demand readers.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use hava_audio::Audio;
use hava_io::{NpyArray, NpyMmap};
use hava_pose::PoseTrack;

use crate::FEATURE_SAMPLE_RATE;
use crate::arrays::{check_pose_shape, open_vertex_npy};
use crate::error::{DataError, Result};
use crate::layout::{Layout, detect_layout};
use crate::options::OpenOptions;
use crate::problem::{Problem, ProblemKind};
use crate::scan::{AudioStore, Entry, FrameStore, Scan};
use crate::sequence::{RegionMask, Sequence, SequenceInfo, sequence_key};
use crate::split::SplitSpec;
use crate::{faceformer, meshtalk, vocaset};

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

/// Values of a pose file: `frames x 3` rotation vectors.
fn read_pose_values(path: &Path, frames: usize) -> Result<Vec<f64>> {
    let array = NpyArray::read(path)?;
    check_pose_shape(array.shape(), frames).map_err(|m| DataError::format(path, m))?;
    Ok(array.into_c_order().to_f64_vec()?)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dataset_is_send_and_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<Dataset>();
    }
}
