//! Decoding against libsndfile (soundfile) read-backs written by
//! scripts/fixtures/audio_formats.py, the real speech assets, and bad input.

use std::path::{Path, PathBuf};

use hava_audio::{Error, decode};
use hava_io::npy::NpyArray;
use hava_testkit::max_abs_diff_f64 as max_abs_diff;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/audio_formats")
}

fn speech_assets() -> PathBuf {
    hava_testkit::shared_asset("speech")
}

/// (frames, channels, interleaved values) of a reference array of shape (frames, channels).
fn reference(name: &str) -> (usize, usize, Vec<f64>) {
    let array = NpyArray::read(fixtures().join(name)).unwrap();
    let shape = array.shape().to_vec();
    assert_eq!(shape.len(), 2, "{name}: expected (frames, channels)");
    (shape[0], shape[1], array.to_f64_vec().unwrap())
}

fn check_lossless(file: &str, tolerance: f64, bits: u32) {
    let audio = decode::load(fixtures().join(file)).unwrap();
    let stem = file.rsplit_once('.').unwrap().0;
    let (frames, channels, expected) = reference(&format!("{stem}.npy"));
    assert_eq!(audio.channels, channels, "{file}: channels");
    assert_eq!(audio.frames(), frames, "{file}: frames");
    assert_eq!(audio.bits_per_sample, Some(bits), "{file}: bits");
    let diff = max_abs_diff(&audio.samples, &expected);
    assert!(
        diff <= tolerance,
        "{file}: max |diff| vs soundfile {diff:e} > {tolerance:e}"
    );
}

#[test]
fn lossless_formats_match_soundfile() {
    // 8-bit: within one quantisation step of 1/128 (in practice the same (u - 128) / 128).
    check_lossless("wav_u8_16k.wav", 1.0 / 128.0, 8);
    check_lossless("wav_s16_16k.wav", 1e-6, 16);
    check_lossless("wav_s24_44k.wav", 1e-6, 24);
    check_lossless("wav_s32_22k.wav", 1e-6, 32);
    check_lossless("wav_f32_16k.wav", 1e-6, 32);
    check_lossless("wav_f64_24k.wav", 1e-6, 64);
    check_lossless("wav_s16_stereo_22k.wav", 1e-6, 16);
    check_lossless("flac_s16_16k.flac", 1e-6, 16);
    check_lossless("flac_s24_stereo_32k.flac", 1e-6, 24);
}

#[test]
fn formats_and_rates_are_reported() {
    let wav = decode::load(fixtures().join("wav_s24_44k.wav")).unwrap();
    assert_eq!((wav.sample_rate, wav.format.as_str()), (44100, "wave"));
    let flac = decode::load(fixtures().join("flac_s24_stereo_32k.flac")).unwrap();
    assert_eq!(
        (flac.sample_rate, flac.channels, flac.codec.as_str()),
        (32000, 2, "flac")
    );
    let ogg = decode::load(fixtures().join("ogg_vorbis_44k.ogg")).unwrap();
    assert_eq!((ogg.format.as_str(), ogg.codec.as_str()), ("ogg", "vorbis"));
    let mp3 = decode::load(fixtures().join("mp3_stereo_22k.mp3")).unwrap();
    assert_eq!((mp3.sample_rate, mp3.channels), (22050, 2));
}

/// Best lag (in frames, decoded relative to source) and the SNR at that lag, channel 0.
fn best_alignment(decoded: &[f32], source: &[f64], channels: usize, max_lag: i64) -> (i64, f64) {
    let dec: Vec<f64> = decoded
        .iter()
        .step_by(channels)
        .map(|&s| f64::from(s))
        .collect();
    let src: Vec<f64> = source.iter().step_by(channels).copied().collect();
    let mut best = (0, f64::NEG_INFINITY);
    for lag in -max_lag..=max_lag {
        let (mut signal, mut error) = (0.0, 0.0);
        for (i, &s) in src.iter().enumerate() {
            let j = i as i64 + lag;
            if j < 0 || j as usize >= dec.len() {
                continue;
            }
            signal += s * s;
            error += (dec[j as usize] - s).powi(2);
        }
        let snr = 10.0 * (signal / error).log10();
        if snr > best.1 {
            best = (lag, snr);
        }
    }
    best
}

