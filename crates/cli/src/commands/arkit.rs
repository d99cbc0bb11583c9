//! `hava arkit INPUT...`: ARKit-52 weights from face motion on the default face's topology:
//! a `hava track` folder (the tracked person's metric landmarks, head pose removed) or a
//! `[T, 468, 3]` npy of vertices in metres (`face_motion.npy` of `hava animate`). Where the
//! folder holds MediaPipe's own blendshape scores (`blendshapes.npy`), the two are compared
//! shape by shape.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use hava::arkit::{ArkitSolver, ArkitTrack, SolverOptions, arkit_index};
use hava::eval::blendshapes::{ShapeAgreement, agreement, markdown_table};
use hava::io::NpyArray;
use hava::mesh::{BlendshapeHead, Mesh};

/// The shapes a talking mouth moves, compared with MediaPipe's scores.
const COMPARED: [&str; 12] = [
    "jawOpen",
    "mouthClose",
    "mouthFunnel",
    "mouthPucker",
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthStretchLeft",
    "mouthStretchRight",
    "mouthPressLeft",
    "mouthRollLower",
    "mouthLowerDownLeft",
    "mouthUpperUpLeft",
];

#[derive(Args)]
pub struct ArkitArgs {
    /// `hava track` output folders, or [T, 468, 3] npy files of vertices in metres.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output folder (one subfolder per input, plus agreement.md/json when compared).
    #[arg(long, default_value = "arkit")]
    pub out: PathBuf,
    /// Frame rate of npy inputs (track folders carry theirs).
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    /// Rest face of npy inputs (default: the default face); track folders use the
    /// person's per-vertex median over the clip.
    #[arg(long)]
    pub template: Option<PathBuf>,
    /// Ridge on the weights (mm^2 per unit weight^2). Larger: sparser, more canonical
    /// shapes (closer to MediaPipe's scores on real video), looser fit (README "ARKit out").
    #[arg(long, default_value_t = SolverOptions::default().l2)]
    pub l2: f64,
    /// Pull toward the previous frame's weights (mm^2 per unit weight^2).
    #[arg(long, default_value_t = SolverOptions::default().temporal)]
    pub temporal: f64,
    /// How much more the lip contours and the chin count in each frame's fit than the rest
    /// of the face.
    #[arg(long, default_value_t = SolverOptions::default().lip_weight)]
    pub lip_weight: f64,
}

struct Motion {
    name: String,
    fps: f64,
    frames: Vec<Vec<[f32; 3]>>,
    template: Vec<[f32; 3]>,
    /// MediaPipe's scores per frame, when the input has them.
    scores: Option<Scores>,
}

/// MediaPipe's blendshape scores: a row per frame, in the order of `names` (as the track
/// folder's `track.json` lists them).
struct Scores {
    names: Vec<String>,
    rows: Vec<Vec<f32>>,
}

fn read_frames(path: &Path, scale: f32) -> Result<Vec<Vec<[f32; 3]>>> {
    let array = NpyArray::read(path)?;
    let shape = array.shape().to_vec();
    if shape.len() != 3 || shape[2] != 3 || shape[0] == 0 {
        bail!(
            "{}: expected a [frames, vertices, 3] array, got {shape:?}",
            path.display()
        );
    }
    let values = array.to_f32_vec()?;
    Ok(values
        .chunks_exact(shape[1] * 3)
        .map(|f| {
            f.chunks_exact(3)
                .map(|p| [p[0] * scale, p[1] * scale, p[2] * scale])
                .collect()
        })
        .collect())
}

fn median_frame(frames: &[Vec<[f32; 3]>]) -> Vec<[f32; 3]> {
    let n = frames[0].len();
    (0..n)
        .map(|v| {
            std::array::from_fn(|k| {
                let mut xs: Vec<f32> = frames.iter().map(|f| f[v][k]).collect();
                xs.sort_by(f32::total_cmp);
                xs[xs.len() / 2]
            })
        })
        .collect()
}

