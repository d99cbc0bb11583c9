//! Writing a synthetic corpus in the FaceFormer layout:
//!
//! ```text
//! OUT/wav/<subj>_sentenceNN.wav            16-bit mono, espeak-ng's rate (22050 Hz)
//! OUT/vertices_npy/<subj>_sentenceNN.npy   float32 (T, N*3) at `fps` (60), face motion only
//! OUT/poses_npy/<subj>_sentenceNN.npy      float32 (T, 3) axis-angle (radians) vs frame 0
//! OUT/phonemes/<subj>_sentenceNN.json      phoneme timings and classes (debugging)
//! OUT/templates.pkl                        dict subject -> float32 (N, 3) rest template
//! OUT/synth.json                           options, seed, voices, sentences, counts
//! ```
//!
//! A subject is a (voice, identity) pair: its own espeak-ng voice and prosody settings and
//! its own template (the base under a smooth seeded deformation, [`crate::identity`]).
//! Vertices hold no head rotation unless [`SynthOptions::apply_pose`] is set, as in VOCASET,
//! where the paper's pose stage learns the head track separately (`poses_npy`).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use hava_io::atomic::{Durability, write_atomically_with};
use hava_mesh::Mesh;
use hava_pose::{HeightFalloff, PoseRig, PoseTrack};
use serde::{Deserialize, Serialize};

use crate::corpus;
use crate::error::{Result, SynthError};
use crate::espeak::{self, Utterance, Voice};
use crate::ict::{IctFaces, Style, arkit_weights};
use crate::identity::identity_template;
use crate::motion::{Deformer, FaceControls};
use crate::prosody;
use crate::rig::{ResolvedRig, Rig};
use crate::viseme::{self, PhonemeClass, Segment, Viseme};
use hava_arkit::ARKIT_COUNT;
use hava_progress::Progress;
use hava_rng::SplitMix64;

/// The voices used when none are given: several English accents and variants, and French,
/// German, Spanish and Japanese.
pub const DEFAULT_VOICES: [&str; 10] = [
    "en-us",
    "en-us+f3",
    "en-gb+m3",
    "en-gb-x-rp+f2",
    "en-us+m7",
    "en-gb-scotland+f4",
    "fr-fr+m1",
    "de+f2",
    "es+m2",
    "ja+f1",
];

/// What to generate.
#[derive(Debug, Clone, Serialize)]
pub struct SynthOptions {
    /// Base template mesh (OBJ or PLY).
    pub template: PathBuf,
    /// Rig TOML for the template's topology.
    pub rig: PathBuf,
    /// Regions file overriding the rig's `regions_file`.
    pub regions: Option<PathBuf>,
    pub out_dir: PathBuf,
    /// espeak-ng voice names (`en-us`, `fr-fr+m3`); empty: [`DEFAULT_VOICES`].
    pub voices: Vec<String>,
    /// Subjects (identities) per voice.
    pub subjects_per_voice: usize,
    /// Sentences per subject.
    pub sentences: usize,
    pub seed: u64,
    /// Mesh frame rate.
    pub fps: f64,
    /// Typical displacement of each subject's template from the base, in mm.
    pub identity_mm: f64,
    /// Bake the head pose into `vertices_npy` too (default: face motion only).
    pub apply_pose: bool,
    /// Directory of `<lang>.txt` corpora replacing the built-in ones.
    pub corpus_dir: Option<PathBuf>,
    /// The mouth's targets this many seconds before their phonemes are heard: real lips
    /// anticipate the sound (a bilabial closes before its burst), and the default model,
    /// trained without a lead, moved its lips ~100 ms after a real speaker's.
    #[serde(default)]
    pub viseme_lead_s: f64,
    /// Drive the subjects through this blendshape head (ICT-FaceKit's `ict_head.npz`)
    /// instead of the rig's deformations: subjects are its identities, frames its ARKit
    /// shapes at the template's landmarks, the weights saved in `arkit_npy/` ([`crate::ict`]).
    /// The template must have the head's landmark topology (the default face).
    #[serde(default)]
    pub ict_head: Option<PathBuf>,
}

