//! hava's pictures: a CPU mesh rasteriser of its own ([`raster`]) and the preview palette
//! of a blendshape head ([`look`]), perceptual colour maps
//! and colour bars ([`colormap`]), error heatmaps ([`heatmap`]), line charts for loss and
//! pose curves ([`plot`]), and preview videos encoded by an `ffmpeg` subprocess with a
//! PNG-frames fallback ([`video`]). Text is drawn with a built-in bitmap font ([`font`]),
//! so nothing here needs system fonts or C libraries.
//!
//! This crate knows meshes (hava-mesh) and pixels; it knows nothing of models, audio
//! decoding or terminals.

mod atomic;
pub mod colormap;
mod error;
pub mod font;
pub mod heatmap;
mod image;
pub mod look;
pub mod plot;
pub mod raster;
pub mod video;

pub use colormap::{Colormap, ColourBar, ColourScale};
pub use error::{RenderError, Result};
pub use heatmap::{HeatmapOptions, HeatmapView, render_heatmap, save_heatmap};
pub use image::{MAX_IMAGE_SIDE, RgbaImage};
pub use look::head_colours;
pub use plot::{Chart, Series, YScale};
pub use raster::{Camera, CameraOptions, Coverage, FrontFaces, Lighting, RenderOptions, Renderer};
pub use video::{PreviewOutcome, PreviewSettings, PreviewWriter, write_preview};