fn load(input: &Path, args: &ArkitArgs) -> Result<Motion> {
    let name = input
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .with_context(|| format!("{}: no file name", input.display()))?;
    if input.is_dir() {
        // hava-track's metric landmarks are centimetres.
        let frames = read_frames(&input.join("metric_landmarks.npy"), 0.01)?;
        let json_path = input.join("track.json");
        let text = std::fs::read_to_string(&json_path)
            .with_context(|| format!("{}: cannot read", json_path.display()))?;
        let meta: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: not JSON", json_path.display()))?;
        let fps = meta["fps"]
            .as_f64()
            .with_context(|| format!("{}: no fps", json_path.display()))?;
        let scores_path = input.join("blendshapes.npy");
        let scores = if scores_path.is_file() {
            let array = NpyArray::read(&scores_path)?;
            let names: Vec<String> = meta["blendshape_names"]
                .as_array()
                .and_then(|names| {
                    names
                        .iter()
                        .map(|n| n.as_str().map(str::to_string))
                        .collect::<Option<Vec<String>>>()
                })
                .filter(|names| !names.is_empty())
                .with_context(|| format!("{}: no blendshape_names", json_path.display()))?;
            if array.shape() != [frames.len(), names.len()] {
                bail!(
                    "{}: shape {:?}, expected [{}, {}]",
                    scores_path.display(),
                    array.shape(),
                    frames.len(),
                    names.len()
                );
            }
            let values = array.to_f32_vec()?;
            let rows = values
                .chunks_exact(names.len())
                .map(<[f32]>::to_vec)
                .collect();
            Some(Scores { names, rows })
        } else {
            None
        };
        let template = median_frame(&frames);
        Ok(Motion {
            name,
            fps,
            frames,
            template,
            scores,
        })
    } else {
        let frames = read_frames(input, 1.0)?;
        let template_path = match &args.template {
            Some(p) => p.clone(),
            None => hava::animate::template::default_template_path()?,
        };
        let template = Mesh::load(&template_path)?.vertices;
        Ok(Motion {
            name,
            fps: args.fps,
            frames,
            template,
            scores: None,
        })
    }
}

pub fn run(args: &ArkitArgs) -> Result<()> {
    for (name, value) in [
        ("--l2", args.l2),
        ("--temporal", args.temporal),
        ("--lip-weight", args.lip_weight),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            bail!("{name} {value}: must be a finite number >= 0");
        }
    }
    let head = BlendshapeHead::load(&hava::animate::template::default_head_path()?)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the output folder", args.out.display()))?;
    let mut pooled: Vec<(Vec<f64>, Vec<f64>)> = vec![(Vec::new(), Vec::new()); COMPARED.len()];
    for input in &args.inputs {
        let motion = load(input, args)?;
        let options = SolverOptions {
            l2: args.l2,
            temporal: args.temporal,
            lip_weight: args.lip_weight,
            ..SolverOptions::default()
        };
        let solver = ArkitSolver::fit(&head, &motion.template, options)
            .with_context(|| format!("{}: cannot fit the ARKit solver", input.display()))?;
        let weights = solver
            .solve(&motion.frames)
            .with_context(|| format!("{}: cannot solve", input.display()))?;
        let dir = args.out.join(&motion.name);
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        let track = ArkitTrack {
            fps: motion.fps,
            weights,
            head_rotation: None,
        };
        track.write_json(&dir.join("arkit.json"))?;
        track.write_live_link_csv(&dir.join("arkit.csv"))?;
        println!(
            "{}: {} frames -> {} (rest fit {:.2} mm rms)",
            input.display(),
            track.weights.len(),
            dir.display(),
            solver.rest_rms_mm()
        );
        if let Some(scores) = &motion.scores {
            for (k, name) in COMPARED.iter().enumerate() {
                let a = arkit_index(name).expect("compared shapes are ARKit names");
                let Some(m) = scores.names.iter().position(|n| n == name) else {
                    continue;
                };
                for (w, row) in track.weights.iter().zip(&scores.rows) {
                    pooled[k].0.push(f64::from(w[a]));
                    pooled[k].1.push(f64::from(row[m]));
                }
            }
        }
    }
    if pooled[0].0.is_empty() {
        return Ok(());
    }
    let rows: Vec<ShapeAgreement> = COMPARED
        .iter()
        .zip(&pooled)
        .map(|(name, (ours, theirs))| agreement(name, ours, theirs))
        .collect();
    let table = markdown_table(&rows);
    println!("hava's ARKit weights against MediaPipe's blendshape scores (pooled):\n{table}");
    let md = args.out.join("agreement.md");
    std::fs::write(&md, &table).with_context(|| format!("{}: cannot write", md.display()))?;
    let json = args.out.join("agreement.json");
    let text = serde_json::to_string_pretty(&rows)?;
    std::fs::write(&json, text).with_context(|| format!("{}: cannot write", json.display()))?;
    Ok(())
}
