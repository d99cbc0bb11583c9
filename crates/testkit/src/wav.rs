//! Mono 16-bit PCM wav files for tests (the plain 44-byte header every decoder reads).

use std::path::Path;

/// Writes `samples` as a mono 16-bit PCM wav at `rate` Hz.
pub fn write_wav_i16(path: &Path, samples: &[i16], rate: u32) {
    let data_len = (samples.len() * 2) as u32;
    let mut b = Vec::with_capacity(44 + samples.len() * 2);
    b.extend_from_slice(b"RIFF");
    b.extend_from_slice(&(36 + data_len).to_le_bytes());
    b.extend_from_slice(b"WAVEfmt ");
    b.extend_from_slice(&16u32.to_le_bytes());
    b.extend_from_slice(&1u16.to_le_bytes()); // PCM
    b.extend_from_slice(&1u16.to_le_bytes()); // mono
    b.extend_from_slice(&rate.to_le_bytes());
    b.extend_from_slice(&(rate * 2).to_le_bytes());
    b.extend_from_slice(&2u16.to_le_bytes());
    b.extend_from_slice(&16u16.to_le_bytes());
    b.extend_from_slice(b"data");
    b.extend_from_slice(&data_len.to_le_bytes());
    for s in samples {
        b.extend_from_slice(&s.to_le_bytes());
    }
    std::fs::write(path, b).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// Writes float samples (clamped to [-1, 1], scaled by 32767 and rounded) as a mono 16-bit
/// PCM wav at `rate` Hz.
pub fn write_wav(path: &Path, samples: &[f32], rate: u32) {
    let pcm: Vec<i16> = samples
        .iter()
        .map(|s| (s.clamp(-1.0, 1.0) * 32767.0).round() as i16)
        .collect();
    write_wav_i16(path, &pcm, rate);
}

/// Speech-like audio at `rate` Hz: a gliding harmonic voice with syllable-rate loudness
/// changes and a little seeded noise, so features and poses vary over time.
pub fn synthetic_speech(seconds: f64, rate: u32, seed: u64) -> Vec<f32> {
    let n = (seconds * f64::from(rate)) as usize;
    // xorshift64 noise: these waveforms are what the tests' recorded numbers were made on.
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut phase = 0.0f64;
    (0..n)
        .map(|i| {
            let t = i as f64 / f64::from(rate);
            let f0 = 120.0 + 40.0 * (2.0 * std::f64::consts::PI * 0.7 * t).sin();
            phase += 2.0 * std::f64::consts::PI * f0 / f64::from(rate);
            let envelope = 0.5 + 0.5 * (2.0 * std::f64::consts::PI * 4.0 * t).sin();
            let voice: f64 = (1..6).map(|h| (phase * h as f64).sin() / h as f64).sum();
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let noise = ((s >> 40) as f64 / (1u64 << 24) as f64) * 2.0 - 1.0;
            (0.25 * envelope * voice + 0.01 * noise) as f32
        })
        .collect()
}
