//! Decoding speech files (wav: 8-bit unsigned, 16/24/32-bit integer, 32/64-bit float; flac;
//! mp3; ogg/vorbis) into `f32` samples with symphonia, plus mono downmix and a loudness
//! summary for `hava info`.
//!
//! Integer PCM is scaled by `1 / 2^(bits-1)` (8-bit unsigned: `(u - 128) / 128`), the same
//! convention as libsndfile/soundfile, so samples read here equal `soundfile.read(path,
//! dtype='float32')`. Encoder delay and padding that mp3 (LAME tag) and vorbis streams declare
//! are trimmed (gapless decoding), so lossy files come back with the length that was encoded:
//! on the fixtures (LAME-encoded mp3 via libsndfile, vorbis) the decoded samples line up with
//! the encoder's input at lag 0 and match libsndfile's own decode to over 120 dB SNR.
//!
//! Bad input never panics: empty, truncated or random files, headers that announce more data
//! than the file holds, zero-length audio and NaN/infinite float samples each give one
//! [`Error`] naming the file. Nothing is allocated from header claims: buffers grow with the
//! samples actually decoded.

use std::fs::File;
use std::path::{Path, PathBuf};

use symphonia::core::codecs::audio::{AudioCodecParameters, AudioDecoderOptions};
use symphonia::core::errors::Error as SymphoniaError;
use symphonia::core::formats::probe::Hint;
use symphonia::core::formats::{FormatOptions, TrackType};
use symphonia::core::io::{MediaSourceStream, MediaSourceStreamOptions};
use symphonia::core::meta::MetadataOptions;

use crate::{Error, Result};

/// Sample rates a file may have: telephone speech to the fastest studio converters.
const SAMPLE_RATES: std::ops::RangeInclusive<u32> = 4_000..=768_000;

/// Decoded audio.
///
/// `samples` are **interleaved**: frame `f`, channel `c` is `samples[f * channels + c]`
/// (for mono that is simply one sample per frame). Values are nominally in `[-1, 1]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Audio {
    /// Interleaved samples, `frames() * channels` values.
    pub samples: Vec<f32>,
    /// Number of interleaved channels (>= 1).
    pub channels: usize,
    /// Sample rate in Hz.
    pub sample_rate: u32,
    /// Container format, symphonia's short name (`"wave"`, `"flac"`, `"mp3"`, `"ogg"`);
    /// `"memory"` for audio built in memory.
    pub format: String,
    /// Codec, symphonia's short name (e.g. `"pcm_s16le"`, `"flac"`, `"mp3"`, `"vorbis"`).
    pub codec: String,
    /// Bits per source sample where the container states it (PCM, flac); `None` for lossy.
    pub bits_per_sample: Option<u32>,
}

impl Audio {
    /// Mono audio built in memory (e.g. from a pickle or a synthesiser).
    pub fn from_mono(samples: Vec<f32>, sample_rate: u32) -> Self {
        Self {
            samples,
            channels: 1,
            sample_rate,
            format: "memory".to_owned(),
            codec: "f32".to_owned(),
            bits_per_sample: None,
        }
    }

    /// Number of frames (samples per channel).
    pub fn frames(&self) -> usize {
        self.samples.len() / self.channels.max(1)
    }

    /// Duration in seconds.
    pub fn duration_s(&self) -> f64 {
        self.frames() as f64 / f64::from(self.sample_rate)
    }

    /// The samples of one channel (de-interleaved copy).
    pub fn channel(&self, channel: usize) -> Vec<f32> {
        self.samples
            .iter()
            .skip(channel)
            .step_by(self.channels.max(1))
            .copied()
            .collect()
    }

    /// Average of all channels per frame (a copy for mono).
    pub fn downmix_to_mono(&self) -> Vec<f32> {
        downmix_to_mono(&self.samples, self.channels)
    }

    /// This audio downmixed to one channel (metadata kept).
    pub fn into_mono(self) -> Self {
        if self.channels == 1 {
            return self;
        }
        Self {
            samples: downmix_to_mono(&self.samples, self.channels),
            channels: 1,
            ..self
        }
    }