impl SynthOptions {
    /// Defaults for everything but the paths: default voices, 1 subject per voice, 40
    /// sentences each (as VOCASET), seed 0, 60 fps, 3 mm identities.
    pub fn new(
        template: impl Into<PathBuf>,
        rig: impl Into<PathBuf>,
        out_dir: impl Into<PathBuf>,
    ) -> Self {
        SynthOptions {
            template: template.into(),
            rig: rig.into(),
            regions: None,
            out_dir: out_dir.into(),
            voices: Vec::new(),
            subjects_per_voice: 1,
            sentences: 40,
            seed: 0,
            fps: 60.0,
            identity_mm: 3.0,
            apply_pose: false,
            corpus_dir: None,
            viseme_lead_s: 0.0,
            ict_head: None,
        }
    }
}

/// One subject as written to the manifest.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SubjectInfo {
    pub name: String,
    pub voice: Voice,
    pub language: String,
    pub identity_index: usize,
    pub sequences: Vec<SequenceInfo>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SequenceInfo {
    pub id: String,
    pub text: String,
    pub frames: usize,
    pub duration_s: f64,
    pub rate_wpm: u32,
    pub pitch: u32,
}

/// What [`generate`] wrote.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SynthSummary {
    pub subjects: Vec<SubjectInfo>,
    pub sequences: usize,
    pub frames: usize,
    pub audio_seconds: f64,
    pub elapsed_seconds: f64,
    /// Of the elapsed time, spent inside espeak-ng.
    pub speech_seconds: f64,
    pub sample_rate: u32,
}

impl SynthSummary {
    /// Seconds of corpus produced per second of generation.
    pub fn realtime_factor(&self) -> f64 {
        self.audio_seconds / self.elapsed_seconds.max(1e-9)
    }
}

/// One animated utterance.
#[derive(Debug, Clone)]
pub struct Animation {
    pub fps: f64,
    pub num_vertices: usize,
    /// `frames * num_vertices` positions, frame after frame.
    pub vertices: Vec<[f32; 3]>,
    pub visemes: Vec<Viseme>,
    pub blink: Vec<f64>,
    pub brow: Vec<f64>,
    pub pose: PoseTrack,
    pub segments: Vec<Segment>,
    pub energy_db: Vec<f64>,
    /// The ARKit-52 weights of each frame, when the face was driven through a blendshape
    /// head ([`Face::Ict`]).
    pub arkit: Option<Vec<[f32; ARKIT_COUNT]>>,
}

/// What moves a subject's template: the rig's deformations, or a blendshape head's ARKit
/// shapes ([`crate::ict`]).
#[derive(Debug, Clone, Copy)]
pub enum Face<'a> {
    Rig(&'a Deformer),
    Ict(&'a IctFaces, Style),
}

impl<'a> From<&'a Deformer> for Face<'a> {
    fn from(deformer: &'a Deformer) -> Self {
        Face::Rig(deformer)
    }
}

impl Face<'_> {
    fn num_vertices(&self) -> usize {
        match self {
            Face::Rig(d) => d.rig().num_vertices,
            Face::Ict(faces, _) => faces.num_vertices(),
        }
    }
}

impl Animation {
    pub fn frames(&self) -> usize {
        self.visemes.len()
    }

    pub fn frame(&self, i: usize) -> &[[f32; 3]] {
        &self.vertices[i * self.num_vertices..(i + 1) * self.num_vertices]
    }
}

