//! Seed corpora: the repository's fixtures and shipped files (written by numpy, pickle,
//! soundfile, ffmpeg, CTranslate2's format, hava's own writers), each prefixed with the
//! selector byte of the variant it drives; plus a tiny valid checkpoint and ARKit track.
//! `cargo run -p hava-fuzz -- seeds` writes them to `fuzz/corpus/<target>/`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hava_model::checkpoint::{CheckpointMeta, save};
use hava_model::{Device, ModelConfig};

use crate::input::scratch_dir;

/// The repository root (this crate is `crates/fuzz`).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// One seed: the bytes a target starts from.
pub struct Seed {
    pub target: &'static str,
    pub name: String,
    pub bytes: Vec<u8>,
}

/// A checkpoint of both stages at the PyTorch parity fixtures' tiny widths (12 vertices),
/// with those fixtures' weights, as `hava_model::checkpoint::save` writes it.
pub fn tiny_checkpoint() -> Result<Vec<u8>, String> {
    let fixtures = repo().join("crates/model/tests/fixtures/model_parity");
    let config = ModelConfig::load(&fixtures.join("tiny.toml")).map_err(|e| e.to_string())?;
    let mut tensors = BTreeMap::new();
    for file in [
        "stage1_lg-gcn.weights.safetensors",
        "psm.weights.safetensors",
    ] {
        let loaded = candle_core::safetensors::load(fixtures.join(file), &Device::Cpu)
            .map_err(|e| format!("{file}: {e}"))?;
        tensors.extend(loaded);
    }
    let meta = CheckpointMeta {
        config,
        vertex_count: 12,
        topology_hash: 0x0123_4567_89ab_cdef,
        provenance: serde_json::json!({"command": "hava-fuzz seeds"}),
    };
    let path = scratch_dir().join("tiny.safetensors");
    save(&path, &meta, &tensors).map_err(|e| e.to_string())?;
    std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))
}

fn tiny_arkit_track() -> Result<Vec<u8>, String> {
    let mut weights = vec![[0f32; hava_arkit::ARKIT_COUNT]; 3];
    let jaw = hava_arkit::arkit_index("jawOpen").ok_or("no jawOpen")?;
    weights[1][jaw] = 0.5;
    let track = hava_arkit::ArkitTrack {
        fps: 30.0,
        weights,
        head_rotation: Some(vec![[0.0, 0.1, 0.0]; 3]),
    };
    let path = scratch_dir().join("arkit.json");
    track.write_json(&path).map_err(|e| e.to_string())?;
    std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))
}

/// `hava serve`'s messages as docs/serve.md writes them, and a binary frame as the server
/// encodes it.
fn serve_messages() -> Vec<Seed> {
    let mut weights = [0f32; hava_arkit::ARKIT_COUNT];
    weights[0] = 0.25;
    let frame = hava_serve::protocol::FrameOut {
        index: 3,
        fps: 60.0,
        arkit: Some(&weights),
        pose: Some(Some([0.0, 0.1, -0.05])),
        vertices: Some(&[0.0, 0.01, 0.02]),
    };
    let messages: [(&str, u8, Vec<u8>); 6] = [
        (
            "header.json",
            0,
            br#"{"type": "start", "sample_rate": 48000, "format": "f32le", "fps": 60, "outputs": ["arkit", "pose"], "encoding": "json"}"#.to_vec(),
        ),
        (
            "header_minimal.json",
            0,
            br#"{"type":"start","sample_rate":16000,"format":"s16le","outputs":["vertices"],"encoding":"binary"}"#.to_vec(),
        ),
        ("end.json", 1, br#"{"type": "end"}"#.to_vec()),
        ("chunk.f32le", 2, [0.5f32, -0.25].iter().flat_map(|s| s.to_le_bytes()).collect()),
        ("chunk.s16le", 3, [1000i16, -2, 7].iter().flat_map(|s| s.to_le_bytes()).collect()),
        ("frame.bin", 4, frame.binary()),
    ];
    messages
        .into_iter()
        .map(|(name, selector, bytes)| Seed {
            target: "serve_messages",
            name: format!("seed-{selector}-{name}"),
            bytes: std::iter::once(selector).chain(bytes).collect(),
        })
        .collect()
}

/// Files of `dir` (relative to the repository) whose extension is one of `exts`.
fn files(dir: &str, exts: &[&str]) -> Vec<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(repo().join(dir))
        .map(|entries| {
            entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.extension()
                        .and_then(|e| e.to_str())
                        .is_some_and(|e| exts.contains(&e))
                })
                .collect()
        })
        .unwrap_or_default();
    found.sort();
    found
}

