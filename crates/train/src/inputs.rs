//! Network inputs per sequence, computed once per run and aligned to the mesh frame rate
//! (one row per mesh frame): stage 1's speech-content features (through hava-features'
//! [`SpeechFeatures`] backend named by the config) and stage 2's log-mel frames.
//!
//! The rows of all sequences are kept in memory when they fit the run's budget; otherwise
//! each sequence's rows go to `RUN/cache/<kind>/<sequence>.npy` and are read back through
//! a memory map, so a Whisper-sized feature set over VOCASET never sits in memory.

use std::collections::BTreeMap;
use std::path::Path;

use hava_audio::FrameMatrix;
use hava_audio::align::WindowPlacement;
use hava_data::Dataset;
use hava_features::SpeechFeatures;
use hava_features::backends::LogMel;
use hava_io::NpyMmap;
use hava_model::ModelConfig;
use hava_progress::Progress;

use crate::error::{Result, TrainError};

/// Changes a feature row in place, given its frame index (training's input augmentation).
pub type RowPerturbation<'a> = dyn FnMut(usize, &mut [f32]) + 'a;

/// The stage-1 feature backend for `cfg` on dataset `data` (see
/// [`hava_features::open_for_dataset`]).
pub fn stage1_backend(
    cfg: &ModelConfig,
    data: &Path,
    cache_dir: Option<&Path>,
) -> Result<Box<dyn SpeechFeatures>> {
    hava_features::open_for_dataset(&cfg.features, data, cache_dir).map_err(|e| {
        TrainError::Features {
            backend: cfg.features.backend.clone(),
            message: e.to_string(),
        }
    })
}

/// PsM's input ([`LogMel::pose_input`]), linearly interpolated to the mesh frame rate by
/// the callers.
pub fn psm_mel_backend(mels: usize) -> Result<LogMel> {
    LogMel::pose_input(mels).map_err(|e| TrainError::Features {
        backend: "log-mel (stage 2 input)".into(),
        message: e.to_string(),
    })
}

/// PsM's input for any clip (inference uses this to feed a stage-2 checkpoint exactly as
/// training did): mono 16 kHz samples -> `frames x mels` log-mel rows at `mesh_fps`.
pub fn psm_input(
    samples_16k: &[f32],
    mesh_fps: f64,
    frames: usize,
    mels: usize,
) -> Result<FrameMatrix> {
    let backend = psm_mel_backend(mels)?;
    let m = backend
        .extract(samples_16k)
        .map_err(|e| TrainError::Features {
            backend: "log-mel (stage 2 input)".into(),
            message: e.to_string(),
        })?;
    Ok(hava_audio::align::interpolate_features(
        &m,
        backend.fps(),
        mesh_fps,
        Some(frames),
    )?)
}

/// Features of sequence `seq` from `backend`, interpolated to one row per mesh frame.
pub fn aligned_rows(
    dataset: &Dataset,
    seq: usize,
    backend: &dyn SpeechFeatures,
) -> Result<FrameMatrix> {
    let info = dataset.info(seq)?;
    let key = info.key();
    let mut audio = || -> hava_features::Result<Vec<f32>> {
        dataset
            .audio_16k(seq)
            .map(|a| a.samples)
            .map_err(|e| hava_features::Error::Input(e.to_string()))
    };
    let features = backend
        .sequence(&key, &mut audio)
        .map_err(|e| TrainError::Features {
            backend: backend.backend().to_string(),
            message: format!("{key}: {e}"),
        })?;
    Ok(hava_audio::align::interpolate_features(
        &features,
        backend.fps(),
        info.fps,
        Some(info.frames),
    )?)
}

enum Rows {
    Memory(FrameMatrix),
    Disk(NpyMmap),
}

/// Per-sequence rows (`frames x dim`), in memory or memory-mapped from the run's cache.
pub struct RowStore {
    dim: usize,
    rows: BTreeMap<usize, Rows>,
}