/// Animates `utterance` on `rest` (a subject template) through `face` (its rig, or a
/// blendshape head);
/// `rng` drives blinks, brows and the head track. With `pose_rig` the head pose is also
/// applied to the vertices. The mouth leads the phonemes by `viseme_lead_s` seconds
/// ([`SynthOptions::viseme_lead_s`]); prosody (accents, nods, brows) keeps their times.
pub fn animate<'a>(
    utterance: &Utterance,
    face: impl Into<Face<'a>>,
    rest: &[[f32; 3]],
    fps: f64,
    rng: &mut SplitMix64,
    pose_rig: Option<&PoseRig>,
    viseme_lead_s: f64,
) -> Result<Animation> {
    if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
        return Err(SynthError::InvalidOptions(format!(
            "fps {fps} must be in (0, 1000]"
        )));
    }
    let face = face.into();
    let n = rest.len();
    if n != face.num_vertices() {
        return Err(SynthError::InvalidOptions(format!(
            "template has {n} vertices, the face was made for {}",
            face.num_vertices()
        )));
    }
    let frames = ((utterance.duration_s() * fps).round() as usize).max(1);
    let segments = viseme::segments(&utterance.phonemes);
    let led: Vec<viseme::Segment> = segments
        .iter()
        .map(|s| viseme::Segment {
            start_s: s.start_s - viseme_lead_s,
            end_s: s.end_s - viseme_lead_s,
            ..*s
        })
        .collect();
    let visemes = viseme::blend(&led, fps, frames);
    let energy = prosody::frame_energy_db(&utterance.samples, utterance.sample_rate, fps, frames);
    let pitch = prosody::frame_pitch_hz(&utterance.samples, utterance.sample_rate, fps, frames);
    let accents = prosody::accents(&segments, &energy, fps);
    let blink = prosody::blinks(rng, fps, frames);
    let brow = prosody::brows(rng, &pitch, &accents, fps);
    let pose = prosody::head_pose(rng, &accents, &energy, fps)?;
    let mut vertices = vec![[0.0f32; 3]; frames * n];
    let mut arkit = Vec::new();
    for (i, frame) in vertices.chunks_exact_mut(n).enumerate() {
        let controls = FaceControls {
            viseme: visemes[i],
            blink: blink[i],
            brow: brow[i],
        };
        match face {
            Face::Rig(deformer) => deformer.deform(rest, &controls, frame),
            Face::Ict(faces, style) => {
                let weights = arkit_weights(&controls, faces.rest_jaw(), style);
                faces.deform(rest, &weights, frame);
                arkit.push(weights);
            }
        }
    }
    if let Some(rig) = pose_rig {
        rig.apply_sequence(&mut vertices, n, &pose)?;
    }
    Ok(Animation {
        fps,
        num_vertices: n,
        vertices,
        visemes,
        blink,
        brow,
        pose,
        segments,
        energy_db: energy,
        arkit: matches!(face, Face::Ict(..)).then_some(arkit),
    })
}

/// A rig and base template loaded and resolved, ready to make subjects.
#[derive(Debug, Clone)]
pub struct Setup {
    pub rig: Rig,
    pub base: Mesh,
    pub regions: hava_mesh::regions::Regions,
}

impl Setup {
    pub fn load(template: &Path, rig: &Path, regions: Option<&Path>) -> Result<Setup> {
        let base = Mesh::load(template)?;
        let rig = Rig::load(rig)?;
        let regions = rig.load_regions(regions, base.num_vertices())?;
        Ok(Setup { rig, base, regions })
    }

    /// Subject `index`'s template (the base for `identity_mm == 0`) and its resolved rig.
    pub fn subject(
        &self,
        seed: u64,
        index: usize,
        identity_mm: f64,
    ) -> Result<(Vec<[f32; 3]>, Deformer)> {
        let template = identity_template(
            &self.base.vertices,
            identity_mm,
            self.rig.spec.units_per_mm,
            seed,
            index,
        );
        // Weights from the base head, points carried along: every subject's mouth moves
        // the same way for the same phonemes, whatever its head shape.
        let deformer = self.carried(&template)?;
        Ok((template, deformer))
    }

    /// Subject `index`'s template, resolved rig and, with a blendshape head, its style:
    /// one of the head's identities ([`IctFaces::subject`]) or the rig's ([`Setup::subject`]).
    pub fn subject_of(
        &self,
        ict: Option<&IctFaces>,
        seed: u64,
        index: usize,
        identity_mm: f64,
    ) -> Result<(Vec<[f32; 3]>, Deformer, Option<Style>)> {
        match ict {
            Some(faces) => {
                let (template, style) = faces.subject(seed, index)?;
                let deformer = self.carried(&template)?;
                Ok((template, deformer, Some(style)))
            }
            None => {
                let (template, deformer) = self.subject(seed, index, identity_mm)?;
                Ok((template, deformer, None))
            }
        }
    }

    /// The rig resolved on the base head and carried onto `template` (a subject's shape).
    pub fn carried(&self, template: &[[f32; 3]]) -> Result<Deformer> {
        let resolved: ResolvedRig = self
            .rig
            .resolve(&self.base.vertices, &self.regions)?
            .carried_to(&self.base.vertices, template)?;
        Ok(Deformer::new(resolved))
    }

    /// The head-pose rig for a subject template: the rig's pivot (or hava-pose's default)
    /// with the default height falloff.
    pub fn pose_rig(&self, deformer: &Deformer, template: &[[f32; 3]]) -> Result<PoseRig> {
        let rig = deformer.rig();
        let pivot = match rig.spec.pose.as_ref().and_then(|p| p.pivot.as_ref()) {
            Some(name) => rig.point(name).map(|c| c as f32),
            None => hava_pose::default_pivot(template)?,
        };
        let weights = HeightFalloff::for_mesh(template, pivot)?.weights(template)?;
        Ok(PoseRig::new(pivot, Some(&weights))?)
    }
}

