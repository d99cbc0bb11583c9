//! The one seeded random generator of the workspace: SplitMix64 (64-bit state, passes
//! BigCrush, trivially seedable). Written here rather than taken from `rand` so that a
//! corpus, a model's initial weights and a training plan are reproducible from their seed bit
//! for bit, whatever an external crate's algorithms do between versions.

/// Weyl increment of SplitMix64 (the golden ratio in 64 bits).
const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

/// SplitMix64 with the distributions hava draws from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// The generator whose state is `state` (the algorithm's own seeding).
    pub fn new(state: u64) -> SplitMix64 {
        SplitMix64 { state }
    }

    /// The generator for `seed` with the seed first mixed with the Weyl constant (seed 0
    /// does not start from state 0). The corpus generator's seeding.
    pub fn seeded(seed: u64) -> SplitMix64 {
        SplitMix64::new(seed ^ GOLDEN)
    }

    /// An independent stream for a named purpose and index, so adding draws to one part of a
    /// generator does not shift the numbers another part gets.
    pub fn derive(seed: u64, purpose: &str, index: u64) -> SplitMix64 {
        let mut r = SplitMix64::seeded(
            seed ^ fnv1a(purpose).rotate_left(17) ^ index.wrapping_mul(0xd6e8_feb8_6659_fd93),
        );
        r.next_u64();
        r
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)` (53 bits).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(f64::MIN_POSITIVE);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Uniform integer in `0..n` (`n > 0`), by rejection so every value is equally likely.
    pub fn below(&mut self, n: u64) -> u64 {
        debug_assert!(n > 0);
        let n = n.max(1);
        let zone = u64::MAX - u64::MAX % n;
        loop {
            let x = self.next_u64();
            if x < zone {
                return x % n;
            }
        }
    }

    /// Fisher-Yates shuffle with [`SplitMix64::below`].
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.below(i as u64 + 1) as usize;
            items.swap(i, j);
        }
    }

    /// Integer in `0..n` as `floor(uniform * n)`: the corpus generator's draw, kept (its tiny
    /// bias included) so corpora made before stay reproducible from their seeds.
    pub fn below_scaled(&mut self, n: usize) -> usize {
        (self.uniform() * n as f64) as usize % n.max(1)
    }

    /// Fisher-Yates shuffle with [`SplitMix64::below_scaled`] (the corpus generator's).
    pub fn shuffle_scaled<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.below_scaled(i + 1);
            items.swap(i, j);
        }
    }
}

/// `len` values in `[-1, 1)` from xorshift64 (13, 7, 17) seeded by `seed`: the test and
/// benchmark inputs made in Rust (cheaper than SplitMix64's distributions, and the inputs
/// the engine's references were checked on).
pub fn xorshift_symmetric(len: usize, seed: u64) -> Vec<f32> {
    let mut s = seed.wrapping_mul(GOLDEN) | 1;
    (0..len)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

/// FNV-1a of a string: a hash stable across runs and platforms (std's is seeded per process).
pub fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_reference_splitmix64() {
        // Vigna's splitmix64.c seeded with 1234567: its first outputs.
        let mut r = SplitMix64::new(1_234_567);
        assert_eq!(r.next_u64(), 6_457_827_717_110_365_317);
        assert_eq!(r.next_u64(), 3_203_168_211_198_807_973);
        assert_eq!(r.next_u64(), 9_817_491_932_198_370_423);
    }

    #[test]
    fn same_seed_same_stream_and_purposes_differ() {
        let a: Vec<u64> = (0..4).map(|_| SplitMix64::seeded(7).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let mut x = SplitMix64::derive(7, "blink", 0);
        let mut y = SplitMix64::derive(7, "pose", 0);
        assert_ne!(x.next_u64(), y.next_u64());
        let mean: f64 = (0..20000).map(|_| x.uniform()).sum::<f64>() / 20000.0;
        assert!((mean - 0.5).abs() < 0.01, "{mean}");
        let var: f64 = (0..20000).map(|_| y.normal().powi(2)).sum::<f64>() / 20000.0;
        assert!((var - 1.0).abs() < 0.05, "{var}");
    }

    #[test]
    fn below_covers_its_range_evenly() {
        let mut rng = SplitMix64::new(7);
        let mut counts = [0usize; 5];
        for _ in 0..50_000 {
            counts[rng.below(5) as usize] += 1;
        }
        assert!(
            counts.iter().all(|&c| (9_000..11_000).contains(&c)),
            "{counts:?}"
        );
        let mut scaled = [0usize; 5];
        for _ in 0..50_000 {
            scaled[rng.below_scaled(5)] += 1;
        }
        assert!(
            scaled.iter().all(|&c| (9_000..11_000).contains(&c)),
            "{scaled:?}"
        );
    }

    #[test]
    fn shuffles_are_permutations() {
        let mut items: Vec<u32> = (0..100).collect();
        SplitMix64::new(3).shuffle(&mut items);
        let mut other: Vec<u32> = (0..100).collect();
        SplitMix64::new(3).shuffle_scaled(&mut other);
        assert_ne!(items, (0..100).collect::<Vec<_>>());
        items.sort_unstable();
        other.sort_unstable();
        assert_eq!(items, (0..100).collect::<Vec<_>>());
        assert_eq!(other, items);
    }
}
