//! `hava data check DIR`: opens a dataset, reads every frame, template and audio file, and
//! reports what it holds and everything wrong with it ([`CheckReport`]: a terminal
//! `Display` and JSON via serde). Never panics and never fails: a folder that is not a
//! dataset gives a report with a `no_data` problem and a failing verdict.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use serde::Serialize;

use crate::dataset::Dataset;
use crate::layout::Layout;
use crate::options::OpenOptions;
use crate::problem::{Problem, ProblemKind, Severity};

/// What `check` tolerates.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckOptions {
    /// How the dataset is opened (layout, fps, units). The frame stride is ignored: the
    /// check reads frames as stored.
    pub open: OpenOptions,
    /// Audio and mesh durations may differ by this many mesh frames.
    pub duration_tolerance_frames: f64,
    /// Frames read at once while scanning for non-finite values.
    pub chunk_frames: usize,
}

impl Default for CheckOptions {
    fn default() -> Self {
        Self {
            open: OpenOptions::default(),
            duration_tolerance_frames: 2.0,
            chunk_frames: 256,
        }
    }
}

/// Summary verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// No problems.
    Pass,
    /// Usable; some sequences are skipped or look odd.
    PassWithWarnings,
    /// Errors: unreadable files, NaNs, vertex count mismatches, or no usable data.
    Fail,
}

/// One subject's totals.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubjectSummary {
    pub subject: String,
    /// Sequences without errors.
    pub sequences: usize,
    pub frames: usize,
    /// Mesh duration in seconds.
    pub duration_s: f64,
    pub template_vertices: Option<usize>,
}

impl SubjectSummary {
    /// A subject before any of its sequences is counted.
    fn empty(subject: &str, template_vertices: Option<usize>) -> Self {
        Self {
            subject: subject.to_owned(),
            sequences: 0,
            frames: 0,
            duration_s: 0.0,
            template_vertices,
        }
    }
}

/// Everything `check` found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckReport {
    pub root: String,
    pub layout: Option<Layout>,
    pub fps: Option<f64>,
    pub mm_per_unit: Option<f64>,
    pub subjects: Vec<SubjectSummary>,
    /// Sequences without errors.
    pub sequences: usize,
    /// Frames of those sequences.
    pub frames: usize,
    /// Mesh duration of those sequences, seconds.
    pub duration_s: f64,
    /// Audio duration of those sequences, seconds.
    pub audio_duration_s: f64,
    pub problems: Vec<Problem>,
    pub errors: usize,
    pub warnings: usize,
    pub verdict: Verdict,
}

impl CheckReport {
    /// Whether the dataset can be used (no errors).
    pub fn is_ok(&self) -> bool {
        self.verdict != Verdict::Fail
    }

    /// Problems of one kind.
    pub fn problems_of(&self, kind: ProblemKind) -> impl Iterator<Item = &Problem> {
        self.problems.iter().filter(move |p| p.kind == kind)
    }

    /// The report as pretty-printed JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a check report always serialises")
    }

    fn failed(root: &Path, problem: Problem) -> Self {
        let mut report = Self {
            root: root.display().to_string(),
            layout: None,
            fps: None,
            mm_per_unit: None,
            subjects: Vec::new(),
            sequences: 0,
            frames: 0,
            duration_s: 0.0,
            audio_duration_s: 0.0,
            problems: vec![problem],
            errors: 0,
            warnings: 0,
            verdict: Verdict::Fail,
        };
        report.tally();
        report
    }

    fn tally(&mut self) {
        self.errors = self
            .problems
            .iter()
            .filter(|p| p.severity == Severity::Error)
            .count();
        self.warnings = self.problems.len() - self.errors;
        self.verdict = if self.errors > 0 {
            Verdict::Fail
        } else if self.warnings > 0 {
            Verdict::PassWithWarnings
        } else {
            Verdict::Pass
        };
    }
}