/// A voice name as it appears in subject names and file names (`en-us+f3` -> `en-us-f3`).
pub fn sanitize_voice(voice: &str) -> String {
    voice
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// Writes 16-bit mono PCM with hound, atomically (not synced: a corpus is thousands of
/// small files, and a killed run's are rewritten on `--resume`).
pub fn write_wav(path: &Path, samples: &[i16], sample_rate: u32) -> Result<()> {
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let to_io = |e: hound::Error| match e {
        hound::Error::IoError(e) => e,
        other => std::io::Error::other(other.to_string()),
    };
    write_atomically_with(path, Durability::Unsynced, |file| {
        let mut writer = hound::WavWriter::new(file, spec).map_err(to_io)?;
        for &s in samples {
            writer.write_sample(s).map_err(to_io)?;
        }
        writer.finalize().map_err(to_io)
    })
    .map_err(|e| SynthError::Wav {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| SynthError::InvalidOptions(e.to_string()))?;
    write_atomically_with(path, Durability::Unsynced, |file| {
        file.write_all(text.as_bytes())
    })
    .map_err(|e| SynthError::io(path, e))
}

#[derive(Serialize)]
struct PhonemeRecord<'a> {
    name: &'a str,
    start_s: f64,
    end_s: f64,
    class: PhonemeClass,
}

#[derive(Serialize)]
struct PhonemeFile<'a> {
    text: &'a str,
    voice: &'a Voice,
    sample_rate: u32,
    fps: f64,
    phonemes: Vec<PhonemeRecord<'a>>,
    word_starts_s: &'a [f64],
}

#[derive(Serialize)]
struct Manifest<'a> {
    format: &'static str,
    options: &'a SynthOptions,
    seed: u64,
    fps: f64,
    sample_rate: u32,
    num_vertices: usize,
    espeak_library: &'static str,
    subjects: &'a [SubjectInfo],
    counts: Counts,
    generation_seconds: f64,
}

#[derive(Serialize)]
struct Counts {
    subjects: usize,
    sequences: usize,
    frames: usize,
    audio_seconds: f64,
}

/// A subject's voice: the espeak-ng voice `name` with seeded prosody settings (rate, pitch,
/// range) drawn for subject `index`.
pub fn subject_voice(name: &str, seed: u64, index: usize) -> Voice {
    let mut rng = SplitMix64::derive(seed, "voice", index as u64);
    Voice {
        name: name.to_string(),
        rate_wpm: rng.range(145.0, 205.0) as u32,
        pitch: rng.range(30.0, 70.0) as u32,
        range: rng.range(35.0, 85.0) as u32,
    }
}

/// One subject to write: what [`generate`] derives from the voices, or what a caller lays
/// out itself (held-out sentences, a voice on a second head shape) for [`generate_plan`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubjectPlan {
    /// Subject name; sequences are `<name>_sentenceNN`.
    pub name: String,
    pub voice: Voice,
    /// Identity shape of its template ([`crate::identity`]); the same index, the same head.
    pub identity_index: usize,
    /// What it reads, in order: `sentence01`, `sentence02`, ...
    pub sentences: Vec<String>,
}

/// The subjects [`generate`] writes for `options`: per voice, `subjects_per_voice`
/// subjects (`Synth_NN_<voice>`), each reading `sentences` sentences drawn (seeded) from
/// its language's corpus. Errors if a voice's language has no corpus.
pub fn plan_subjects(options: &SynthOptions) -> Result<Vec<SubjectPlan>> {
    if options.sentences == 0 || options.subjects_per_voice == 0 {
        return Err(SynthError::InvalidOptions(
            "sentences and subjects per voice must be at least 1".into(),
        ));
    }
    let voices: Vec<String> = if options.voices.is_empty() {
        DEFAULT_VOICES.iter().map(|s| s.to_string()).collect()
    } else {
        options.voices.clone()
    };
    let mut plan = Vec::new();
    for (v, voice_name) in voices.iter().enumerate() {
        let lang = corpus::language_of_voice(voice_name);
        let sentences = corpus::sentences(&lang, options.corpus_dir.as_deref())?;
        for k in 0..options.subjects_per_voice {
            let index = v * options.subjects_per_voice + k;
            let mut order: Vec<usize> = (0..sentences.len()).collect();
            let mut pick = SplitMix64::derive(options.seed, "sentences", index as u64);
            pick.shuffle_scaled(&mut order);
            plan.push(SubjectPlan {
                name: format!("Synth_{:02}_{}", index + 1, sanitize_voice(voice_name)),
                voice: subject_voice(voice_name, options.seed, index),
                identity_index: index,
                sentences: (0..options.sentences)
                    .map(|s| sentences[order[s % order.len()]].clone())
                    .collect(),
            });
        }
    }
    Ok(plan)
}