fn check_lossy(file: &str, min_snr_db: f64) {
    let audio = decode::load(fixtures().join(file)).unwrap();
    let stem = file.rsplit_once('.').unwrap().0;
    let (frames, channels, source) = reference(&format!("source_{stem}.npy"));
    let (_, _, libsndfile) = reference(&format!("{stem}.npy"));
    assert_eq!(audio.channels, channels, "{file}: channels");
    // Gapless decoding trims the encoder delay and padding: the encoded length comes back.
    assert_eq!(
        audio.frames(),
        frames,
        "{file}: frames after gapless trimming"
    );
    let (lag, snr) = best_alignment(&audio.samples, &source, channels, 1200);
    eprintln!("{file}: best lag {lag} frames, SNR vs source {snr:.1} dB");
    assert_eq!(lag, 0, "{file}: decoded audio is offset from the source");
    assert!(
        snr >= min_snr_db,
        "{file}: SNR {snr:.1} dB < {min_snr_db} dB"
    );
    let (lag_sf, snr_sf) = best_alignment(&audio.samples, &libsndfile, channels, 1200);
    eprintln!(
        "{file}: codec {} best lag vs libsndfile {lag_sf}, SNR {snr_sf:.1} dB",
        audio.codec
    );
    assert_eq!(lag_sf, 0, "{file}: offset from libsndfile's decode");
    // Two decoders of the same stream: equal up to float rounding.
    assert!(snr_sf >= 90.0, "{file}: SNR vs libsndfile {snr_sf:.1} dB");
}

#[test]
fn lossy_formats_match_source_after_gapless_trim() {
    // Observed: lag 0 against both the source and libsndfile (symphonia trims the LAME
    // encoder delay/padding and vorbis pre-skip, as libsndfile does); SNR against the source
    // 17 dB (vorbis) to 45 dB (mp3 at 22 kHz), lowered by the chirp's top octave that the
    // encoders drop; against libsndfile over 120 dB.
    check_lossy("ogg_vorbis_44k.ogg", 12.0);
    check_lossy("mp3_44k.mp3", 12.0);
    check_lossy("mp3_stereo_22k.mp3", 12.0);
}

#[test]
fn downmix_averages_channels() {
    let stereo = decode::load(fixtures().join("wav_s16_stereo_22k.wav")).unwrap();
    let mono = stereo.downmix_to_mono();
    assert_eq!(mono.len(), stereo.frames());
    for (i, &m) in mono.iter().enumerate().step_by(97) {
        let expected = (stereo.samples[2 * i] + stereo.samples[2 * i + 1]) / 2.0;
        assert!((m - expected).abs() < 1e-7);
    }
    let loaded = decode::load_mono(fixtures().join("wav_s16_stereo_22k.wav"), None).unwrap();
    assert_eq!(loaded.channels, 1);
    assert_eq!(loaded.samples, mono);
}

#[test]
fn load_mono_resamples_to_target_rate() {
    let audio = decode::load_mono(fixtures().join("wav_s24_44k.wav"), Some(16000)).unwrap();
    assert_eq!(audio.sample_rate, 16000);
    let source = decode::load(fixtures().join("wav_s24_44k.wav")).unwrap();
    assert_eq!(
        audio.frames(),
        hava_audio::resample::output_len(source.frames(), 44100, 16000)
    );
}

#[test]
fn info_levels_match_the_samples() {
    let audio = decode::load(fixtures().join("wav_f64_24k.wav")).unwrap();
    let (_, _, expected) = reference("wav_f64_24k.npy");
    let peak = expected.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let rms = (expected.iter().map(|v| v * v).sum::<f64>() / expected.len() as f64).sqrt();
    let info = audio.info();
    assert!((info.peak_dbfs - 20.0 * peak.log10()).abs() < 1e-4);
    assert!((info.rms_dbfs - 20.0 * rms.log10()).abs() < 1e-4);
    assert!((info.duration_s - expected.len() as f64 / 24000.0).abs() < 1e-12);
    let line = info.to_string();
    assert!(line.contains("24000 Hz") && line.contains("dBFS"), "{line}");
}

#[test]
fn every_speech_asset_loads() {
    let dir = speech_assets();
    let Ok(entries) = std::fs::read_dir(&dir) else {
        hava_testkit::skip_optional(&format!("speech assets not found at {}", dir.display()));
        return;
    };
    let mut paths: Vec<PathBuf> = entries.map(|e| e.unwrap().path()).collect();
    paths.sort();
    assert!(!paths.is_empty(), "{} is empty", dir.display());
    let mut rates = Vec::new();
    for path in &paths {
        let audio = decode::load(path).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            audio.duration_s() > 1.0,
            "{}: suspiciously short",
            path.display()
        );
        let info = audio.info();
        assert!(info.peak_dbfs <= 0.0 && info.rms_dbfs > -60.0, "{info}");
        let mono = decode::load_mono(path, Some(16000)).unwrap();
        assert_eq!(mono.sample_rate, 16000);
        eprintln!("{}: {info}", path.display());
        rates.push(audio.sample_rate);
    }
    for rate in [16000, 22000, 24000, 44100, 48000] {
        assert!(rates.contains(&rate), "no asset at {rate} Hz was decoded");
    }
}

