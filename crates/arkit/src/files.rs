//! ARKit weight tracks on disk: `arkit.json` (hava's own, read back by hava) and
//! `arkit.csv` in the layout Unreal's Live Link Face app records (`Timecode`,
//! `BlendShapeCount`, the 52 shapes in PascalCase, head yaw/pitch/roll, both eyes'
//! yaw/pitch/roll: 61 values per frame). Both are written atomically.

use std::io::Write;
use std::path::Path;

use hava_io::atomic::write_atomically;
use serde::{Deserialize, Serialize};

use crate::error::{ArkitError, Result};
use crate::names::{ARKIT_COUNT, ARKIT_NAMES, pascal_case};

/// Per-frame ARKit weights at a frame rate, with the head's rotation when there is one.
#[derive(Debug, Clone, PartialEq)]
pub struct ArkitTrack {
    pub fps: f64,
    pub weights: Vec<[f32; ARKIT_COUNT]>,
    /// Head yaw, pitch, roll per frame (radians; yaw about +y, pitch about +x, roll about +z
    /// of the face's frame, applied roll then pitch then yaw).
    pub head_rotation: Option<Vec<[f32; 3]>>,
}

#[derive(Serialize, Deserialize)]
struct JsonFile {
    format: String,
    version: u32,
    fps: f64,
    names: Vec<String>,
    weights: Vec<Vec<f32>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    head_rotation: Option<JsonRotation>,
}

#[derive(Serialize, Deserialize)]
struct JsonRotation {
    order: String,
    units: String,
    values: Vec<[f32; 3]>,
}

const FORMAT: &str = "hava-arkit";

impl ArkitTrack {
    fn check(&self) -> Result<()> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(ArkitError::Invalid(format!(
                "frame rate {} is not positive",
                self.fps
            )));
        }
        if let Some(rot) = &self.head_rotation
            && rot.len() != self.weights.len()
        {
            return Err(ArkitError::Invalid(format!(
                "{} head rotations for {} frames",
                rot.len(),
                self.weights.len()
            )));
        }
        Ok(())
    }

    /// Writes `arkit.json`: `{format, version, fps, names, weights: [[52 per frame]],
    /// head_rotation?: {order: "yaw,pitch,roll", units: "radians", values}}`.
    pub fn write_json(&self, path: &Path) -> Result<()> {
        self.check()?;
        let file = JsonFile {
            format: FORMAT.into(),
            version: 1,
            fps: self.fps,
            names: ARKIT_NAMES.iter().map(|s| s.to_string()).collect(),
            weights: self.weights.iter().map(|w| w.to_vec()).collect(),
            head_rotation: self.head_rotation.as_ref().map(|values| JsonRotation {
                order: "yaw,pitch,roll".into(),
                units: "radians".into(),
                values: values.clone(),
            }),
        };
        let text = serde_json::to_vec(&file).map_err(|e| ArkitError::Invalid(e.to_string()))?;
        write_atomically(path, |w| w.write_all(&text)).map_err(|e| ArkitError::io(path, e))
    }

    /// Reads a file [`ArkitTrack::write_json`] wrote (names may come in any order; shapes
    /// it lacks are 0).
    pub fn read_json(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| ArkitError::io(path, e))?;
        let file: JsonFile = serde_json::from_slice(&bytes)
            .map_err(|e| ArkitError::format(path, format!("not an ARKit track: {e}")))?;
        if file.format != FORMAT {
            return Err(ArkitError::format(
                path,
                format!("format is {:?}, expected {FORMAT:?}", file.format),
            ));
        }
        let mut index = Vec::with_capacity(file.names.len());
        for name in &file.names {
            index.push(crate::names::arkit_index(name).ok_or_else(|| {
                ArkitError::format(path, format!("unknown ARKit shape {name:?}"))
            })?);
        }
        let mut weights = Vec::with_capacity(file.weights.len());
        for (t, row) in file.weights.iter().enumerate() {
            if row.len() != index.len() {
                return Err(ArkitError::format(
                    path,
                    format!(
                        "frame {t} has {} weights for {} names",
                        row.len(),
                        index.len()
                    ),
                ));
            }
            let mut w = [0.0f32; ARKIT_COUNT];
            for (&a, &x) in index.iter().zip(row) {
                if !x.is_finite() {
                    return Err(ArkitError::format(
                        path,
                        format!("frame {t} holds a non-finite weight"),
                    ));
                }
                w[a] = x;
            }
            weights.push(w);
        }
        let track = ArkitTrack {
            fps: file.fps,
            weights,
            head_rotation: file.head_rotation.map(|r| r.values),
        };
        track
            .check()
            .map_err(|e| ArkitError::format(path, e.to_string()))?;
        Ok(track)
    }

    /// Writes the Live Link Face CSV layout. Timecodes count frames from 00:00:00:00 at the
    /// track's rate (`HH:MM:SS:FF.mmm`, the fraction a frame's sub-frame part, here 0).
    /// Eye angles are 0: hava animates no gaze.
    pub fn write_live_link_csv(&self, path: &Path) -> Result<()> {
        self.check()?;
        let mut text = String::from("Timecode,BlendShapeCount");
        for name in ARKIT_NAMES {
            text.push(',');
            text.push_str(&pascal_case(name));
        }
        for extra in [
            "HeadYaw",
            "HeadPitch",
            "HeadRoll",
            "LeftEyeYaw",
            "LeftEyePitch",
            "LeftEyeRoll",
            "RightEyeYaw",
            "RightEyePitch",
            "RightEyeRoll",
        ] {
            text.push(',');
            text.push_str(extra);
        }
        text.push('\n');
        let frames_per_second = self.fps.round().max(1.0) as u64;
        for (t, w) in self.weights.iter().enumerate() {
            let frame = t as u64;
            let seconds = (t as f64 / self.fps).floor() as u64;
            let ff = frame - (seconds as f64 * self.fps).round() as u64;
            let ff = ff.min(frames_per_second - 1);
            text.push_str(&format!(
                "{:02}:{:02}:{:02}:{:02}.000,{}",
                seconds / 3600,
                (seconds / 60) % 60,
                seconds % 60,
                ff,
                ARKIT_COUNT + 9
            ));
            for x in w {
                text.push_str(&format!(",{x:.6}"));
            }
            let head = self.head_rotation.as_ref().map_or([0.0; 3], |r| r[t]);
            for x in head {
                text.push_str(&format!(",{x:.6}"));
            }
            text.push_str(",0,0,0,0,0,0\n");
        }
        write_atomically(path, |f| f.write_all(text.as_bytes()))
            .map_err(|e| ArkitError::io(path, e))
    }
}
