//! The targets: each takes the fuzzer's bytes to one of hava's readers, the way a user's file
//! reaches it (most by path, so the extension picks the parser as it does for users), and
//! checks what comes back (see [`crate::properties`]).

use std::path::Path;
use std::sync::OnceLock;

use arbitrary::Unstructured;
use hava_augment::{ImportOptions, PoseFormat};
use hava_io::{NpyArray, NpyMmap, NpzReader};
use hava_mesh::Mesh;
use hava_model::{Checkpoint, Device, Expected, ModelConfig};
use hava_pose::EulerConvention;

use crate::DEFAULT_TIMEOUT_S;
use crate::input::{as_file, selector};
use crate::memory::MemoryBound;
use crate::properties::{all_finite, checked, clean_error, one_line_error};
use crate::{Target, structured};

/// Parsers that keep what they read: a few copies of the input at most, plus the error text.
const PARSED: MemoryBound = MemoryBound::new(16, 4);

pub(crate) const ALL: &[Target] = &[
    Target {
        name: "audio",
        about: "wav/flac/mp3/ogg through hava_audio::load_mono (decode, downmix, resample to 16 kHz)",
        fuzz: audio,
        // Compressed codecs expand: an Ogg Vorbis packet of silence a few bytes long
        // decodes to 2,048 samples (8 KB as f32), so audio's bound is a ratio, not a copy.
        memory: MemoryBound::new(4096, 16),
        max_len: 256 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "wav_structured",
        about: "RIFF/WAVE files built from fields (format tag, channels, rate, bits, chunk sizes that lie)",
        fuzz: wav_structured,
        memory: MemoryBound::new(64, 16),
        max_len: 64 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "mesh",
        about: "OBJ and PLY (ascii, binary both endians) through Mesh::load, then the neighbour graph",
        fuzz: mesh,
        memory: MemoryBound::new(64, 4),
        max_len: 256 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "ply_structured",
        about: "PLY files built from a header's elements and typed properties and a body in its encoding",
        fuzz: ply_structured,
        memory: MemoryBound::new(64, 4),
        max_len: 64 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "npy",
        about: "npy through NpyArray::from_bytes and the memory-mapped NpyMmap, which must agree",
        fuzz: npy,
        memory: PARSED,
        max_len: 256 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "npy_structured",
        about: "npy files built from a header dict's parts (descr, fortran_order, shape, padding, version)",
        fuzz: npy_structured,
        memory: PARSED,
        max_len: 64 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "npz",
        about: "npz (zip, stored or deflated) through NpzReader, every member read",
        fuzz: npz,
        // Deflate's largest expansion is 1032:1.
        memory: MemoryBound::new(2100, 4),
        max_len: 256 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "pickle",
        about: "Python pickles (protocols 0-5) through hava_io::pickle::from_bytes",
        fuzz: pickle,
        memory: MemoryBound::new(256, 4),
        max_len: 256 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "pickle_structured",
        about: "pickles built from opcodes with typed arguments",
        fuzz: pickle_structured,
        memory: MemoryBound::new(256, 4),
        max_len: 64 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "checkpoint",
        about: "safetensors checkpoints: hava's metadata and config checks, then both engines built and run",
        fuzz: checkpoint,
        memory: MemoryBound::new(64, 32),
        max_len: 256 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "checkpoint_structured",
        about: "a valid tiny checkpoint edited: metadata values, config numbers, tensor dtypes, shapes, offsets",
        fuzz: checkpoint_structured,
        memory: MemoryBound::new(64, 32),
        max_len: 4 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "ct2",
        about: "CTranslate2 model.bin through Ct2Model::parse, every tensor looked up",
        fuzz: ct2,
        memory: PARSED,
        max_len: 256 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "pose_file",
        about: "hava animate --pose files: CSV/text and npy, rotation vectors or Euler degrees",
        fuzz: pose_file,
        memory: MemoryBound::new(64, 4),
        max_len: 128 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "pose_import",
        about: "hava augment-pose importers: DECA npy/npz, OpenFace CSV, MediaPipe matrices, plain tracks",
        fuzz: pose_import,
        memory: MemoryBound::new(128, 4),
        max_len: 128 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "rig",
        about: "rig TOML through Rig::load, resolved on the default face",
        fuzz: rig,
        memory: MemoryBound::new(64, 8),
        max_len: 64 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "model_config",
        about: "model config TOML through ModelConfig::load (parse and validate)",
        fuzz: model_config,
        memory: MemoryBound::new(64, 4),
        max_len: 32 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "arkit_json",
        about: "ARKit weight tracks (JSON) through ArkitTrack::read_json",
        fuzz: arkit_json,
        memory: MemoryBound::new(64, 4),
        max_len: 128 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "feature_file",
        about: "precomputed speech features (npy) through read_feature_file",
        fuzz: feature_file,
        memory: PARSED,
        max_len: 128 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "regions",
        about: "vertex region files (regions.json, FLAME_masks-style pickles) for the default face",
        fuzz: regions,
        memory: MemoryBound::new(256, 4),
        max_len: 64 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "split",
        about: "dataset split files (text patterns and JSON)",
        fuzz: split,
        memory: MemoryBound::new(64, 4),
        max_len: 32 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "serve_messages",
        about: "hava serve's WebSocket messages: the session header, the end message, PCM chunks, binary frames",
        fuzz: serve_messages,
        memory: MemoryBound::new(64, 16),
        max_len: 64 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "video_probe",
        about: "ffprobe's JSON answer for a video (sizes, rates, frame counts from the file's headers) through hava_track::video::parse_probe",
        fuzz: video_probe,
        memory: MemoryBound::new(64, 4),
        max_len: 64 << 10,
        timeout_s: DEFAULT_TIMEOUT_S,
    },
    Target {
        name: "video_frames",
        about: "decoded RGB frames of any size and content through the face tracker (detector, landmarks, blendshapes, head pose), video and image mode",
        fuzz: video_frames,
        // The models are loaded once (the first input pays for them) and each frame's
        // tensors are a few MiB whatever the pixels.
        memory: MemoryBound::new(16, 160),
        max_len: VIDEO_FRAME_MAX_BYTES,
        // Three networks on two frames under AddressSanitizer: 1.5-3.5 s an input on
        // this 2-core machine, over 10 s for some when the host is loaded.
        timeout_s: 60,
    },
];

