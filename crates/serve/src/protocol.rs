//! The session protocol of `docs/serve.md`, apart from sockets: the header and the `end`
//! message as the client sends them, the PCM chunks, and the messages the server sends
//! (`ready`, frames in JSON or the binary layout, `end`, `error`). Pure functions, so the
//! rules are tested without a server or a model.

use hava_arkit::{ARKIT_COUNT, ARKIT_NAMES};
use hava_io::one_line;
use serde::{Deserialize, Serialize};

/// The most bytes of one client message (a PCM chunk, the header).
pub const MAX_MESSAGE_BYTES: usize = 1 << 20;
/// The most bytes of the header text.
pub const MAX_HEADER_BYTES: usize = 16 << 10;
/// Accepted input sample rates (Hz).
pub const SAMPLE_RATES: std::ops::RangeInclusive<u32> = 8_000..=96_000;
/// The most output frames per second.
pub const MAX_FPS: f64 = 240.0;
/// The binary frame's magic.
pub const FRAME_MAGIC: &[u8; 4] = b"HVF1";

/// PCM sample layouts a client may send.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleFormat {
    /// 32-bit float, little-endian, in [-1, 1].
    F32le,
    /// 16-bit signed integer, little-endian.
    S16le,
}

impl SampleFormat {
    pub fn bytes(self) -> usize {
        match self {
            SampleFormat::F32le => 4,
            SampleFormat::S16le => 2,
        }
    }
}

/// What each frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutputKind {
    Arkit,
    Pose,
    Vertices,
}

/// How frames are sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    #[default]
    Json,
    Binary,
}

/// The header as sent; unknown fields are errors, so a typo is not silently ignored.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHeader {
    #[serde(rename = "type")]
    kind: String,
    sample_rate: u32,
    #[serde(default = "default_format")]
    format: SampleFormat,
    fps: Option<f64>,
    #[serde(default = "default_outputs")]
    outputs: Vec<OutputKind>,
    #[serde(default)]
    encoding: Encoding,
}

fn default_format() -> SampleFormat {
    SampleFormat::F32le
}

fn default_outputs() -> Vec<OutputKind> {
    vec![OutputKind::Arkit, OutputKind::Pose]
}

/// A checked session header.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    pub sample_rate: u32,
    pub format: SampleFormat,
    /// `None`: the server's rate.
    pub fps: Option<f64>,
    pub arkit: bool,
    pub pose: bool,
    pub vertices: bool,
    pub encoding: Encoding,
}