    /// Summary for `hava info`: format, codec, rate, channels, duration, peak and RMS level.
    pub fn info(&self) -> AudioInfo {
        let mut peak = 0.0f64;
        let mut sum_sq = 0.0f64;
        for &s in &self.samples {
            let s = f64::from(s);
            peak = peak.max(s.abs());
            sum_sq += s * s;
        }
        let rms = if self.samples.is_empty() {
            0.0
        } else {
            (sum_sq / self.samples.len() as f64).sqrt()
        };
        AudioInfo {
            format: self.format.clone(),
            codec: self.codec.clone(),
            sample_rate: self.sample_rate,
            channels: self.channels,
            bits_per_sample: self.bits_per_sample,
            frames: self.frames(),
            duration_s: self.duration_s(),
            peak_dbfs: amplitude_to_dbfs(peak),
            rms_dbfs: amplitude_to_dbfs(rms),
        }
    }
}

/// Summary of a decoded file, for `hava info`.
///
/// Levels are over all channels, relative to digital full scale (1.0 = 0 dBFS, so a full-scale
/// sine has a peak of 0 dBFS and an RMS of about -3.01 dBFS); `-inf` for digital silence.
#[derive(Debug, Clone, PartialEq)]
pub struct AudioInfo {
    pub format: String,
    pub codec: String,
    pub sample_rate: u32,
    pub channels: usize,
    pub bits_per_sample: Option<u32>,
    pub frames: usize,
    pub duration_s: f64,
    pub peak_dbfs: f64,
    pub rms_dbfs: f64,
}

impl std::fmt::Display for AudioInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let bits = self
            .bits_per_sample
            .map_or(String::new(), |b| format!(", {b}-bit"));
        write!(
            f,
            "{} / {}{bits}, {} Hz, {} channel{}, {} frames ({:.3} s), peak {:.2} dBFS, RMS {:.2} dBFS",
            self.format,
            self.codec,
            self.sample_rate,
            self.channels,
            if self.channels == 1 { "" } else { "s" },
            self.frames,
            self.duration_s,
            self.peak_dbfs,
            self.rms_dbfs
        )
    }
}

fn amplitude_to_dbfs(amplitude: f64) -> f64 {
    if amplitude > 0.0 {
        20.0 * amplitude.log10()
    } else {
        f64::NEG_INFINITY
    }
}

/// Averages interleaved channels into one; `channels` of 0 or 1 returns a copy.
pub fn downmix_to_mono(interleaved: &[f32], channels: usize) -> Vec<f32> {
    if channels <= 1 {
        return interleaved.to_vec();
    }
    let scale = 1.0 / channels as f64;
    interleaved
        .chunks_exact(channels)
        .map(|frame| (frame.iter().map(|&s| f64::from(s)).sum::<f64>() * scale) as f32)
        .collect()
}

/// Decodes a whole file (all channels, native rate).
pub fn load(path: impl AsRef<Path>) -> Result<Audio> {
    let path = path.as_ref();
    decode_file(path)
}

/// Decodes a file, downmixes it to mono and, if `target_rate` is given and differs from the
/// file's rate, resamples it (see [`crate::resample`]).
pub fn load_mono(path: impl AsRef<Path>, target_rate: Option<u32>) -> Result<Audio> {
    let path = path.as_ref();
    let audio = load(path)?.into_mono();
    match target_rate {
        Some(rate) if rate != audio.sample_rate => {
            let samples = crate::resample::resample(&audio.samples, audio.sample_rate, rate)
                .map_err(|e| match e {
                    Error::FilterTooLarge {
                        from, to, ratio, ..
                    } => Error::UnsupportedRate {
                        path: path.to_path_buf(),
                        from,
                        to,
                        ratio,
                    },
                    other => other,
                })?;
            Ok(Audio {
                samples,
                sample_rate: rate,
                ..audio
            })
        }
        _ => Ok(audio),
    }
}