fn audio(data: &[u8]) {
    let Some((ext, bytes)) = selector(data, &["wav", "flac", "mp3", "ogg"]) else {
        return;
    };
    decode_audio(&format!("input.{ext}"), bytes);
}

fn wav_structured(data: &[u8]) {
    let Ok(bytes) = structured::wav(&mut Unstructured::new(data)) else {
        return;
    };
    decode_audio("input.wav", &bytes);
}

fn decode_audio(name: &str, bytes: &[u8]) {
    let path = as_file(name, bytes);
    checked(hava_audio::load_mono(&path, Some(16_000)), &path, |a| {
        assert_eq!(a.sample_rate, 16_000, "resampled to another rate");
        assert_eq!(a.channels, 1, "not downmixed");
        all_finite("decoded samples", &a.samples);
    });
}

fn mesh(data: &[u8]) {
    let Some((ext, bytes)) = selector(data, &["obj", "ply"]) else {
        return;
    };
    load_mesh(&format!("input.{ext}"), bytes);
}

fn ply_structured(data: &[u8]) {
    let Ok(bytes) = structured::ply(&mut Unstructured::new(data)) else {
        return;
    };
    load_mesh("input.ply", &bytes);
}

fn load_mesh(name: &str, bytes: &[u8]) {
    let path = as_file(name, bytes);
    checked(Mesh::load(&path), &path, |mesh| {
        let n = mesh.vertices.len();
        all_finite("vertices", mesh.vertices.iter().flatten());
        if let Some(f) = mesh.faces.iter().flatten().find(|&&i| i as usize >= n) {
            panic!("face index {f} of {n} vertices loaded without an error");
        }
        checked(hava_mesh::Csr::from_faces(n, &mesh.faces), &path, |_| ());
    });
}

fn npy(data: &[u8]) {
    read_npy("input.npy", data);
}

fn npy_structured(data: &[u8]) {
    let Ok(bytes) = structured::npy(&mut Unstructured::new(data)) else {
        return;
    };
    read_npy("input.npy", &bytes);
}