/// Checks the dataset in `dir` with default options.
pub fn check(dir: impl AsRef<Path>) -> CheckReport {
    check_with(dir, &CheckOptions::default())
}

/// Checks the dataset in `dir`.
/// What is wrong with sequence `seq`: its frames (read through), its audio's length
/// against the meshes', its pose track.
fn sequence_problems(dataset: &Dataset, seq: usize, options: &CheckOptions) -> Vec<Problem> {
    let info = &dataset.sequences()[seq];
    let fps = dataset.native_fps();
    let mut found = scan_vertices(dataset, seq, options.chunk_frames.max(1));
    match dataset.audio(seq) {
        Ok(audio) => {
            let audio_frames = audio.duration_s() * fps;
            let difference = audio_frames - info.frames as f64;
            if difference.abs() > options.duration_tolerance_frames {
                found.push(Problem::new(
                    ProblemKind::DurationMismatch,
                    format!(
                        "audio lasts {:.3} s ({audio_frames:.1} frames at {fps} fps), the meshes {} frames ({:.3} s): {difference:+.1} frames",
                        audio.duration_s(),
                        info.frames,
                        info.mesh_duration_s()
                    ),
                ));
            }
        }
        Err(e) => found.push(Problem::new(ProblemKind::Unreadable, e.to_string())),
    }
    if let Err(e) = dataset.pose(seq) {
        found.push(Problem::new(ProblemKind::PoseMismatch, e.to_string()));
    }
    found
}

pub fn check_with(dir: impl AsRef<Path>, options: &CheckOptions) -> CheckReport {
    let dir = dir.as_ref();
    let open = OpenOptions {
        frame_stride: 1,
        ..options.open.clone()
    };
    let dataset = match Dataset::open_with(dir, &open) {
        Ok(dataset) => dataset,
        Err(e) => {
            return CheckReport::failed(
                dir,
                Problem::new(ProblemKind::NoData, e.to_string()).path(dir),
            );
        }
    };
    let mut problems = dataset.problems().to_vec();
    let fps = dataset.native_fps();

    for (subject, template) in dataset.templates() {
        if let Some(problem) = units_problem(template, dataset.mm_per_unit()) {
            problems.push(problem.subject(subject));
            // One subject is enough to make the point.
            break;
        }
    }

    let mut subjects: BTreeMap<String, SubjectSummary> = BTreeMap::new();
    for name in dataset.templates().keys() {
        subjects.insert(
            name.clone(),
            SubjectSummary::empty(name, dataset.template(name).map(<[_]>::len)),
        );
    }
    let (mut sequences, mut frames, mut duration_s, mut audio_duration_s) = (0, 0, 0.0, 0.0);
    for (seq, info) in dataset.sequences().iter().enumerate() {
        let key = info.key();
        let found = sequence_problems(&dataset, seq, options);
        let usable = found.iter().all(|p| p.severity != Severity::Error);
        problems.extend(
            found
                .into_iter()
                .map(|p| p.sequence(&key).subject(&info.subject)),
        );
        if usable {
            let entry = subjects
                .entry(info.subject.clone())
                .or_insert_with(|| SubjectSummary::empty(&info.subject, None));
            entry.sequences += 1;
            entry.frames += info.frames;
            entry.duration_s += info.mesh_duration_s();
            sequences += 1;
            frames += info.frames;
            duration_s += info.mesh_duration_s();
            audio_duration_s += info.audio_duration_s;
        }
    }
    if sequences == 0 {
        problems.push(
            Problem::new(ProblemKind::NoData, "no usable sequence in the dataset")
                .path(dataset.root()),
        );
    }
    let mut report = CheckReport {
        root: dataset.root().display().to_string(),
        layout: Some(dataset.layout()),
        fps: Some(fps),
        mm_per_unit: Some(dataset.mm_per_unit()),
        subjects: subjects.into_values().collect(),
        sequences,
        frames,
        duration_s,
        audio_duration_s,
        problems,
        errors: 0,
        warnings: 0,
        verdict: Verdict::Pass,
    };
    report.tally();
    report
}