/// Every seed: (target, selector byte or none, source file).
fn sources() -> Vec<(&'static str, Option<u8>, PathBuf)> {
    let mut out = Vec::new();
    let mut add = |target: &'static str, selector: Option<u8>, paths: Vec<PathBuf>| {
        out.extend(paths.into_iter().map(|p| (target, selector, p)));
    };
    let audio = "crates/audio/tests/fixtures/audio_formats";
    for (i, ext) in ["wav", "flac", "mp3", "ogg"].iter().enumerate() {
        add("audio", Some(i as u8), files(audio, &[ext]));
    }
    let meshes = "crates/mesh/tests/fixtures/mesh_formats";
    add("mesh", Some(0), files(meshes, &["obj"]));
    add("mesh", Some(0), files("assets/face", &["obj"]));
    add("mesh", Some(1), files(meshes, &["ply"]));
    let python = "crates/io/tests/fixtures/python_files";
    let npy = files(&format!("{python}/npy"), &["npy"]);
    add("npy", None, npy.clone());
    add("npy", None, files(&format!("{python}/bad"), &["npy"]));
    add("npz", None, files(&format!("{python}/npz"), &["npz"]));
    add("npz", None, files(&format!("{python}/bad"), &["npz"]));
    let deca = "crates/augment/tests/fixtures/pose_formats/tracks/deca/FaceTalk_170731_00024_TA";
    add("npz", None, files(deca, &["npz"]));
    add("pickle", None, files(&format!("{python}/pickle"), &["pkl"]));
    add(
        "pickle",
        None,
        files(&format!("{python}/bad_pickle"), &["pkl"]),
    );
    add(
        "pickle",
        None,
        files("crates/data/tests/fixtures/datasets/vocaset", &["pkl"]),
    );
    add(
        "checkpoint",
        None,
        files("crates/model/tests/fixtures/model_parity", &["safetensors"])
            .into_iter()
            .filter(|p| p.to_string_lossy().contains("weights"))
            .collect(),
    );
    add(
        "ct2",
        None,
        files("crates/features/tests/fixtures/whisper_tiny", &["bin"]),
    );
    let tracks = "crates/augment/tests/fixtures/pose_formats/tracks";
    let rotvec = format!("{tracks}/rotvec");
    add("pose_file", Some(0), files(&rotvec, &["csv"]));
    add(
        "pose_file",
        Some(1),
        files(&format!("{tracks}/euler"), &["csv"]),
    );
    add("pose_file", Some(2), files(&rotvec, &["npy"]));
    add(
        "pose_file",
        Some(3),
        files(&format!("{tracks}/euler"), &["npy"]),
    );
    add(
        "pose_file",
        Some(4),
        files(&format!("{tracks}/openface"), &["txt"]),
    );
    // pose_import's selectors: see targets::pose_import's choices.
    add(
        "pose_import",
        Some(0),
        files(&format!("{tracks}/deca"), &["npy"]),
    );
    add("pose_import", Some(1), files(deca, &["npz"]));
    add(
        "pose_import",
        Some(2),
        files(&format!("{tracks}/openface"), &["csv"]),
    );
    add(
        "pose_import",
        Some(2),
        files("crates/augment/tests/fixtures/pose_formats/bad", &["csv"]),
    );
    add(
        "pose_import",
        Some(3),
        files(&format!("{tracks}/mediapipe"), &["npy"]),
    );
    add(
        "pose_import",
        Some(4),
        files(&format!("{tracks}/mediapipe"), &["csv"]),
    );
    add("pose_import", Some(5), files(&rotvec, &["csv"]));
    add("pose_import", Some(6), files(&rotvec, &["npy"]));
    add(
        "pose_import",
        Some(7),
        files(&format!("{tracks}/euler"), &["csv"]),
    );
    add(
        "pose_import",
        Some(8),
        files(&format!("{tracks}/euler"), &["npy"]),
    );
    add("rig", None, files("assets/face", &["toml"]));
    add("model_config", None, files("assets/models", &["toml"]));
    add(
        "model_config",
        None,
        files("crates/model/tests/fixtures/model_parity", &["toml"]),
    );
    let smallest: Vec<PathBuf> = npy
        .iter()
        .filter(|p| p.to_string_lossy().contains("float32_c"))
        .cloned()
        .collect();
    for dim in 0..4 {
        add("feature_file", Some(dim), smallest.clone());
    }
    add("regions", Some(0), files("assets/face", &["json"]));
    add(
        "regions",
        Some(1),
        files("crates/mesh/tests/fixtures/mesh_regions", &["pkl"]),
    );
    add("split", Some(0), files("assets/models", &["txt"]));
    let splits = "crates/data/tests/fixtures/datasets/faceformer_splits";
    add("split", Some(0), files(splits, &["txt"]));
    add("split", Some(1), files(splits, &["json"]));
    out
}