/// Both npy readers: they must accept the same files, with the same shape and values.
fn read_npy(name: &str, bytes: &[u8]) {
    let origin = Path::new(name);
    let whole = NpyArray::from_bytes(bytes, origin);
    if let Err(e) = &whole {
        clean_error(e, origin);
    }
    let path = as_file(name, bytes);
    let mapped = NpyMmap::open(&path);
    if let Err(e) = &mapped {
        clean_error(e, &path);
    }
    match (&whole, &mapped) {
        (Ok(array), Ok(map)) => {
            assert_eq!(
                array.shape(),
                map.shape(),
                "the two readers disagree on the shape"
            );
            assert_eq!(
                array.shape().iter().product::<usize>(),
                array.len(),
                "shape and element count disagree"
            );
            let values = array.clone().into_c_order().to_f32_vec();
            let rows = map.len().min(64);
            let mut out = vec![0f32; map.row_len() * rows];
            let read = map.read_rows_f32(0..rows, &mut out);
            if let (Ok(values), Ok(())) = (&values, &read) {
                let same = values[..out.len()]
                    .iter()
                    .zip(&out)
                    .all(|(a, b)| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()));
                assert!(same, "the two readers disagree on the values");
            }
        }
        (Ok(_), Err(e)) => panic!("NpyArray reads it, NpyMmap refuses: {e}"),
        (Err(e), Ok(_)) => panic!("NpyMmap reads it, NpyArray refuses: {e}"),
        (Err(_), Err(_)) => {}
    }
}

fn npz(data: &[u8]) {
    let path = as_file("input.npz", data);
    checked(NpzReader::open(&path), &path, |mut reader| {
        checked(reader.read_all(), &path, |_| ());
    });
}

fn pickle(data: &[u8]) {
    let origin = Path::new("input.pkl");
    checked(hava_io::pickle::from_bytes(data, origin), origin, |_| ());
}

fn pickle_structured(data: &[u8]) {
    let Ok(bytes) = structured::pickle(&mut Unstructured::new(data)) else {
        return;
    };
    pickle(&bytes);
}

fn checkpoint(data: &[u8]) {
    load_checkpoint(data);
}

fn checkpoint_structured(data: &[u8]) {
    let Ok(bytes) = structured::checkpoint(&mut Unstructured::new(data), tiny_checkpoint()) else {
        return;
    };
    load_checkpoint(&bytes);
}

/// Largest model the checkpoint targets build and run: one frame must stay cheap.
const MAX_ENGINE_VERTICES: usize = 2048;
const MAX_ENGINE_FEATURES: usize = 1 << 16;

fn load_checkpoint(bytes: &[u8]) {
    let origin = Path::new("model.safetensors");
    let loaded = Checkpoint::from_bytes(origin, bytes, &Expected::default(), &Device::Cpu);
    checked(loaded, origin, |ck| {
        let n = ck.meta.vertex_count;
        if (1..=MAX_ENGINE_VERTICES).contains(&n) {
            let (offsets, indices) = ring_graph(n);
            let engine = hava_engine::Stage1Engine::from_checkpoint(&ck, &offsets, &indices);
            checked(engine, origin, |engine| {
                let len = engine.feature_len();
                if len <= MAX_ENGINE_FEATURES {
                    let mut ws = hava_engine::Workspace::new(1);
                    let out = engine.forward(&mut ws, &vec![0.0; len], None);
                    checked(out, origin, |o| {
                        assert_eq!(o.len(), n * 3, "one frame of offsets");
                    });
                }
            });
        }
        if ck.has_psm() {
            checked(
                hava_engine::PsmEngine::from_checkpoint(&ck),
                origin,
                |psm| {
                    let out = psm.forward(&vec![0.0; psm.mels() * 4]);
                    checked(out, origin, |o| {
                        assert_eq!(o.len(), 4 * 3, "four rotations")
                    });
                },
            );
        }
    });
}

/// Each vertex joined to the next, around a ring (CSR offsets and indices).
fn ring_graph(n: usize) -> (Vec<u32>, Vec<u32>) {
    let mut offsets = vec![0u32];
    let mut indices = Vec::new();
    for i in 0..n {
        if n > 1 {
            indices.push(((i + n - 1) % n) as u32);
            if n > 2 {
                indices.push(((i + 1) % n) as u32);
            }
        }
        offsets.push(indices.len() as u32);
    }
    (offsets, indices)
}

/// A small valid checkpoint for the structured target to edit (see [`crate::seeds`]).
fn tiny_checkpoint() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| crate::seeds::tiny_checkpoint().expect("the tiny checkpoint builds"))
}

fn ct2(data: &[u8]) {
    let origin = Path::new("model.bin");
    checked(
        hava_features::ct2::Ct2Model::parse(data.to_vec(), origin),
        origin,
        |model| {
            let names: Vec<String> = model.names().map(str::to_owned).collect();
            for name in names {
                let (tensor, bytes) = model
                    .get(&name)
                    .unwrap_or_else(|| panic!("{name} is listed but cannot be looked up"));
                let count: usize = tensor.shape.iter().product();
                assert_eq!(
                    bytes.len(),
                    count * tensor.dtype.size(),
                    "{name}: data length and shape disagree"
                );
            }
        },
    );
}