/// Reads every frame of a sequence in chunks; reports read errors and the first
/// non-finite value.
fn scan_vertices(dataset: &Dataset, seq: usize, chunk_frames: usize) -> Vec<Problem> {
    let info = &dataset.sequences()[seq];
    let frame_len = info.vertices * 3;
    let mut buffer = vec![0.0f32; chunk_frames.min(info.frames) * frame_len];
    let mut start = 0;
    while start < info.frames {
        let end = (start + chunk_frames).min(info.frames);
        let out = &mut buffer[..(end - start) * frame_len];
        if let Err(e) = dataset.read_frames(seq, start..end, out) {
            return vec![Problem::new(ProblemKind::Unreadable, e.to_string())];
        }
        if let Some(i) = out.iter().position(|v| !v.is_finite()) {
            let frame = start + i / frame_len;
            let vertex = (i % frame_len) / 3;
            let file = dataset
                .frame_file(seq, frame)
                .map_or(String::new(), |p| format!("{}: ", p.display()));
            let mut problem = Problem::new(
                ProblemKind::NonFinite,
                format!(
                    "{file}frame {frame}, vertex {vertex} holds {} (first non-finite value)",
                    out[i]
                ),
            );
            if let Some(path) = dataset.frame_file(seq, frame) {
                problem = problem.path(path);
            }
            return vec![problem];
        }
        start = end;
    }
    Vec::new()
}

/// A warning when a template's size says other units than the dataset declares (a face is
/// roughly 0.1-0.3 m across).
fn units_problem(template: &[[f32; 3]], mm_per_unit: f64) -> Option<Problem> {
    let bbox = hava_mesh::BoundingBox::of(template)?;
    let diagonal_mm = bbox.diagonal() * mm_per_unit;
    if !diagonal_mm.is_finite() || (30.0..=3000.0).contains(&diagonal_mm) {
        return None;
    }
    let guess = hava_mesh::LikelyUnits::from_diagonal(bbox.diagonal());
    Some(Problem::new(
        ProblemKind::Units,
        format!(
            "the template is {diagonal_mm:.1} mm across at {mm_per_unit} mm per unit, not head-sized (its size suggests {guess}); set the units option",
        ),
    ))
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "dataset {}", self.root)?;
        match (self.layout, self.fps, self.mm_per_unit) {
            (Some(layout), Some(fps), Some(mm)) => {
                writeln!(f, ": {layout}, {fps} fps, {mm} mm per unit")?
            }
            _ => writeln!(f)?,
        }
        writeln!(
            f,
            "{} subjects, {} usable sequences, {} frames, {:.1} s of meshes, {:.1} s of audio",
            self.subjects.len(),
            self.sequences,
            self.frames,
            self.duration_s,
            self.audio_duration_s
        )?;
        for s in &self.subjects {
            let vertices = s
                .template_vertices
                .map_or("no template".to_owned(), |n| format!("{n} vertices"));
            writeln!(
                f,
                "  {:<32} {:>4} sequences {:>7} frames {:>8.1} s  {vertices}",
                s.subject, s.sequences, s.frames, s.duration_s
            )?;
        }
        if !self.problems.is_empty() {
            writeln!(
                f,
                "problems ({} errors, {} warnings):",
                self.errors, self.warnings
            )?;
            let mut sorted: Vec<&Problem> = self.problems.iter().collect();
            sorted.sort_by_key(|p| std::cmp::Reverse(p.severity));
            for p in sorted {
                writeln!(f, "  {p}")?;
            }
        }
        let verdict = match self.verdict {
            Verdict::Pass => "PASS".to_owned(),
            Verdict::PassWithWarnings => format!("PASS with {} warnings", self.warnings),
            Verdict::Fail => format!("FAIL ({} errors, {} warnings)", self.errors, self.warnings),
        };
        write!(f, "verdict: {verdict}")
    }
}
