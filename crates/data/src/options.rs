//! [`OpenOptions`]: how a dataset is opened.

use crate::layout::Layout;

/// How to open a dataset. The default detects the layout and uses its frame rate and units.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenOptions {
    /// Force a layout instead of detecting it.
    pub layout: Option<Layout>,
    /// The frame rate the meshes were captured at; `None`: the layout's default (VOCASET
    /// 60, FaceFormer 60 or 25 for BIWI's 23370 vertices, MeshTalk 30).
    pub fps: Option<f64>,
    /// Keep every `frame_stride`-th frame (2 turns VOCASET's 60 fps into 30 fps); audio
    /// is unchanged.
    pub frame_stride: usize,
    /// Millimetres per stored unit; `None`: the layout's default (metres, MeshTalk mm).
    pub mm_per_unit: Option<f64>,
}

impl Default for OpenOptions {
    fn default() -> Self {
        Self {
            layout: None,
            fps: None,
            frame_stride: 1,
            mm_per_unit: None,
        }
    }
}

impl OpenOptions {
    /// Options that halve the frame rate (60 -> 30 fps on VOCASET).
    pub fn downsampled_60_to_30() -> Self {
        Self {
            frame_stride: 2,
            ..Self::default()
        }
    }
}