fn pose_file(data: &[u8]) {
    let choices: [(&str, Option<&str>); 5] = [
        ("csv", None),
        ("csv", Some("xyz")),
        ("npy", None),
        ("npy", Some("ZYX")),
        ("txt", None),
    ];
    let Some(((ext, euler), bytes)) = selector(data, &choices) else {
        return;
    };
    let path = as_file(&format!("pose.{ext}"), bytes);
    checked(
        hava_animate::posefile::read_pose_file(&path, 30.0, euler),
        &path,
        |track| all_finite("rotations", track.rotvecs().iter().flatten()),
    );
}

fn pose_import(data: &[u8]) {
    let choices = [
        (PoseFormat::Deca, "npy"),
        (PoseFormat::Deca, "npz"),
        (PoseFormat::OpenFace, "csv"),
        (PoseFormat::MediaPipe, "npy"),
        (PoseFormat::MediaPipe, "csv"),
        (PoseFormat::AxisAngle, "csv"),
        (PoseFormat::AxisAngle, "npy"),
        (PoseFormat::EulerDegrees, "csv"),
        (PoseFormat::EulerDegrees, "npy"),
    ];
    let Some(((format, ext), bytes)) = selector(data, &choices) else {
        return;
    };
    let path = as_file(&format!("track.{ext}"), bytes);
    let mut options = ImportOptions::new(format);
    // OpenFace's rate is estimated from its own columns; the others need it given.
    options.fps = (format != PoseFormat::OpenFace).then_some(30.0);
    options.euler = Some(EulerConvention::parse("xyz").expect("xyz is a convention"));
    checked(hava_augment::read_track(&path, &options), &path, |t| {
        all_finite("rotations", t.track.rotvecs().iter().flatten());
    });
}

fn rig(data: &[u8]) {
    let path = as_file("rig.toml", data);
    checked(hava_rig::Rig::load(&path), &path, |rig| {
        let template = &default_face().vertices;
        checked(rig.resolve_with_regions(template, None), &path, |_| ());
    });
}

fn default_face() -> &'static Mesh {
    static FACE: OnceLock<Mesh> = OnceLock::new();
    FACE.get_or_init(|| hava_eval::regions::default_face_mesh().expect("the default face loads"))
}

fn model_config(data: &[u8]) {
    let path = as_file("model.toml", data);
    checked(ModelConfig::load(&path), &path, |cfg| {
        // What a loaded config promises its users: a conv stack that leaves frames.
        let _ = cfg.alm_conv_out_len();
    });
}

fn arkit_json(data: &[u8]) {
    let path = as_file("arkit.json", data);
    checked(hava_arkit::ArkitTrack::read_json(&path), &path, |track| {
        all_finite("weights", track.weights.iter().flatten());
        assert!(
            track.fps.is_finite() && track.fps > 0.0,
            "fps {}",
            track.fps
        );
    });
}

fn feature_file(data: &[u8]) {
    let Some((dim, bytes)) = selector(data, &[1usize, 4, 384, 512]) else {
        return;
    };
    let path = as_file("features.npy", bytes);
    checked(
        hava_features::backends::read_feature_file(&path, dim),
        &path,
        |m| all_finite("features", m.as_slice()),
    );
}

fn regions(data: &[u8]) {
    let Some((ext, bytes)) = selector(data, &["json", "pkl"]) else {
        return;
    };
    let path = as_file(&format!("regions.{ext}"), bytes);
    checked(
        hava_eval::regions::read_regions_file(&path, default_face().vertices.len()),
        &path,
        |_| (),
    );
}

fn split(data: &[u8]) {
    let Some((json, bytes)) = selector(data, &[false, true]) else {
        return;
    };
    let Ok(text) = std::str::from_utf8(bytes) else {
        return;
    };
    let origin = Path::new(if json { "split.json" } else { "split.txt" });
    let parsed = if json {
        hava_data::SplitSpec::parse_json(text, origin)
    } else {
        hava_data::SplitSpec::parse_text(text, origin)
    };
    checked(parsed, origin, |_| ());
}