/// Generates the corpus described by `options` into `options.out_dir`, reporting a step to
/// `progress` after each sequence (its item the sequence's id, `<subj>_sentenceNN`). Errors name the file concerned; espeak-ng missing gives
/// [`SynthError::EspeakUnavailable`] before anything is written.
pub fn generate(options: &SynthOptions, progress: &dyn Progress) -> Result<SynthSummary> {
    let plan = plan_subjects(options)?;
    generate_plan(options, &plan, progress)
}

/// Removes an earlier corpus's `templates.pkl` and `synth.json` before anything new is
/// written. They are written last, so while they are absent the folder is not a dataset:
/// a run that fails or is killed half-way through an earlier corpus's folder leaves one that
/// no loader takes for whole, never old and new sequences under the old templates.
fn unmark_finished(out: &Path) -> Result<()> {
    for name in ["templates.pkl", "synth.json"] {
        let path = out.join(name);
        match std::fs::remove_file(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(SynthError::io(&path, e)),
        }
    }
    Ok(())
}

/// The corpus's folders (`arkit_npy/` with a blendshape head).
fn create_folders(out: &Path, arkit: bool) -> Result<()> {
    // Killed runs' half-written files (best effort; a live run's are kept).
    let _ = hava_io::atomic::sweep_stale_temporaries(out, true);
    let folders: &[&str] = if arkit {
        &["wav", "vertices_npy", "poses_npy", "phonemes", "arkit_npy"]
    } else {
        &["wav", "vertices_npy", "poses_npy", "phonemes"]
    };
    for sub in folders {
        let dir = out.join(sub);
        std::fs::create_dir_all(&dir).map_err(|e| SynthError::io(&dir, e))?;
    }
    Ok(())
}

/// The subject's voice for one sentence: its rate and pitch varied a little (seeded by the
/// sentence), as a speaker's are.
fn sentence_voice(voice: &Voice, rng: &mut SplitMix64) -> Voice {
    Voice {
        rate_wpm: ((f64::from(voice.rate_wpm) * rng.range(0.92, 1.08)) as u32).clamp(80, 450),
        pitch: (voice.pitch as i64 + rng.range(-4.0, 4.0) as i64).clamp(0, 99) as u32,
        ..voice.clone()
    }
}

/// The files of one sequence: its speech, motion, ARKit weights (with a blendshape head),
/// head pose and phoneme timings.
fn write_sequence(
    out: &Path,
    id: &str,
    text: &str,
    voice: &Voice,
    utterance: &Utterance,
    anim: &Animation,
) -> Result<()> {
    let frames = anim.frames();
    write_wav(
        &out.join("wav").join(format!("{id}.wav")),
        &utterance.samples,
        utterance.sample_rate,
    )?;
    hava_io::npy::write_f32(
        out.join("vertices_npy").join(format!("{id}.npy")),
        &[frames, anim.num_vertices * 3],
        anim.vertices.as_flattened(),
    )?;
    if let Some(weights) = &anim.arkit {
        hava_io::npy::write_f32(
            out.join("arkit_npy").join(format!("{id}.npy")),
            &[frames, ARKIT_COUNT],
            weights.as_flattened(),
        )?;
    }
    let pose: Vec<f32> = anim.pose.rotvecs_f32().as_flattened().to_vec();
    hava_io::npy::write_f32(
        out.join("poses_npy").join(format!("{id}.npy")),
        &[frames, 3],
        &pose,
    )?;
    let record = PhonemeFile {
        text,
        voice,
        sample_rate: utterance.sample_rate,
        fps: anim.fps,
        phonemes: utterance
            .phonemes
            .iter()
            .map(|p| PhonemeRecord {
                name: &p.name,
                start_s: p.start_s,
                end_s: p.end_s,
                class: viseme::classify(&p.name),
            })
            .collect(),
        word_starts_s: &utterance.word_starts_s,
    };
    write_json(&out.join("phonemes").join(format!("{id}.json")), &record)
}