#[test]
fn speech_matches_soundfile_exactly() {
    // librosa_mel.py saves 2048 samples of this file as soundfile reads them, plus sums over
    // the first 3 s (the span its log-mel references use).
    let path = speech_assets().join("faceformer_test.wav");
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/librosa_mel");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixtures.join("manifest.json")).unwrap())
            .unwrap();
    let facts = &manifest["faceformer"];
    if !path.exists() || facts.is_null() {
        hava_testkit::skip_optional(&format!(
            "{} (or its librosa_mel reference) not found",
            path.display()
        ));
        return;
    }
    let audio = decode::load(&path).unwrap();
    assert_eq!(audio.channels, 1);
    assert_eq!(audio.frames() as u64, facts["frames"].as_u64().unwrap());
    let offset = facts["samples_offset"].as_u64().unwrap() as usize;
    let expected = NpyArray::read(fixtures.join("faceformer_head_samples.npy"))
        .unwrap()
        .to_f64_vec()
        .unwrap();
    let ours = &audio.samples[offset..offset + expected.len()];
    assert_eq!(
        max_abs_diff(ours, &expected),
        0.0,
        "samples differ from soundfile's"
    );
    let span = &audio.samples[..3 * 44100];
    let sum: f64 = span.iter().map(|&s| f64::from(s)).sum();
    let sum_sq: f64 = span.iter().map(|&s| f64::from(s) * f64::from(s)).sum();
    assert!((sum - facts["sum_first_3s"].as_f64().unwrap()).abs() < 1e-9);
    assert!((sum_sq - facts["sum_sq_first_3s"].as_f64().unwrap()).abs() < 1e-9);
}

// ---- bad input ----------------------------------------------------------------------------

fn write_temp(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// A canonical 44-byte PCM wav header followed by `data`, with the data chunk size field set
/// to `declared_data_bytes`.
fn wav_bytes(format_tag: u16, bits: u16, declared_data_bytes: u32, data: &[u8]) -> Vec<u8> {
    let channels = 1u16;
    let rate = 16000u32;
    let block_align = channels * bits / 8;
    let mut b = Vec::new();
    b.extend_from_slice(b"RIFF");
    b.extend_from_slice(&(36u32.saturating_add(declared_data_bytes)).to_le_bytes());
    b.extend_from_slice(b"WAVEfmt ");
    b.extend_from_slice(&16u32.to_le_bytes());
    b.extend_from_slice(&format_tag.to_le_bytes());
    b.extend_from_slice(&channels.to_le_bytes());
    b.extend_from_slice(&rate.to_le_bytes());
    b.extend_from_slice(&(rate * u32::from(block_align)).to_le_bytes());
    b.extend_from_slice(&block_align.to_le_bytes());
    b.extend_from_slice(&bits.to_le_bytes());
    b.extend_from_slice(b"data");
    b.extend_from_slice(&declared_data_bytes.to_le_bytes());
    b.extend_from_slice(data);
    b
}

fn assert_error_names_file(result: hava_audio::Result<decode::Audio>, path: &Path) -> Error {
    let err = result.expect_err("bad input must not decode");
    let message = err.to_string();
    assert!(
        message.contains(&path.display().to_string()),
        "error does not name the file: {message}"
    );
    assert!(!message.contains('\n'), "error is not one line: {message}");
    err
}

#[test]
fn missing_and_empty_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.wav");
    let err = assert_error_names_file(decode::load(&missing), &missing);
    assert!(matches!(err, Error::Io { .. }), "{err:?}");
    let empty = write_temp(&dir, "empty.wav", b"");
    let err = assert_error_names_file(decode::load(&empty), &empty);
    assert!(matches!(err, Error::EmptyFile { .. }), "{err:?}");
}

#[test]
fn random_bytes_are_rejected_without_panicking() {
    let dir = tempfile::tempdir().unwrap();
    // Deterministic pseudo-random bytes (xorshift), in files of several sizes and with the
    // extensions the probe uses as hints.
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    for (k, len) in [1usize, 7, 44, 512, 4096, 65536].into_iter().enumerate() {
        let bytes: Vec<u8> = (0..len)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 24) as u8
            })
            .collect();
        for ext in ["wav", "mp3", "flac", "ogg", "bin"] {
            let path = write_temp(&dir, &format!("random{k}.{ext}"), &bytes);
            assert_error_names_file(decode::load(&path), &path);
        }
    }
}

