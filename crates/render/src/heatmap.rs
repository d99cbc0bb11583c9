//! Error maps: a mesh coloured by one scalar per vertex (e.g. mean vertex error in mm),
//! seen from one or more fixed views side by side, with a title, view labels, a colour
//! bar with its range and the data's own min / mean / max, in one PNG.

use std::path::Path;

use hava_mesh::Mesh;

use crate::colormap::{ColourBar, ColourScale, format_value};
use crate::error::{RenderError, Result};
use crate::font;
use crate::image::RgbaImage;
use crate::raster::{CameraOptions, RenderOptions, Renderer};

/// One camera direction of a heatmap.
#[derive(Debug, Clone, PartialEq)]
pub struct HeatmapView {
    pub label: String,
    pub yaw_deg: f32,
    pub pitch_deg: f32,
}

impl HeatmapView {
    pub fn new(label: &str, yaw_deg: f32, pitch_deg: f32) -> Self {
        Self {
            label: label.to_string(),
            yaw_deg,
            pitch_deg,
        }
    }

    /// Front, a three-quarter view and the profile: where lip and jaw errors show.
    pub fn standard() -> Vec<Self> {
        vec![
            Self::new("front", 0.0, 0.0),
            Self::new("three-quarter", 45.0, 0.0),
            Self::new("profile", 90.0, 0.0),
        ]
    }
}

/// Heatmap settings; the colour range is fixed by the caller so maps of different models
/// can be compared.
#[derive(Debug, Clone, PartialEq)]
pub struct HeatmapOptions {
    pub views: Vec<HeatmapView>,
    /// Side of each (square) view in pixels.
    pub view_size: u32,
    pub scale: ColourScale,
    pub title: String,
    /// Unit of the values, shown on the colour bar, e.g. "mm".
    pub unit: String,
    pub background: [u8; 4],
    pub supersample: u32,
}

impl HeatmapOptions {
    /// The standard views at 400 pixels on white, 2x supersampled.
    pub fn new(scale: ColourScale, title: &str, unit: &str) -> Self {
        Self {
            views: HeatmapView::standard(),
            view_size: 400,
            scale,
            title: title.to_string(),
            unit: unit.to_string(),
            background: [255, 255, 255, 255],
            supersample: 2,
        }
    }
}

/// Renders the heatmap of `values` (one per vertex of `mesh`).
pub fn render_heatmap(mesh: &Mesh, values: &[f32], options: &HeatmapOptions) -> Result<RgbaImage> {
    if options.views.is_empty() {
        return Err(RenderError::invalid("a heatmap needs at least one view"));
    }
    if values.len() != mesh.vertices.len() {
        return Err(RenderError::invalid(format!(
            "{} heatmap values for a mesh of {} vertices",
            values.len(),
            mesh.vertices.len()
        )));
    }
    let size = options.view_size;
    let text_scale = if size >= 300 { 2 } else { 1 };
    let line = font::text_height(text_scale) as i64;
    let pad = 4 * text_scale as i64;
    let title_band = line + 3 * pad;
    let label_band = line + 2 * pad;
    let legend_width = 2 * size as i64 / 5 + font::text_width("0.000", text_scale) as i64;
    let footer_band = line + 2 * pad;
    let total_width = size as i64 * options.views.len() as i64 + legend_width;
    let total_height = title_band + size as i64 + label_band + footer_band;
    let total_width =
        u32::try_from(total_width).map_err(|_| RenderError::invalid("heatmap too wide"))?;
    let mut image = RgbaImage::new(total_width, total_height as u32, options.background)?;
    let text_colour = text_colour_for(options.background);

    for (i, view) in options.views.iter().enumerate() {
        let renderer = Renderer::new(
            mesh,
            RenderOptions {
                width: size,
                height: size,
                camera: CameraOptions {
                    yaw_deg: view.yaw_deg,
                    pitch_deg: view.pitch_deg,
                    ..CameraOptions::default()
                },
                background: options.background,
                supersample: options.supersample,
                ..RenderOptions::default()
            },
        )?;
        let picture = renderer.render_scalars(&mesh.vertices, values, &options.scale)?;
        let x = i as i64 * size as i64;
        image.blit(&picture, x, title_band);
        let label_w = font::text_width(&view.label, text_scale) as i64;
        font::draw_text(
            &mut image,
            x + (size as i64 - label_w) / 2,
            title_band + size as i64 + pad,
            &view.label,
            text_colour,
            text_scale,
        );
    }

    let title_w = font::text_width(&options.title, text_scale) as i64;
    font::draw_text(
        &mut image,
        ((total_width as i64 - title_w) / 2).max(pad),
        pad + pad / 2,
        &options.title,
        text_colour,
        text_scale,
    );

    let bar_height = size * 3 / 4;
    let bar = ColourBar {
        x: size as i64 * options.views.len() as i64 + legend_width / 5,
        y: title_band + (size - bar_height) as i64 / 2 + line,
        width: (size / 20).max(8),
        height: bar_height,
        caption: options.unit.clone(),
        text_colour,
        text_scale,
    };
    bar.draw(&mut image, &options.scale);

    let footer = data_summary(values, &options.unit);
    font::draw_text(
        &mut image,
        pad,
        title_band + size as i64 + label_band + pad / 2,
        &footer,
        text_colour,
        text_scale,
    );
    Ok(image)
}

/// Renders the heatmap and writes it to `path` as PNG, atomically.
pub fn save_heatmap(
    path: impl AsRef<Path>,
    mesh: &Mesh,
    values: &[f32],
    options: &HeatmapOptions,
) -> Result<()> {
    render_heatmap(mesh, values, options)?.save_png(path)
}

/// "data: min A  mean B  max C unit" over the finite values.
fn data_summary(values: &[f32], unit: &str) -> String {
    let finite: Vec<f64> = values
        .iter()
        .filter(|v| v.is_finite())
        .map(|&v| f64::from(v))
        .collect();
    if finite.is_empty() {
        return "data: no finite values".to_string();
    }
    let min = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let max = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mean = finite.iter().sum::<f64>() / finite.len() as f64;
    format!(
        "data: min {}  mean {}  max {} {unit}",
        format_value(min),
        format_value(mean),
        format_value(max)
    )
    .trim_end()
    .to_string()
}

/// Black text on light backgrounds, light text on dark ones.
pub(crate) fn text_colour_for(background: [u8; 4]) -> [u8; 4] {
    let luma = 0.299 * f32::from(background[0])
        + 0.587 * f32::from(background[1])
        + 0.114 * f32::from(background[2]);
    if luma > 128.0 {
        [20, 20, 20, 255]
    } else {
        [235, 235, 235, 255]
    }
}