/// Checks the numbers of the options a plan is generated with.
fn check_numbers(options: &SynthOptions) -> Result<()> {
    if !(options.viseme_lead_s.is_finite() && options.viseme_lead_s.abs() <= 0.5) {
        return Err(SynthError::InvalidOptions(format!(
            "viseme lead {} s must be within +-0.5 s",
            options.viseme_lead_s
        )));
    }
    if !(options.identity_mm.is_finite() && options.identity_mm >= 0.0) {
        return Err(SynthError::InvalidOptions(format!(
            "identity_mm {} must be >= 0",
            options.identity_mm
        )));
    }
    Ok(())
}

/// Checks a plan before anything is synthesised.
fn check_plan(plan: &[SubjectPlan]) -> Result<()> {
    if plan.is_empty() {
        return Err(SynthError::InvalidOptions("no subject to generate".into()));
    }
    let mut names = std::collections::HashSet::new();
    for s in plan {
        let plain = |c: char| c.is_ascii_alphanumeric() || c == '-' || c == '_';
        if s.name.is_empty() || !s.name.chars().all(plain) {
            return Err(SynthError::InvalidOptions(format!(
                "subject name {:?} must be non-empty ASCII letters, digits, '-' and '_'",
                s.name
            )));
        }
        if !names.insert(s.name.as_str()) {
            return Err(SynthError::InvalidOptions(format!(
                "subject {:?} appears twice",
                s.name
            )));
        }
        if s.sentences.is_empty() {
            return Err(SynthError::InvalidOptions(format!(
                "subject {:?} has no sentence to read",
                s.name
            )));
        }
    }
    Ok(())
}

/// As [`generate`], for subjects laid out by the caller: `options` gives the template, rig,
/// output folder, seed, fps, identity amplitude and pose baking; its `voices`,
/// `subjects_per_voice`, `sentences` and `corpus_dir` are not used.
pub fn generate_plan(
    options: &SynthOptions,
    plan: &[SubjectPlan],
    progress: &dyn Progress,
) -> Result<SynthSummary> {
    let started = Instant::now();
    check_plan(plan)?;
    check_numbers(options)?;
    let sample_rate = espeak::sample_rate()?;
    let setup = Setup::load(&options.template, &options.rig, options.regions.as_deref())?;
    let ict = match &options.ict_head {
        Some(path) => Some(IctFaces::new(
            hava_mesh::BlendshapeHead::load(path)?,
            &setup.base.vertices,
            setup.rig.spec.units_per_mm,
        )?),
        None => None,
    };
    let out = &options.out_dir;
    unmark_finished(out)?;
    create_folders(out, ict.is_some())?;
    let mut totals = Totals {
        planned: plan.iter().map(|s| s.sentences.len()).sum(),
        ..Totals::default()
    };
    let mut subjects = Vec::new();
    let mut templates = Vec::new();
    for subject in plan {
        let (info, template) = generate_subject(
            options,
            &setup,
            ict.as_ref(),
            subject,
            &mut totals,
            progress,
        )?;
        templates.push((subject.name.clone(), template));
        subjects.push(info);
    }
    hava_io::pickle_writer::write(
        out.join("templates.pkl"),
        &hava_io::pickle_writer::points_dict(templates)?,
    )?;
    let elapsed = started.elapsed().as_secs_f64();
    let manifest = Manifest {
        format: "hava-synth/1 (FaceFormer layout)",
        options,
        seed: options.seed,
        fps: options.fps,
        sample_rate,
        num_vertices: setup.base.num_vertices(),
        espeak_library: espeak::library_name(),
        subjects: &subjects,
        counts: Counts {
            subjects: subjects.len(),
            sequences: totals.sequences,
            frames: totals.frames,
            audio_seconds: totals.audio_seconds,
        },
        generation_seconds: elapsed,
    };
    write_json(&out.join("synth.json"), &manifest)?;
    Ok(SynthSummary {
        subjects,
        sequences: totals.sequences,
        frames: totals.frames,
        audio_seconds: totals.audio_seconds,
        elapsed_seconds: elapsed,
        speech_seconds: totals.speech_seconds,
        sample_rate,
    })
}