impl RowStore {
    /// Computes rows for every sequence in `seqs` with `compute`. `cache` is the folder
    /// for on-disk rows, used when `frames * dim * 4` summed over `seqs` exceeds
    /// `memory_budget` bytes; files already there with the right shape are reused (a
    /// resumed run does not recompute them). Each sequence done is a step of `progress`.
    pub fn build(
        dataset: &Dataset,
        seqs: &[usize],
        dim: usize,
        cache: &Path,
        memory_budget: usize,
        compute: &mut dyn FnMut(usize) -> Result<FrameMatrix>,
        progress: &dyn Progress,
    ) -> Result<Self> {
        let total: usize = seqs
            .iter()
            .map(|&s| dataset.info(s).map(|i| i.frames * dim * 4))
            .sum::<Result<usize, _>>()?;
        let on_disk = total > memory_budget;
        if on_disk {
            std::fs::create_dir_all(cache)
                .map_err(|e| TrainError::io(cache, "cannot create feature cache folder", e))?;
            tracing::info!(
                "inputs of {} sequences take {} MiB, more than the {} MiB budget: cached in {}",
                seqs.len(),
                total >> 20,
                memory_budget >> 20,
                cache.display()
            );
        }
        let mut rows = BTreeMap::new();
        for (done, &seq) in seqs.iter().enumerate() {
            let info = dataset.info(seq)?;
            let entry = if on_disk {
                let path = cache.join(format!("{}.npy", info.key()));
                let reusable = path.is_file()
                    && NpyMmap::open(&path).is_ok_and(|m| m.shape() == [info.frames, dim]);
                if !reusable {
                    let m = checked(compute(seq)?, info.frames, dim, &info.key())?;
                    hava_io::npy::write_f32(&path, &[info.frames, dim], m.as_slice())?;
                }
                Rows::Disk(NpyMmap::open(&path)?)
            } else {
                Rows::Memory(checked(compute(seq)?, info.frames, dim, &info.key())?)
            };
            rows.insert(seq, entry);
            progress.step(done as u64 + 1, seqs.len() as u64, &info.key());
        }
        Ok(Self { dim, rows })
    }

    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Whether the rows live on disk.
    pub fn on_disk(&self) -> bool {
        self.rows.values().any(|r| matches!(r, Rows::Disk(_)))
    }

    /// Rows `range` of sequence `seq` into `out` (`range.len() * dim` values).
    pub fn read(&self, seq: usize, range: std::ops::Range<usize>, out: &mut [f32]) -> Result<()> {
        let missing = || TrainError::Options(format!("no inputs were computed for sequence {seq}"));
        match self.rows.get(&seq).ok_or_else(missing)? {
            Rows::Memory(m) => {
                let values = m
                    .as_slice()
                    .get(range.start * self.dim..range.end * self.dim)
                    .ok_or_else(|| {
                        TrainError::Options(format!(
                            "rows {range:?} of sequence {seq} are beyond its {} rows",
                            m.frames()
                        ))
                    })?;
                out.copy_from_slice(values);
                Ok(())
            }
            Rows::Disk(mmap) => Ok(mmap.read_rows_f32(range, out)?),
        }
    }

    /// Stage 1's input for frames `start..start + len` of `seq`: for each frame a window
    /// placed as `placement` says (rows `i - back .. i - back + window`, zeros beyond the
    /// sequence, as `hava_audio::align::placed_windows` cuts them; a bare length: centred),
    /// packed `len x window x dim`.
    ///
    /// With `perturb`, each row the windows read passes once through `perturb(frame, row)`
    /// first, so a frame in several windows changes the same way.
    pub fn windows(
        &self,
        seq: usize,
        frames: usize,
        start: usize,
        len: usize,
        placement: impl Into<WindowPlacement>,
        mut perturb: Option<&mut RowPerturbation>,
    ) -> Result<Vec<f32>> {
        let WindowPlacement { window, back } = placement.into();
        let dim = self.dim;
        // Every row any window of the span touches, read once.
        let first = start.saturating_sub(back);
        let end = (start + len + window - back).min(frames).max(first);
        let mut rows = vec![0f32; (end - first) * dim];
        self.read(seq, first..end, &mut rows)?;
        if let Some(perturb) = perturb.as_mut().filter(|_| dim > 0) {
            for (i, row) in rows.chunks_exact_mut(dim).enumerate() {
                perturb(first + i, row);
            }
        }
        let mut out = vec![0f32; len * window * dim];
        for i in 0..len {
            let frame = start + i;
            for r in 0..window {
                let Some(src) = (frame + r).checked_sub(back) else {
                    continue;
                };
                if src < first || src >= end {
                    continue;
                }
                let from = (src - first) * dim;
                let to = (i * window + r) * dim;
                out[to..to + dim].copy_from_slice(&rows[from..from + dim]);
            }
        }
        Ok(out)
    }
}

fn checked(m: FrameMatrix, frames: usize, dim: usize, key: &str) -> Result<FrameMatrix> {
    if m.shape() != (frames, dim) {
        return Err(TrainError::Options(format!(
            "{key}: inputs are {:?}, expected ({frames}, {dim})",
            m.shape()
        )));
    }
    Ok(m)
}

