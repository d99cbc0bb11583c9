//! What each epoch trains on, in which order: stage-1 chunks of consecutive frames of one
//! sequence, stage-2 windows of `seq_len` frames, both shuffled by a generator seeded from
//! the run's seed and the epoch number alone. An epoch's plan therefore never depends on
//! what ran before it, and a resumed run only needs the epoch and the batch position.

use hava_rng::SplitMix64;

/// Distinct streams for distinct purposes from one run seed.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Purpose {
    Stage1Epoch = 1,
    Stage2Epoch = 2,
    Holdout = 3,
}

/// The generator for `purpose` in `epoch` of a run seeded with `seed`.
pub(crate) fn rng_for(seed: u64, purpose: Purpose, epoch: u64) -> SplitMix64 {
    let mut mix = SplitMix64::new(seed ^ (purpose as u64).wrapping_mul(0xA24B_AED4_963E_E407));
    let base = mix.next_u64();
    let mut rng = SplitMix64::new(base ^ epoch.wrapping_mul(0x9FB2_1C65_1E98_DF25));
    rng.next_u64();
    rng
}

/// Frames `start..start + len` of sequence `seq` (an index into the dataset).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Span {
    pub seq: usize,
    pub start: usize,
    pub len: usize,
}

/// Stage 1's epoch: every frame of every training sequence once, cut into chunks of at
/// most `batch` consecutive frames. Each sequence's chunk boundaries move by a random
/// offset every epoch (so no pair of neighbouring frames is always split), then the
/// chunks are shuffled.
pub(crate) fn stage1_epoch(
    sequences: &[(usize, usize)],
    batch: usize,
    seed: u64,
    epoch: u64,
) -> Vec<Span> {
    let mut rng = rng_for(seed, Purpose::Stage1Epoch, epoch);
    let mut spans = Vec::new();
    for &(seq, frames) in sequences {
        if frames == 0 {
            continue;
        }
        let offset = rng.below(batch.min(frames) as u64) as usize;
        if offset > 0 {
            spans.push(Span {
                seq,
                start: 0,
                len: offset,
            });
        }
        let mut start = offset;
        while start < frames {
            let len = batch.min(frames - start);
            spans.push(Span { seq, start, len });
            start += len;
        }
    }
    rng.shuffle(&mut spans);
    spans
}

/// Validation chunks: each sequence from frame 0 in chunks of `batch`, in order.
pub(crate) fn sequential_chunks(sequences: &[(usize, usize)], batch: usize) -> Vec<Span> {
    let mut spans = Vec::new();
    for &(seq, frames) in sequences {
        let mut start = 0;
        while start < frames {
            let len = batch.min(frames - start);
            spans.push(Span { seq, start, len });
            start += len;
        }
    }
    spans
}

/// Stage 2's epoch: non-overlapping windows of `seq_len` frames from every sequence at
/// least that long, starting at a random offset within the sequence's slack, shuffled and
/// grouped `batch` at a time (the last group may be smaller).
pub(crate) fn stage2_epoch(
    sequences: &[(usize, usize)],
    seq_len: usize,
    batch: usize,
    seed: u64,
    epoch: u64,
) -> Vec<Vec<Span>> {
    let mut rng = rng_for(seed, Purpose::Stage2Epoch, epoch);
    let mut windows = Vec::new();
    for &(seq, frames) in sequences {
        let count = frames / seq_len;
        if count == 0 {
            continue;
        }
        let slack = frames - count * seq_len;
        let offset = rng.below(slack as u64 + 1) as usize;
        windows.extend((0..count).map(|k| Span {
            seq,
            start: offset + k * seq_len,
            len: seq_len,
        }));
    }
    rng.shuffle(&mut windows);
    windows.chunks(batch).map(<[Span]>::to_vec).collect()
}

/// Validation windows: from frame 0 of each sequence, in order, grouped `batch` at a time.
pub(crate) fn stage2_validation(
    sequences: &[(usize, usize)],
    seq_len: usize,
    batch: usize,
) -> Vec<Vec<Span>> {
    let windows: Vec<Span> = sequences
        .iter()
        .flat_map(|&(seq, frames)| {
            (0..frames / seq_len).map(move |k| Span {
                seq,
                start: k * seq_len,
                len: seq_len,
            })
        })
        .collect();
    windows.chunks(batch).map(<[Span]>::to_vec).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn below_is_uniform_enough_and_in_range() {
        let mut rng = SplitMix64::new(7);
        let mut counts = [0usize; 5];
        for _ in 0..50_000 {
            counts[rng.below(5) as usize] += 1;
        }
        for c in counts {
            assert!((9_500..10_500).contains(&c), "{counts:?}");
        }
    }

    #[test]
    fn stage1_epoch_covers_every_frame_once_in_consecutive_chunks() {
        let seqs = [(0, 100), (3, 7), (5, 64)];
        for epoch in 0..5 {
            let spans = stage1_epoch(&seqs, 16, 42, epoch);
            for &(seq, frames) in &seqs {
                let mut covered = vec![0u8; frames];
                for s in spans.iter().filter(|s| s.seq == seq) {
                    assert!(s.len >= 1 && s.len <= 16);
                    for c in &mut covered[s.start..s.start + s.len] {
                        *c += 1;
                    }
                }
                assert!(covered.iter().all(|&c| c == 1), "seq {seq} epoch {epoch}");
            }
        }
    }

    #[test]
    fn plans_depend_on_seed_and_epoch_only() {
        let seqs = [(0, 300), (1, 200)];
        assert_eq!(stage1_epoch(&seqs, 64, 1, 3), stage1_epoch(&seqs, 64, 1, 3));
        assert_ne!(stage1_epoch(&seqs, 64, 1, 3), stage1_epoch(&seqs, 64, 1, 4));
        assert_ne!(stage1_epoch(&seqs, 64, 1, 3), stage1_epoch(&seqs, 64, 2, 3));
        assert_eq!(
            stage2_epoch(&seqs, 30, 8, 1, 0),
            stage2_epoch(&seqs, 30, 8, 1, 0)
        );
    }

    #[test]
    fn stage2_windows_fit_their_sequences_and_do_not_overlap() {
        let seqs = [(0, 95), (1, 29), (2, 60)];
        let batches = stage2_epoch(&seqs, 30, 4, 9, 0);
        let windows: Vec<Span> = batches.iter().flatten().copied().collect();
        assert_eq!(windows.len(), 3 + 2);
        assert!(batches.iter().all(|b| b.len() <= 4));
        for w in &windows {
            let frames = seqs.iter().find(|s| s.0 == w.seq).unwrap().1;
            assert!(w.start + w.len <= frames);
        }
        let mut seq0: Vec<usize> = windows
            .iter()
            .filter(|w| w.seq == 0)
            .map(|w| w.start)
            .collect();
        seq0.sort();
        assert!(seq0.windows(2).all(|p| p[1] - p[0] == 30));
    }
}