/// Every target's seeds.
pub fn all() -> Result<Vec<Seed>, String> {
    let mut seeds = Vec::new();
    for (target, selector, path) in sources() {
        let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let max_len = crate::find(target)
            .ok_or_else(|| format!("seed for unknown target {target}"))?
            .max_len;
        let mut input: Vec<u8> = selector.into_iter().collect();
        input.extend_from_slice(&bytes);
        if input.len() > max_len {
            continue;
        }
        let file = path.file_name().unwrap_or_default().to_string_lossy();
        let name = match selector {
            Some(s) => format!("seed-{s}-{file}"),
            None => format!("seed-{file}"),
        };
        seeds.push(Seed {
            target,
            name,
            bytes: input,
        });
    }
    seeds.push(Seed {
        target: "checkpoint",
        name: "seed-tiny.safetensors".into(),
        bytes: tiny_checkpoint()?,
    });
    seeds.push(Seed {
        target: "arkit_json",
        name: "seed-tiny.json".into(),
        bytes: tiny_arkit_track()?,
    });
    seeds.extend(serve_messages());
    seeds.extend(video_frames()?);
    seeds.extend(video_probes());
    Ok(seeds)
}

/// The default face rendered as the tracker sees a video frame (two sizes, both modes), so
/// the fuzzer starts from frames where a face is found and the landmark model runs.
fn video_frames() -> Result<Vec<Seed>, String> {
    use hava_render::{CameraOptions, RenderOptions, Renderer};
    let face = hava_mesh::Mesh::load(repo().join("assets/face/canonical_face.obj"))
        .map_err(|e| e.to_string())?;
    let mut seeds = Vec::new();
    for (width, height) in [(96u32, 96u32), (160, 120)] {
        let options = RenderOptions {
            width,
            height,
            camera: CameraOptions {
                fov_y_deg: 63.0,
                margin: 0.3,
                ..CameraOptions::default()
            },
            ..RenderOptions::default()
        };
        let image = Renderer::new(&face, options)
            .and_then(|r| r.render(&face.vertices))
            .map_err(|e| e.to_string())?;
        let side = |n: u32| u8::try_from(n - 16).map_err(|_| format!("side {n} too large"));
        for mode in [0u8, 1] {
            let mut bytes = vec![mode, side(width)?, side(height)?];
            bytes.extend(
                image
                    .as_bytes()
                    .chunks_exact(4)
                    .flat_map(|p| [p[0], p[1], p[2]]),
            );
            seeds.push(Seed {
                target: "video_frames",
                name: format!("seed-{mode}-face-{width}x{height}.rgb"),
                bytes,
            });
        }
    }
    Ok(seeds)
}

/// ffprobe's answers (to `hava_track::video::PROBE_ARGS`, as `probe` asks) for short clips
/// ffmpeg makes from its test sources: a video with sound, one without, a still image,
/// sound alone. Nothing when ffmpeg or ffprobe is missing (said).
fn video_probes() -> Vec<Seed> {
    let clips: [(&str, &[&str]); 4] = [
        (
            "av.mp4",
            &[
                "-f",
                "lavfi",
                "-i",
                "testsrc=size=64x48:rate=25",
                "-f",
                "lavfi",
                "-i",
                "sine=frequency=440",
                "-t",
                "0.4",
                "-pix_fmt",
                "yuv420p",
                "-shortest",
            ],
        ),
        (
            "video.mkv",
            &[
                "-f",
                "lavfi",
                "-i",
                "testsrc=size=32x32:rate=30000/1001",
                "-t",
                "0.2",
            ],
        ),
        (
            "still.png",
            &[
                "-f",
                "lavfi",
                "-i",
                "testsrc=size=16x16:rate=1",
                "-frames:v",
                "1",
            ],
        ),
        (
            "tone.wav",
            &["-f", "lavfi", "-i", "sine=frequency=440:duration=0.1"],
        ),
    ];
    let mut seeds = Vec::new();
    for (name, args) in clips {
        let clip = scratch_dir().join(name);
        let made = std::process::Command::new("ffmpeg")
            .args(["-v", "error", "-y", "-nostdin"])
            .args(args)
            .arg(&clip)
            .status()
            .is_ok_and(|s| s.success());
        let answer = made
            .then(|| {
                std::process::Command::new("ffprobe")
                    .args(hava_track::video::PROBE_ARGS)
                    .arg(&clip)
                    .output()
                    .ok()
                    .filter(|o| o.status.success())
            })
            .flatten();
        match answer {
            // The scratch folder's name holds this process's id: keep the seed the same
            // from run to run.
            Some(out) => seeds.push(Seed {
                target: "video_probe",
                name: format!("seed-{name}.json"),
                bytes: String::from_utf8_lossy(&out.stdout)
                    .replace(&*scratch_dir().to_string_lossy(), "clips")
                    .into_bytes(),
            }),
            None => eprintln!(
                "seeds: video_probe: SKIPPED {name}: ffmpeg/ffprobe could not make or read it"
            ),
        }
    }
    seeds
}
