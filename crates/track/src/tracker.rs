//! The per-frame pipeline of MediaPipe's Face Landmarker in video mode: detect a face when
//! none is tracked, otherwise crop the region predicted from the previous frame's
//! landmarks; run the landmark model; drop the face when its presence score falls below
//! the threshold (the next frame detects again); blendshapes and head pose from the
//! landmarks.

use crate::blendshapes;
use crate::detect::{self, Detection};
use crate::error::Result;
use crate::geometry::FacePose;
use crate::landmarks;
use crate::models::FaceModels;
use crate::rect::NormRect;
use crate::smoothing::LandmarkSmoother;
use crate::video::RgbFrame;

/// Thresholds (MediaPipe's defaults) and the mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerOptions {
    /// Detector score for a face to count.
    pub min_detection: f32,
    /// IoU above which detector boxes merge.
    pub min_suppression: f32,
    /// Landmark model presence score below which the face is lost.
    pub min_presence: f32,
    /// Follow the face from frame to frame and smooth its landmarks over time (video
    /// mode); `false`: detect in every frame, no smoothing (MediaPipe's image mode).
    pub tracking: bool,
}

impl Default for TrackerOptions {
    fn default() -> Self {
        Self {
            min_detection: 0.5,
            min_suppression: 0.3,
            min_presence: 0.5,
            tracking: true,
        }
    }
}

/// One frame's face.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceFrame {
    /// 478 landmarks, normalised frame coordinates (x, y in 0..1; z in units of x).
    pub landmarks: Vec<[f32; 3]>,
    /// The landmark model's face-presence probability.
    pub presence: f32,
    /// The 52 blendshape scores ([`blendshapes::NAMES`]).
    pub blendshapes: Vec<f32>,
    pub pose: FacePose,
    /// The region the landmarks were found in.
    pub roi: NormRect,
    /// Whether the detector ran for this frame (the start, or after a loss).
    pub detected: bool,
}

pub struct Tracker<'a> {
    models: &'a FaceModels,
    options: TrackerOptions,
    roi: Option<NormRect>,
    smoother: LandmarkSmoother,
}

impl<'a> Tracker<'a> {
    pub fn new(models: &'a FaceModels, options: TrackerOptions) -> Self {
        Self {
            models,
            options,
            roi: None,
            smoother: LandmarkSmoother::default(),
        }
    }

    /// The best face the detector finds in `frame`, if any.
    pub fn detect(&self, frame: &RgbFrame) -> Result<Option<Detection>> {
        let out = self.models.detector.run(&detect::input(frame))?;
        let found = detect::decode(
            &out[0],
            &out[1],
            (frame.width, frame.height),
            self.options.min_detection,
            self.options.min_suppression,
        );
        Ok(found.into_iter().next())
    }

    /// The face in `frame`, shown at `time_us` microseconds, or `None` when there is
    /// none. Times must increase from call to call.
    pub fn process(&mut self, frame: &RgbFrame, time_us: i64) -> Result<Option<FaceFrame>> {
        let size = (frame.width, frame.height);
        let tracked = if self.options.tracking {
            self.roi.take()
        } else {
            None
        };
        let detected = tracked.is_none();
        let roi = match tracked {
            Some(roi) => roi,
            None => match self.detect(frame)? {
                Some(d) => d.roi(size),
                None => {
                    self.smoother.reset();
                    return Ok(None);
                }
            },
        };
        let out = self.models.landmarks.run(&landmarks::input(frame, &roi))?;
        let presence = 1.0 / (1.0 + (-out[1][0]).exp());
        let mut points = landmarks::project(&out[0], &roi, size);
        if presence.is_nan()
            || presence < self.options.min_presence
            || points.iter().flatten().any(|v| !v.is_finite())
        {
            self.smoother.reset();
            return Ok(None);
        }
        // The next region comes from the raw landmarks; what is reported, the blendshapes
        // and the pose from the smoothed ones (as MediaPipe's graph wires them).
        self.roi = Some(landmarks::next_roi(&points, size));
        if self.options.tracking {
            self.smoother
                .apply(&mut points, time_us, frame.width, frame.height);
        }
        let scores = self
            .models
            .blendshapes
            .run(&blendshapes::input(&points, frame.width, frame.height))?
            .swap_remove(0);
        let pose = self
            .models
            .geometry
            .pose(&points, frame.width, frame.height)?;
        Ok(Some(FaceFrame {
            landmarks: points,
            presence,
            blendshapes: scores,
            pose,
            roi,
            detected,
        }))
    }
}