/// Parses and checks the header text; the error is the message sent to the client.
pub fn parse_header(text: &str) -> Result<Header, String> {
    if text.len() > MAX_HEADER_BYTES {
        return Err(format!(
            "header of {} bytes: at most {MAX_HEADER_BYTES}",
            text.len()
        ));
    }
    let raw: RawHeader =
        // serde quotes the client's own text (an unknown key), control characters and all.
        serde_json::from_str(text).map_err(|e| format!("malformed header: {}", one_line(&e.to_string())))?;
    if raw.kind != "start" {
        return Err(format!(
            "the first message must be {{\"type\": \"start\", ...}}, not type {:?}",
            raw.kind
        ));
    }
    if !SAMPLE_RATES.contains(&raw.sample_rate) {
        return Err(format!(
            "sample_rate {}: must be in {}..={} Hz",
            raw.sample_rate,
            SAMPLE_RATES.start(),
            SAMPLE_RATES.end()
        ));
    }
    if let Some(fps) = raw.fps
        && !(fps.is_finite() && fps > 0.0 && fps <= MAX_FPS)
    {
        return Err(format!("fps {fps}: must be in (0, {MAX_FPS}]"));
    }
    if raw.outputs.is_empty() {
        return Err("outputs is empty: ask for any of arkit, pose, vertices".into());
    }
    let has = |k| raw.outputs.contains(&k);
    Ok(Header {
        sample_rate: raw.sample_rate,
        format: raw.format,
        fps: raw.fps,
        arkit: has(OutputKind::Arkit),
        pose: has(OutputKind::Pose),
        vertices: has(OutputKind::Vertices),
        encoding: raw.encoding,
    })
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnd {
    #[serde(rename = "type")]
    kind: String,
}

/// Checks a text message after the header: only `{"type": "end"}` is one.
pub fn parse_end(text: &str) -> Result<(), String> {
    match serde_json::from_str::<RawEnd>(text) {
        Ok(end) if end.kind == "end" => Ok(()),
        Ok(other) => Err(format!(
            "after the header only binary audio and {{\"type\": \"end\"}} may be sent, not type {:?}",
            other.kind
        )),
        Err(e) => Err(format!(
            "after the header only binary audio and {{\"type\": \"end\"}} may be sent: {}",
            one_line(&e.to_string())
        )),
    }
}

/// Checks a PCM chunk's size: whole samples, at most [`MAX_MESSAGE_BYTES`]; returns the
/// sample count.
pub fn check_chunk(len: usize, format: SampleFormat) -> Result<usize, String> {
    if len > MAX_MESSAGE_BYTES {
        return Err(format!(
            "audio message of {len} bytes: at most {MAX_MESSAGE_BYTES}"
        ));
    }
    let size = format.bytes();
    if !len.is_multiple_of(size) {
        return Err(format!(
            "audio message of {len} bytes holds a partial {size}-byte sample"
        ));
    }
    Ok(len / size)
}

/// Appends a chunk's samples as floats (the chunk is whole samples, see [`check_chunk`]).
pub fn decode_samples(bytes: &[u8], format: SampleFormat, out: &mut Vec<f32>) {
    match format {
        SampleFormat::F32le => out.extend(
            bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        ),
        SampleFormat::S16le => out.extend(
            bytes
                .chunks_exact(2)
                .map(|b| f32::from(i16::from_le_bytes([b[0], b[1]])) / 32768.0),
        ),
    }
}

/// One frame as the session sends it.
pub struct FrameOut<'a> {
    pub index: usize,
    pub fps: f64,
    pub arkit: Option<&'a [f32; ARKIT_COUNT]>,
    /// `Some(None)`: asked for, but the server has no head pose.
    pub pose: Option<Option<[f64; 3]>>,
    pub vertices: Option<&'a [f32]>,
}