/// Decodes the file and summarises it (see [`AudioInfo`]).
pub fn info(path: impl AsRef<Path>) -> Result<AudioInfo> {
    Ok(load(path)?.info())
}

fn decode_file(path: &Path) -> Result<Audio> {
    let owned = || path.to_path_buf();
    let mut reader = open_format(path)?;
    let format_name = reader.format_info().short_name.to_owned();
    let track = reader
        .default_track(TrackType::Audio)
        .ok_or_else(|| Error::NoAudioTrack {
            path: owned(),
            reason: "the container lists no audio track".to_owned(),
        })?;
    let track_id = track.id;
    let declared_frames = track.num_frames;
    let params = track
        .codec_params
        .as_ref()
        .and_then(|p| p.audio())
        .ok_or_else(|| Error::NoAudioTrack {
            path: owned(),
            reason: "the audio track has no codec parameters".to_owned(),
        })?
        .clone();
    let mut decoder = symphonia::default::get_codecs()
        .make_audio_decoder(&params, &AudioDecoderOptions::default())
        .map_err(|e| Error::NoAudioTrack {
            path: owned(),
            reason: format!("cannot decode its codec: {e}"),
        })?;
    let codec_name = decoder.codec_info().short_name.to_owned();

    let mut stream = Stream {
        channels: params.channels.as_ref().map(|c| c.count()).unwrap_or(0),
        sample_rate: params.sample_rate.unwrap_or(0),
        samples: Vec::new(),
    };
    stream.decode(path, reader.as_mut(), decoder.as_mut(), track_id)?;
    stream.check(path, declared_frames)?;
    let Stream {
        channels,
        sample_rate,
        samples,
    } = stream;
    Ok(Audio {
        samples,
        channels,
        sample_rate,
        format: format_name,
        codec: codec_name,
        bits_per_sample: params.bits_per_sample.or_else(|| float_pcm_bits(&params)),
    })
}

/// The container reader for `path` (probed from its bytes, hinted by its extension).
fn open_format(path: &Path) -> Result<Box<dyn symphonia::core::formats::FormatReader>> {
    let owned = || path.to_path_buf();
    let file = File::open(path).map_err(|source| Error::Io {
        path: owned(),
        source,
    })?;
    let file_len = file
        .metadata()
        .map_err(|source| Error::Io {
            path: owned(),
            source,
        })?
        .len();
    if file_len == 0 {
        return Err(Error::EmptyFile { path: owned() });
    }
    let mss = MediaSourceStream::new(Box::new(file), MediaSourceStreamOptions::default());
    let mut hint = Hint::new();
    if let Some(ext) = path.extension().and_then(|e| e.to_str()) {
        hint.with_extension(ext);
    }
    symphonia::default::get_probe()
        .probe(
            &hint,
            mss,
            FormatOptions::default(),
            MetadataOptions::default(),
        )
        .map_err(|e| match e {
            SymphoniaError::IoError(io) => Error::Corrupt {
                path: owned(),
                reason: format!("file ends early, while its headers were being read ({io})"),
            },
            other => Error::UnsupportedFormat {
                path: owned(),
                reason: other.to_string(),
            },
        })
}

/// The interleaved samples decoded so far, with the layout the stream states (0 while it
/// has stated none).
struct Stream {
    channels: usize,
    sample_rate: u32,
    samples: Vec<f32>,
}

