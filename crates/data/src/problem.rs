//! Problems found in a dataset, shared by the loaders (which skip what they cannot use and
//! say why) and by [`crate::check`] (which looks harder and reports everything).

use std::fmt;

use serde::Serialize;

/// What is wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ProblemKind {
    /// Vertices (or an index entry) without audio.
    MissingAudio,
    /// Audio without vertices (or without an index entry).
    MissingVertices,
    /// A sequence's subject has no template.
    MissingTemplate,
    /// A file (or an entry in one) cannot be read; the message holds the error.
    Unreadable,
    /// Vertices, a template or a region mask disagree about the number of vertices.
    VertexCountMismatch,
    /// NaN or infinite values in vertices or a template.
    NonFinite,
    /// Audio and mesh durations differ by more than the tolerance.
    DurationMismatch,
    /// Frame counts against audio durations suggest a different frame rate.
    FrameRate,
    /// The template's size suggests other units than the dataset declares.
    Units,
    /// Frame numbers in VOCASET's index are not contiguous.
    FrameGap,
    /// A pose track whose length or shape does not fit its sequence (the pose is ignored).
    PoseMismatch,
    /// The dataset holds no usable sequence, or the folder is not a dataset at all.
    NoData,
}

impl ProblemKind {
    /// How serious the problem is when nothing else is known: errors make data unusable
    /// (or would poison training); warnings leave a usable dataset.
    pub fn default_severity(self) -> Severity {
        match self {
            Self::MissingAudio
            | Self::MissingVertices
            | Self::DurationMismatch
            | Self::FrameRate
            | Self::Units
            | Self::FrameGap
            | Self::PoseMismatch => Severity::Warning,
            Self::MissingTemplate
            | Self::Unreadable
            | Self::VertexCountMismatch
            | Self::NonFinite
            | Self::NoData => Severity::Error,
        }
    }

    /// The snake_case name used in JSON reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::MissingAudio => "missing_audio",
            Self::MissingVertices => "missing_vertices",
            Self::MissingTemplate => "missing_template",
            Self::Unreadable => "unreadable",
            Self::VertexCountMismatch => "vertex_count_mismatch",
            Self::NonFinite => "non_finite",
            Self::DurationMismatch => "duration_mismatch",
            Self::FrameRate => "frame_rate",
            Self::Units => "units",
            Self::FrameGap => "frame_gap",
            Self::PoseMismatch => "pose_mismatch",
            Self::NoData => "no_data",
        }
    }
}

/// How serious a problem is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    Warning,
    Error,
}

/// One problem, with what it concerns: a sequence (`<subject>_<sentence>`), a subject, a
/// file, or several of these.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Problem {
    pub kind: ProblemKind,
    pub severity: Severity,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sequence: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub subject: Option<String>,
    /// The file concerned, as displayed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    /// One line saying what is wrong.
    pub message: String,
}

impl Problem {
    pub(crate) fn new(kind: ProblemKind, message: impl Into<String>) -> Self {
        Self {
            kind,
            severity: kind.default_severity(),
            sequence: None,
            subject: None,
            path: None,
            message: message.into(),
        }
    }

    pub(crate) fn sequence(mut self, key: impl Into<String>) -> Self {
        self.sequence = Some(key.into());
        self
    }

    pub(crate) fn subject(mut self, subject: impl Into<String>) -> Self {
        self.subject = Some(subject.into());
        self
    }

    pub(crate) fn path(mut self, path: &std::path::Path) -> Self {
        self.path = Some(path.display().to_string());
        self
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let severity = match self.severity {
            Severity::Warning => "warning",
            Severity::Error => "error",
        };
        write!(f, "{severity:<7} {:<22}", self.kind.name())?;
        match (&self.sequence, &self.subject) {
            (Some(seq), _) => write!(f, " {seq}:")?,
            (None, Some(subject)) => write!(f, " subject {subject}:")?,
            (None, None) => {}
        }
        write!(f, " {}", self.message)
    }
}