impl FrameOut<'_> {
    pub fn time(&self) -> f64 {
        self.index as f64 / self.fps
    }

    /// The JSON frame (only the asked outputs; `pose` is `null` without a head pose).
    pub fn json(&self) -> String {
        #[derive(Serialize)]
        struct Json<'a> {
            #[serde(rename = "type")]
            kind: &'static str,
            index: usize,
            time: f64,
            #[serde(skip_serializing_if = "Option::is_none")]
            arkit: Option<&'a [f32]>,
            #[serde(skip_serializing_if = "Option::is_none")]
            pose: Option<Option<[f32; 3]>>,
            #[serde(skip_serializing_if = "Option::is_none")]
            vertices: Option<&'a [f32]>,
        }
        let json = Json {
            kind: "frame",
            index: self.index,
            time: self.time(),
            arkit: self.arkit.map(|a| a.as_slice()),
            pose: self.pose.map(|p| p.map(|r| r.map(|x| x as f32))),
            vertices: self.vertices,
        };
        serde_json::to_string(&json).expect("a frame serialises")
    }

    /// The binary frame: `HVF1`, `u32` index, `f64` time, then three `u32`-counted `f32`
    /// runs (ARKit weights, pose, vertices), little-endian; a run not asked for is empty.
    pub fn binary(&self) -> Vec<u8> {
        let pose: Option<[f32; 3]> = self.pose.flatten().map(|r| r.map(|x| x as f32));
        let arkit = self.arkit.map_or(&[][..], |a| a.as_slice());
        let pose = pose.as_ref().map_or(&[][..], |p| p.as_slice());
        let vertices = self.vertices.unwrap_or(&[]);
        let mut out =
            Vec::with_capacity(4 + 4 + 8 + 12 + 4 * (arkit.len() + pose.len() + vertices.len()));
        out.extend_from_slice(FRAME_MAGIC);
        out.extend_from_slice(&(self.index as u32).to_le_bytes());
        out.extend_from_slice(&self.time().to_le_bytes());
        for run in [arkit, pose, vertices] {
            out.extend_from_slice(&(run.len() as u32).to_le_bytes());
            for v in run {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        out
    }
}

/// A binary frame read back (the tests' and the bench client's decoder).
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedFrame {
    pub index: u32,
    pub time: f64,
    pub arkit: Vec<f32>,
    pub pose: Vec<f32>,
    pub vertices: Vec<f32>,
}

/// Reads a binary frame; `None` when it is not one.
pub fn decode_binary_frame(bytes: &[u8]) -> Option<DecodedFrame> {
    let rest = bytes.strip_prefix(FRAME_MAGIC)?;
    let (index, rest) = rest.split_first_chunk::<4>()?;
    let (time, mut rest) = rest.split_first_chunk::<8>()?;
    let mut runs: [Vec<f32>; 3] = Default::default();
    for run in &mut runs {
        let (count, tail) = rest.split_first_chunk::<4>()?;
        let n = u32::from_le_bytes(*count) as usize;
        let (values, tail) = tail.split_at_checked(n.checked_mul(4)?)?;
        *run = values
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        rest = tail;
    }
    if !rest.is_empty() {
        return None;
    }
    let [arkit, pose, vertices] = runs;
    Some(DecodedFrame {
        index: u32::from_le_bytes(*index),
        time: f64::from_le_bytes(*time),
        arkit,
        pose,
        vertices,
    })
}

/// `{"type": "ready", ...}`.
pub fn ready_message(session: u64, fps: f64, lookahead_s: f64, vertex_count: usize) -> String {
    serde_json::json!({
        "type": "ready",
        "session": session,
        "fps": fps,
        "lookahead_ms": lookahead_s * 1000.0,
        "arkit_names": ARKIT_NAMES.as_slice(),
        "vertex_count": vertex_count,
    })
    .to_string()
}

/// `{"type": "end", ...}`.
pub fn end_message(frames: usize, audio_seconds: f64, max_lag_s: f64) -> String {
    serde_json::json!({
        "type": "end",
        "frames": frames,
        "audio_seconds": audio_seconds,
        "max_lag_ms": max_lag_s * 1000.0,
    })
    .to_string()
}

/// `{"type": "error", "message": ...}`.
pub fn error_message(message: &str) -> String {
    serde_json::json!({"type": "error", "message": message}).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_defaults_and_fields() {
        let h = parse_header(r#"{"type":"start","sample_rate":48000}"#).unwrap();
        assert_eq!(h.sample_rate, 48000);
        assert_eq!(h.format, SampleFormat::F32le);
        assert_eq!(h.fps, None);
        assert!(h.arkit && h.pose && !h.vertices);
        assert_eq!(h.encoding, Encoding::Json);
        let h = parse_header(
            r#"{"type":"start","sample_rate":16000,"format":"s16le","fps":30,
                "outputs":["vertices"],"encoding":"binary"}"#,
        )
        .unwrap();
        assert_eq!(h.format, SampleFormat::S16le);
        assert_eq!(h.fps, Some(30.0));
        assert!(!h.arkit && !h.pose && h.vertices);
        assert_eq!(h.encoding, Encoding::Binary);
    }

    #[test]
    fn header_errors_name_the_problem() {
        let cases = [
            ("not json", "malformed header"),
            (r#"{"type":"start"}"#, "sample_rate"),
            (r#"{"type":"go","sample_rate":16000}"#, "first message"),
            (
                r#"{"type":"start","sample_rate":16000,"colour":1}"#,
                "colour",
            ),
            (r#"{"type":"start","sample_rate":4000}"#, "8000..=96000"),
            (r#"{"type":"start","sample_rate":16000,"fps":0}"#, "fps"),
            (r#"{"type":"start","sample_rate":16000,"fps":241}"#, "fps"),
            (
                r#"{"type":"start","sample_rate":16000,"format":"u8"}"#,
                "u8",
            ),
            (
                r#"{"type":"start","sample_rate":16000,"outputs":[]}"#,
                "empty",
            ),
            (
                r#"{"type":"start","sample_rate":16000,"outputs":["x"]}"#,
                "arkit",
            ),
            (
                r#"{"type":"start","sample_rate":16000,"encoding":"xml"}"#,
                "xml",
            ),
            // A key with an escaped newline (a fuzzing finding): quoted, still one line.
            (r#"{"ty\npe":"start"}"#, "ty\\npe"),
        ];
        for (text, want) in cases {
            let e = parse_header(text).unwrap_err();
            assert!(e.contains(want) && !e.contains('\n'), "{text}: {e}");
        }
        let e = parse_end(r#"{"en\nd":1}"#).unwrap_err();
        assert!(!e.contains('\n'), "{e}");
        let long = format!(
            r#"{{"type":"start","sample_rate":16000,"pad":"{}"}}"#,
            "x".repeat(MAX_HEADER_BYTES)
        );
        assert!(parse_header(&long).unwrap_err().contains("at most"));
    }

    #[test]
    fn only_end_is_text_after_the_header() {
        parse_end(r#"{"type":"end"}"#).unwrap();
        assert!(parse_end(r#"{"type":"start"}"#).is_err());
        assert!(parse_end(r#"{"type":"end","x":1}"#).is_err());
        assert!(parse_end("end").is_err());
    }

    #[test]
    fn chunks_hold_whole_samples_and_decode() {
        assert_eq!(check_chunk(8, SampleFormat::F32le), Ok(2));
        assert!(
            check_chunk(7, SampleFormat::F32le)
                .unwrap_err()
                .contains("partial")
        );
        assert!(
            check_chunk(3, SampleFormat::S16le)
                .unwrap_err()
                .contains("partial")
        );
        assert!(
            check_chunk(MAX_MESSAGE_BYTES + 4, SampleFormat::F32le)
                .unwrap_err()
                .contains("at most")
        );
        let mut out = Vec::new();
        decode_samples(&0.5f32.to_le_bytes(), SampleFormat::F32le, &mut out);
        decode_samples(
            &[(-16384i16).to_le_bytes(), i16::MAX.to_le_bytes()].concat(),
            SampleFormat::S16le,
            &mut out,
        );
        assert_eq!(out, vec![0.5, -0.5, 32767.0 / 32768.0]);
    }

    #[test]
    fn binary_frame_round_trips_and_json_has_only_the_asked_outputs() {
        let arkit = [0.25f32; ARKIT_COUNT];
        let vertices = [1.0f32, 2.0, 3.0];
        let frame = FrameOut {
            index: 7,
            fps: 60.0,
            arkit: Some(&arkit),
            pose: Some(Some([0.1, -0.2, 0.3])),
            vertices: Some(&vertices),
        };
        let back = decode_binary_frame(&frame.binary()).unwrap();
        assert_eq!(back.index, 7);
        assert_eq!(back.time, 7.0 / 60.0);
        assert_eq!(back.arkit, arkit.to_vec());
        assert_eq!(back.pose, vec![0.1f32, -0.2, 0.3]);
        assert_eq!(back.vertices, vertices.to_vec());
        let mut bytes = frame.binary();
        bytes.push(0);
        assert!(decode_binary_frame(&bytes).is_none());

        let only_pose = FrameOut {
            index: 0,
            fps: 30.0,
            arkit: None,
            pose: Some(None),
            vertices: None,
        };
        let v: serde_json::Value = serde_json::from_str(&only_pose.json()).unwrap();
        assert_eq!(v["type"], "frame");
        assert!(v["pose"].is_null() && v.get("arkit").is_none() && v.get("vertices").is_none());
        assert_eq!(
            decode_binary_frame(&only_pose.binary()).unwrap().pose,
            Vec::<f32>::new()
        );
        let v: serde_json::Value = serde_json::from_str(&frame.json()).unwrap();
        assert_eq!(v["arkit"].as_array().unwrap().len(), ARKIT_COUNT);
        assert_eq!(v["pose"][2].as_f64().unwrap() as f32, 0.3f32);
    }
}