#[test]
fn garbage_after_valid_magic_is_rejected_without_panicking() {
    let dir = tempfile::tempdir().unwrap();
    let mut state = 0x1234_5678_9ABC_DEF1u64;
    let mut noise = |n: usize| -> Vec<u8> {
        (0..n)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 32) as u8
            })
            .collect()
    };
    for (magic, ext) in [
        (&b"fLaC"[..], "flac"),
        (&b"OggS"[..], "ogg"),
        (&b"ID3\x04\x00\x00\x00\x00\x00\x10"[..], "mp3"),
        (&b"\xFF\xFB\x90\x64"[..], "mp3"),
        (&b"RIFF\x24\x00\x00\x00WAVE"[..], "wav"),
    ] {
        for len in [16usize, 300, 5000] {
            let mut bytes = magic.to_vec();
            bytes.extend(noise(len));
            let path = write_temp(&dir, &format!("magic{len}.{ext}"), &bytes);
            assert_error_names_file(decode::load(&path), &path);
        }
    }
}

#[test]
fn truncated_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    for file in [
        "wav_s16_16k.wav",
        "wav_f32_16k.wav",
        "flac_s16_16k.flac",
        "ogg_vorbis_44k.ogg",
        "mp3_44k.mp3",
    ] {
        let bytes = std::fs::read(fixtures().join(file)).unwrap();
        for keep in [20, bytes.len() / 2] {
            let path = write_temp(&dir, &format!("cut{keep}_{file}"), &bytes[..keep]);
            let err = assert_error_names_file(decode::load(&path), &path);
            eprintln!("{file} cut to {keep} bytes: {err}");
        }
    }
}

#[test]
fn header_claiming_a_huge_data_chunk_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let data: Vec<u8> = (0..2000u32)
        .flat_map(|i| ((i % 200) as i16 * 50).to_le_bytes())
        .collect();
    let path = write_temp(&dir, "huge.wav", &wav_bytes(1, 16, 0xFFFF_FFF0, &data));
    let err = assert_error_names_file(decode::load(&path), &path);
    assert!(matches!(err, Error::Corrupt { .. }), "{err:?}");
}

#[test]
fn zero_length_audio_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_temp(&dir, "zero.wav", &wav_bytes(1, 16, 0, &[]));
    let err = assert_error_names_file(decode::load(&path), &path);
    assert!(matches!(err, Error::NoSamples { .. }), "{err:?}");
}

#[test]
fn non_finite_float_samples_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bad) in [
        ("nan", f32::NAN),
        ("inf", f32::INFINITY),
        ("neginf", f32::NEG_INFINITY),
    ] {
        let mut values = vec![0.25f32; 100];
        values[37] = bad;
        let data: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let path = write_temp(&dir, &format!("{name}.wav"), &wav_bytes(3, 32, 400, &data));
        let err = assert_error_names_file(decode::load(&path), &path);
        match err {
            Error::NonFiniteSample { frame, channel, .. } => assert_eq!((frame, channel), (37, 0)),
            other => panic!("{name}: expected NonFiniteSample, got {other:?}"),
        }
    }
    // The hand-written header itself is valid: the same file with finite values decodes.
    let data: Vec<u8> = [0.25f32; 100]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let path = write_temp(&dir, "finite.wav", &wav_bytes(3, 32, 400, &data));
    assert_eq!(decode::load(&path).unwrap().samples, vec![0.25f32; 100]);
}

#[test]
fn a_rate_needing_a_huge_resampling_filter_is_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("coprime.wav");
    // 136,447 Hz reduces to 136447:16000 against 16 kHz: a filter of ~305k frames.
    hava_testkit::write_wav_i16(&path, &[0, 100, -100, 0], 136_447);
    let error = decode::load_mono(&path, Some(16_000)).unwrap_err();
    assert!(
        matches!(&error, Error::UnsupportedRate { from: 136_447, to: 16_000, ratio, .. } if ratio == "136447:16000"),
        "{error:?}"
    );
    let message = error.to_string();
    assert!(
        message.contains("coprime.wav") && message.contains("ffmpeg -i IN -ar 16000"),
        "{message}"
    );
    // The same file at its own rate loads.
    assert_eq!(decode::load_mono(&path, None).unwrap().samples.len(), 4);
}