impl Stream {
    /// Decodes every packet of track `track_id`; the layout may not change on the way.
    fn decode(
        &mut self,
        path: &Path,
        reader: &mut dyn symphonia::core::formats::FormatReader,
        decoder: &mut dyn symphonia::core::codecs::audio::AudioDecoder,
        track_id: u32,
    ) -> Result<()> {
        let corrupt = |reason: String| Error::Corrupt {
            path: path.to_path_buf(),
            reason,
        };
        let mut chunk: Vec<f32> = Vec::new();
        loop {
            let packet = match reader.next_packet() {
                Ok(Some(packet)) => packet,
                Ok(None) => break,
                Err(SymphoniaError::IoError(io)) => {
                    return Err(corrupt(format!(
                        "stream ends early after {} decoded frames ({io})",
                        self.samples.len() / self.channels.max(1)
                    )));
                }
                // A chained ogg stream (a second logical stream begins): what was decoded is
                // the first stream, which for speech input is the whole of it.
                Err(SymphoniaError::ResetRequired) => break,
                Err(e) => return Err(corrupt(e.to_string())),
            };
            if packet.track_id != track_id {
                continue;
            }
            let buffer = decoder.decode(&packet).map_err(|e| {
                corrupt(format!(
                    "packet at timestamp {} does not decode: {e}",
                    packet.pts.get()
                ))
            })?;
            let spec = buffer.spec();
            let buffer_channels = spec.channels().count();
            if self.channels == 0 {
                self.channels = buffer_channels;
            }
            if self.sample_rate == 0 {
                self.sample_rate = spec.rate();
            }
            if buffer_channels != self.channels || spec.rate() != self.sample_rate {
                return Err(corrupt(format!(
                    "stream changes from {} channels at {} Hz to {buffer_channels} channels at {} Hz",
                    self.channels,
                    self.sample_rate,
                    spec.rate()
                )));
            }
            buffer.copy_to_vec_interleaved(&mut chunk);
            self.samples.extend_from_slice(&chunk);
        }
        Ok(())
    }
}

impl Stream {
    /// What the decoded stream must be to be used: a stated layout, a rate hava resamples,
    /// as many frames as the header announced (at least one), every sample finite.
    fn check(&self, path: &Path, declared_frames: Option<u64>) -> Result<()> {
        let Stream {
            channels,
            sample_rate,
            ref samples,
        } = *self;
        let corrupt = |reason: String| Error::Corrupt {
            path: path.to_path_buf(),
            reason,
        };
        if channels == 0 || sample_rate == 0 {
            return Err(corrupt(
                "stream states neither channel count nor sample rate".to_owned(),
            ));
        }
        if !SAMPLE_RATES.contains(&sample_rate) {
            // Found by fuzzing: a 1 Hz stream made the resampler to 16 kHz allocate hundreds
            // of megabytes for a few samples.
            return Err(corrupt(format!(
                "sample rate {sample_rate} Hz is outside {}-{} Hz",
                SAMPLE_RATES.start(),
                SAMPLE_RATES.end()
            )));
        }
        let frames = samples.len() / channels;
        if let Some(declared) = declared_frames
            && (frames as u64) < declared
        {
            return Err(corrupt(format!(
                "header announces {declared} frames but the file holds only {frames} \
             (truncated file or bogus header)"
            )));
        }
        if frames == 0 {
            return Err(Error::NoSamples {
                path: path.to_path_buf(),
            });
        }
        check_finite(path, samples, channels)
    }
}

/// symphonia leaves `bits_per_sample` unset for float PCM; its codec id says the width.
fn float_pcm_bits(params: &AudioCodecParameters) -> Option<u32> {
    use symphonia::core::codecs::audio::well_known::*;
    match params.codec {
        CODEC_ID_PCM_F32LE
        | CODEC_ID_PCM_F32BE
        | CODEC_ID_PCM_F32LE_PLANAR
        | CODEC_ID_PCM_F32BE_PLANAR => Some(32),
        CODEC_ID_PCM_F64LE
        | CODEC_ID_PCM_F64BE
        | CODEC_ID_PCM_F64LE_PLANAR
        | CODEC_ID_PCM_F64BE_PLANAR => Some(64),
        _ => None,
    }
}

fn check_finite(path: &Path, samples: &[f32], channels: usize) -> Result<()> {
    match samples.iter().position(|s| !s.is_finite()) {
        None => Ok(()),
        Some(index) => Err(Error::NonFiniteSample {
            path: PathBuf::from(path),
            frame: index / channels,
            channel: index % channels,
            value: samples[index],
        }),
    }
}