/// What [`generate_plan`] has made so far, over all subjects.
#[derive(Debug, Default)]
struct Totals {
    /// Sequences in the whole plan (the progress bar's length).
    planned: usize,
    sequences: usize,
    frames: usize,
    audio_seconds: f64,
    /// Time spent in espeak-ng.
    speech_seconds: f64,
}

/// One subject's head and sentences: writes its sequences and returns what the manifest
/// says of it, with its template.
fn generate_subject(
    options: &SynthOptions,
    setup: &Setup,
    ict: Option<&IctFaces>,
    subject: &SubjectPlan,
    totals: &mut Totals,
    progress: &dyn Progress,
) -> Result<(SubjectInfo, Vec<[f32; 3]>)> {
    let (name, voice, index) = (&subject.name, &subject.voice, subject.identity_index);
    let (template, deformer, style) =
        setup.subject_of(ict, options.seed, index, options.identity_mm)?;
    let face = match (ict, style) {
        (Some(faces), Some(style)) => Face::Ict(faces, style),
        _ => Face::Rig(&deformer),
    };
    let pose_rig = if options.apply_pose {
        Some(setup.pose_rig(&deformer, &template)?)
    } else {
        None
    };
    let mut sequences = Vec::new();
    for (s, text) in subject.sentences.iter().enumerate() {
        let id = format!("{name}_sentence{:02}", s + 1);
        let mut rng = SplitMix64::derive(options.seed, &id, 0);
        let this_voice = sentence_voice(voice, &mut rng);
        let t0 = Instant::now();
        let utterance = espeak::synthesize(text, &this_voice)?;
        totals.speech_seconds += t0.elapsed().as_secs_f64();
        let anim = animate(
            &utterance,
            face,
            &template,
            options.fps,
            &mut rng,
            pose_rig.as_ref(),
            options.viseme_lead_s,
        )?;
        let frames = anim.frames();
        write_sequence(&options.out_dir, &id, text, &this_voice, &utterance, &anim)?;
        totals.frames += frames;
        totals.audio_seconds += utterance.duration_s();
        sequences.push(SequenceInfo {
            id: id.clone(),
            text: text.clone(),
            frames,
            duration_s: utterance.duration_s(),
            rate_wpm: this_voice.rate_wpm,
            pitch: this_voice.pitch,
        });
        totals.sequences += 1;
        progress.step(totals.sequences as u64, totals.planned as u64, &id);
    }
    let info = SubjectInfo {
        name: name.clone(),
        voice: voice.clone(),
        language: corpus::language_of_voice(&voice.name),
        identity_index: index,
        sequences,
    };
    Ok((info, template))
}

#[cfg(test)]
mod tests {
    use hava_rng::SplitMix64;

    /// Draws computed by the crate's own SplitMix64 (`rng::Rng`) before it gave way to
    /// hava-rng's: the corpus stays bit-identical for a seed only while these hold.
    #[test]
    fn streams_match_the_retired_synth_rng() {
        let mut seeded = SplitMix64::seeded(42);
        let draws: Vec<u64> = (0..3).map(|_| seeded.next_u64()).collect();
        assert_eq!(
            draws,
            [
                2_949_826_092_126_892_291,
                5_139_283_748_462_763_858,
                6_349_198_060_258_255_764
            ]
        );
        let mut identity = SplitMix64::derive(123, "identity", 4);
        let draws: Vec<u64> = (0..3).map(|_| identity.next_u64()).collect();
        assert_eq!(
            draws,
            [
                1_975_403_192_729_730_859,
                17_134_947_757_881_619_620,
                10_903_100_492_969_798_987
            ]
        );
        let mut order: Vec<usize> = (0..12).collect();
        SplitMix64::derive(7, "sentences", 3).shuffle_scaled(&mut order);
        assert_eq!(order, [2, 6, 10, 7, 9, 8, 4, 5, 11, 3, 0, 1]);
        let mut voice = SplitMix64::derive(0, "voice", 1);
        assert_eq!(voice.range(145.0, 205.0), 176.25332719189592);
        assert_eq!(voice.range(30.0, 70.0), 52.77072083978501);
        assert_eq!(voice.below_scaled(10), 9);
        assert_eq!(voice.normal().to_bits(), 4_598_699_807_144_652_196);
        assert_eq!(voice.uniform().to_bits(), 4_607_158_995_364_575_314);
    }
}