/// Per-dimension mean and std of the rows of the `train` sequences in `store`.
pub(crate) fn input_statistics(
    store: &RowStore,
    dataset: &Dataset,
    train: &[usize],
) -> Result<(Vec<f32>, Vec<f32>)> {
    use hava_model::norm::InputStatistics;
    let m = store.dim();
    // One sequence at a time: rows kept on disk (over the memory budget) stay there.
    let mut stats = InputStatistics::new(m);
    let mut rows = Vec::new();
    for (seq, frames) in crate::run::with_frames(dataset, train)? {
        rows.resize(frames * m, 0.0);
        store.read(seq, 0..frames, &mut rows)?;
        stats.add(&rows);
    }
    stats
        .finish()
        .ok_or_else(|| TrainError::Options("no training frames for the input statistics".into()))
}

/// Puts the per-channel mean and standard deviation of the training rows
/// ([`input_statistics`]) into `varmap` as `{prefix}input_norm.*` (`psm.` for the PsM's
/// log-mel, `` for stage 1's speech features), so the model normalises its input (see
/// `hava_model::norm`) and the checkpoint carries the statistics inference needs.
pub(crate) fn insert_input_statistics(
    varmap: &candle_nn::VarMap,
    prefix: &str,
    (mean, std): (Vec<f32>, Vec<f32>),
    device: &candle_core::Device,
) -> Result<()> {
    use hava_model::norm::{INPUT_MEAN, INPUT_STD};
    let m = mean.len();
    let mut data = varmap.data().lock().unwrap_or_else(|e| e.into_inner());
    for (name, v) in [(INPUT_MEAN, mean), (INPUT_STD, std)] {
        let t = candle_core::Tensor::from_vec(v, m, device)?;
        data.insert(
            format!("{prefix}{name}"),
            candle_core::Var::from_tensor(&t)?,
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_match_hava_audios_centred_and_placed_windows() {
        // One sequence of 11 rows; compare every span's windows with the reference cut, for
        // the centred window and windows placed ahead of their frame.
        let (frames, dim, window) = (11usize, 2usize, 4usize);
        let values: Vec<f32> = (0..frames * dim).map(|v| v as f32 + 1.0).collect();
        let matrix = FrameMatrix::from_vec(frames, dim, values).unwrap();
        let store = RowStore {
            dim,
            rows: BTreeMap::from([(0, Rows::Memory(matrix.clone()))]),
        };
        for back in [2, 1, 0] {
            let placement = WindowPlacement { window, back };
            let reference = hava_audio::align::placed_windows(&matrix, placement).unwrap();
            if back == 2 {
                assert_eq!(
                    reference,
                    hava_audio::align::centred_windows(&matrix, window).unwrap()
                );
            }
            for start in 0..frames {
                for len in 1..=frames - start {
                    let got = store
                        .windows(0, frames, start, len, placement, None)
                        .unwrap();
                    for i in 0..len {
                        let w = &got[i * window * dim..(i + 1) * window * dim];
                        assert_eq!(
                            w,
                            reference[start + i].as_slice(),
                            "back {back} start {start} len {len}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn windows_perturb_each_frame_once_and_the_same_in_every_window() {
        let (frames, dim, window) = (9usize, 3usize, 4usize);
        let values: Vec<f32> = (0..frames * dim).map(|v| v as f32).collect();
        let store = RowStore {
            dim,
            rows: BTreeMap::from([(
                0,
                Rows::Memory(FrameMatrix::from_vec(frames, dim, values.clone()).unwrap()),
            )]),
        };
        // The reference: every row moved by 1000 x its frame, then cut into windows.
        let moved: Vec<f32> = values
            .iter()
            .enumerate()
            .map(|(i, v)| v + 1000.0 * (i / dim) as f32)
            .collect();
        let reference = hava_audio::align::centred_windows(
            &FrameMatrix::from_vec(frames, dim, moved).unwrap(),
            window,
        )
        .unwrap();
        for (start, len) in [(0, 9), (2, 3), (5, 4)] {
            let mut calls = Vec::new();
            let got = store
                .windows(
                    0,
                    frames,
                    start,
                    len,
                    window,
                    Some(&mut |frame, row: &mut [f32]| {
                        calls.push(frame);
                        row.iter_mut().for_each(|x| *x += 1000.0 * frame as f32);
                    }),
                )
                .unwrap();
            let mut unique = calls.clone();
            unique.dedup();
            assert_eq!(calls, unique, "each row is perturbed once");
            for i in 0..len {
                let w = &got[i * window * dim..(i + 1) * window * dim];
                assert_eq!(
                    w,
                    reference[start + i].as_slice(),
                    "start {start} frame {i}"
                );
            }
        }
    }
}