/// A message as `hava serve` receives it (header, end, audio chunk) or as its clients
/// decode it (binary frame): a typed one-line error or a value that is usable.
fn serve_messages(data: &[u8]) {
    use hava_serve::protocol::{self, SampleFormat};
    let Some((kind, bytes)) = selector(data, &[0u8, 1, 2, 3, 4]) else {
        return;
    };
    match kind {
        0 | 1 => {
            let Ok(text) = std::str::from_utf8(bytes) else {
                return;
            };
            if kind == 0 {
                match protocol::parse_header(text) {
                    Ok(header) => {
                        assert!((8000..=96_000).contains(&header.sample_rate));
                        assert!(header.fps.is_none_or(|f| f.is_finite() && f > 0.0));
                        assert!(header.arkit || header.pose || header.vertices);
                    }
                    Err(e) => one_line_error(&e),
                }
            } else if let Err(e) = protocol::parse_end(text) {
                one_line_error(&e);
            }
        }
        2 | 3 => {
            let format = if kind == 2 {
                SampleFormat::F32le
            } else {
                SampleFormat::S16le
            };
            match protocol::check_chunk(bytes.len(), format) {
                Ok(samples) => {
                    let mut out = Vec::new();
                    protocol::decode_samples(bytes, format, &mut out);
                    assert_eq!(out.len(), samples);
                }
                Err(e) => one_line_error(&e),
            }
        }
        _ => {
            if let Some(frame) = protocol::decode_binary_frame(bytes) {
                assert!(frame.arkit.len() + frame.pose.len() + frame.vertices.len() <= bytes.len());
            }
        }
    }
}

fn video_probe(data: &[u8]) {
    let path = Path::new("input.mp4");
    checked(hava_track::video::parse_probe(path, data), path, |info| {
        use hava_track::video::{MAX_PIXELS, MAX_SIDE};
        let (width, height) = (u64::from(info.width), u64::from(info.height));
        assert!(
            (1..=MAX_SIDE).contains(&width)
                && (1..=MAX_SIDE).contains(&height)
                && width * height <= MAX_PIXELS,
            "frame size {width}x{height}"
        );
        assert!(
            info.fps.is_finite() && info.fps > 0.0 && info.fps < 1000.0,
            "fps {}",
            info.fps
        );
    });
}

/// Frames for `video_frames`: a selector byte (image or video mode), a width and a height
/// byte (16..=271 pixels each), then the pixels (RGB24, the input repeated to fill a frame).
pub const VIDEO_FRAME_MAX_BYTES: usize = 3 + 271 * 271 * 3;

/// The side a size byte of `video_frames` stands for.
pub fn video_frame_side(byte: u8) -> u32 {
    16 + u32::from(byte)
}

/// `video_frames`' input as the tracker's frame and whether it tracks (video mode); `None`
/// for an input too short to hold a pixel.
pub fn video_frame(data: &[u8]) -> Option<(hava_track::RgbFrame, bool)> {
    let (tracking, rest) = selector(data, &[false, true])?;
    let [w, h, pixels @ ..] = rest else {
        return None;
    };
    if pixels.is_empty() {
        return None;
    }
    let (width, height) = (video_frame_side(*w), video_frame_side(*h));
    let size = width as usize * height as usize * 3;
    let rgb: Vec<u8> = pixels.iter().copied().cycle().take(size).collect();
    let frame = hava_track::RgbFrame::new(width, height, rgb).expect("a frame of its own size");
    Some((frame, tracking))
}

/// The face models `video_frames` runs (loaded once).
pub fn face_models() -> &'static hava_track::FaceModels {
    static MODELS: OnceLock<hava_track::FaceModels> = OnceLock::new();
    MODELS.get_or_init(|| {
        hava_track::FaceModels::load(&crate::seeds::repo().join("assets/mediapipe"))
            .expect("the MediaPipe models in assets/mediapipe load")
    })
}

fn video_frames(data: &[u8]) {
    let Some((frame, tracking)) = video_frame(data) else {
        return;
    };
    let options = hava_track::TrackerOptions {
        tracking,
        ..hava_track::TrackerOptions::default()
    };
    let mut tracker = hava_track::Tracker::new(face_models(), options);
    // Twice: the second frame follows the first's face (video mode's crop from landmarks).
    for time_us in [0, 33_333] {
        match tracker.process(&frame, time_us) {
            Ok(Some(face)) => {
                assert_eq!(face.landmarks.len(), 478, "landmark count");
                all_finite("landmarks", face.landmarks.iter().flatten());
                assert_eq!(face.blendshapes.len(), 52, "blendshape count");
                all_finite("blendshape scores", &face.blendshapes);
                all_finite("head pose", face.pose.transform.iter().flatten());
                assert!(
                    (0.0..=1.0).contains(&face.presence),
                    "presence {}",
                    face.presence
                );
            }
            Ok(None) => {}
            // The tracker reads no file: its errors name none.
            Err(e) => one_line_error(&e.to_string()),
        }
    }
}
