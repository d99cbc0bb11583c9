//! Line charts for training logs and pose curves: one or more series (train / val loss
//! per epoch or step; |rotation| or its components over time, predicted vs ground truth)
//! with axes, "nice" ticks and labels, gridlines, a title, a legend and an optional log y
//! axis, drawn into an [`RgbaImage`] with the built-in font and written as PNG.

use std::path::Path;

use crate::colormap::format_value;
use crate::error::{RenderError, Result};
use crate::font;
use crate::image::RgbaImage;

/// Series colours in order of appearance (the Tableau 10 palette, as matplotlib uses).
pub const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
];

/// How the y axis maps values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum YScale {
    #[default]
    Linear,
    /// Base-10 logarithmic (loss curves); values <= 0 are not drawn.
    Log10,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LineStyle {
    #[default]
    Solid,
    /// For references such as ground truth.
    Dashed,
}

/// One named curve. Non-finite points (and non-positive ones on a log axis) break the
/// line instead of failing the chart, so a NaN loss shows as a gap.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<[f64; 2]>,
    /// `None`: the next palette colour.
    pub colour: Option<[u8; 3]>,
    pub style: LineStyle,
}

impl Series {
    pub fn new(label: &str, points: Vec<[f64; 2]>) -> Self {
        Self {
            label: label.to_string(),
            points,
            colour: None,
            style: LineStyle::Solid,
        }
    }

    /// `values[i]` plotted at x = `x0 + i * dx` (e.g. frames at 1 / fps seconds).
    pub fn from_values(label: &str, values: &[f64], x0: f64, dx: f64) -> Self {
        let points = values
            .iter()
            .enumerate()
            .map(|(i, &y)| [x0 + i as f64 * dx, y])
            .collect();
        Self::new(label, points)
    }

    /// Pairs `xs` with `ys`; error when their lengths differ.
    pub fn from_xy(label: &str, xs: &[f64], ys: &[f64]) -> Result<Self> {
        if xs.len() != ys.len() {
            return Err(RenderError::invalid(format!(
                "series {label:?}: {} x values but {} y values",
                xs.len(),
                ys.len()
            )));
        }
        Ok(Self::new(
            label,
            xs.iter().zip(ys).map(|(&x, &y)| [x, y]).collect(),
        ))
    }

    pub fn with_colour(mut self, colour: [u8; 3]) -> Self {
        self.colour = Some(colour);
        self
    }

    pub fn dashed(mut self) -> Self {
        self.style = LineStyle::Dashed;
        self
    }
}

/// A line chart. Build with [`Chart::new`] and the setters, then [`Chart::render`] or
/// [`Chart::save_png`].
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub y_scale: YScale,
    pub width: u32,
    pub height: u32,
    pub series: Vec<Series>,
    /// Fixed x range; `None`: from the data, widened to nice tick values.
    pub x_range: Option<[f64; 2]>,
    /// Fixed y range; `None`: from the data, widened to nice tick values (or decades).
    pub y_range: Option<[f64; 2]>,
    pub background: [u8; 4],
}

const MIN_WIDTH: u32 = 240;
const MIN_HEIGHT: u32 = 160;
const AXIS_COLOUR: [u8; 4] = [40, 40, 40, 255];
const GRID_COLOUR: [u8; 4] = [225, 225, 225, 255];

impl Chart {
    /// An empty 960 x 540 chart on white with a linear y axis.
    pub fn new(title: &str) -> Self {
        Self {
            title: title.to_string(),
            x_label: String::new(),
            y_label: String::new(),
            y_scale: YScale::Linear,
            width: 960,
            height: 540,
            series: Vec::new(),
            x_range: None,
            y_range: None,
            background: [255, 255, 255, 255],
        }
    }

    pub fn x_label(mut self, label: &str) -> Self {
        self.x_label = label.to_string();
        self
    }

    pub fn y_label(mut self, label: &str) -> Self {
        self.y_label = label.to_string();
        self
    }

    pub fn log_y(mut self) -> Self {
        self.y_scale = YScale::Log10;
        self
    }

    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.width = width;
        self.height = height;
        self
    }

    pub fn with_series(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    /// The colour each series is drawn in (its own, or the palette's next).
    pub fn series_colours(&self) -> Vec<[u8; 3]> {
        self.series
            .iter()
            .enumerate()
            .map(|(i, s)| s.colour.unwrap_or(PALETTE[i % PALETTE.len()]))
            .collect()
    }

    /// The x and y axis ranges and tick positions the chart will use, in data units.
    pub fn axes(&self) -> Result<(Axis, Axis)> {
        let plottable = |p: &[f64; 2]| {
            p[0].is_finite() && p[1].is_finite() && (self.y_scale == YScale::Linear || p[1] > 0.0)
        };
        let points: Vec<[f64; 2]> = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().copied().filter(plottable))
            .collect();
        if points.is_empty() {
            return Err(RenderError::invalid(format!(
                "chart {:?} has no finite points to plot{}",
                self.title,
                if self.y_scale == YScale::Log10 {
                    " (a log axis also needs values > 0)"
                } else {
                    ""
                }
            )));
        }
        let extent = |k: usize| {
            points
                .iter()
                .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], p| {
                    [lo.min(p[k]), hi.max(p[k])]
                })
        };
        let x = match self.x_range {
            Some(range) => Axis::fixed_linear(range, "x")?,
            None => Axis::linear(extent(0)),
        };
        let y = match (self.y_range, self.y_scale) {
            (Some(range), YScale::Linear) => Axis::fixed_linear(range, "y")?,
            (Some(range), YScale::Log10) => Axis::fixed_log(range)?,
            (None, YScale::Linear) => Axis::linear(extent(1)),
            (None, YScale::Log10) => Axis::log(extent(1)),
        };
        Ok((x, y))
    }

    /// Draws the chart.
    pub fn render(&self) -> Result<RgbaImage> {
        if self.width < MIN_WIDTH || self.height < MIN_HEIGHT {
            return Err(RenderError::invalid(format!(
                "chart size {}x{} is below the minimum {MIN_WIDTH}x{MIN_HEIGHT}",
                self.width, self.height
            )));
        }
        if self.series.is_empty() {
            return Err(RenderError::invalid(format!(
                "chart {:?} has no series",
                self.title
            )));
        }
        let (x_axis, y_axis) = self.axes()?;
        let y_labels: Vec<String> = y_axis.ticks.iter().map(|&t| format_value(t)).collect();
        let layout = self.layout(&y_labels)?;
        let mut image = RgbaImage::new(self.width, self.height, self.background)?;
        self.draw_axes(&mut image, &layout, [&x_axis, &y_axis], &y_labels);
        let colours = self.series_colours();
        let stroke = (f64::from(self.width) / 480.0).clamp(1.0, 4.0);
        self.draw_series(
            &mut image,
            &layout.plot,
            [&x_axis, &y_axis],
            &colours,
            stroke,
        )?;
        self.draw_titles(&mut image, &layout);
        self.draw_legend(&mut image, &layout.plot, &colours, layout.scale, stroke);
        Ok(image)
    }

    /// Where the plot area goes once room is left for the title, tick and axis labels.
    fn layout(&self, y_labels: &[String]) -> Result<Layout> {
        let scale = if self.width >= 640 && self.height >= 360 {
            2
        } else {
            1
        };
        let line = i64::from(font::text_height(scale));
        let pad = 5 * i64::from(scale);
        let widest_y = y_labels
            .iter()
            .map(|l| i64::from(font::text_width(l, scale)))
            .max()
            .unwrap_or(0);
        let y_label_room = if self.y_label.is_empty() {
            0
        } else {
            line + pad
        };
        let left = pad + y_label_room + widest_y + pad;
        let top = if self.title.is_empty() {
            pad * 2
        } else {
            line + 3 * pad
        };
        let x_label_room = if self.x_label.is_empty() {
            0
        } else {
            line + pad
        };
        let bottom = line + 2 * pad + x_label_room;
        let right = 4 * pad;
        let plot = Rect {
            x: left,
            y: top,
            w: i64::from(self.width) - left - right,
            h: i64::from(self.height) - top - bottom,
        };
        if plot.w < 40 || plot.h < 40 {
            return Err(RenderError::invalid(format!(
                "chart {:?}: labels leave no room to plot at {}x{}",
                self.title, self.width, self.height
            )));
        }
        Ok(Layout {
            plot,
            scale,
            line,
            pad,
        })
    }

    /// Gridlines, ticks and their labels, and the plot's frame.
    fn draw_axes(
        &self,
        image: &mut RgbaImage,
        layout: &Layout,
        [x_axis, y_axis]: [&Axis; 2],
        y_labels: &[String],
    ) {
        let Layout {
            ref plot,
            scale,
            pad,
            ..
        } = *layout;
        for &t in &x_axis.ticks {
            let x = plot.x + x_axis.to_px(t, plot.w as f64, false).round() as i64;
            image.fill_rect(x, plot.y, 1, plot.h, GRID_COLOUR);
            image.fill_rect(x, plot.y + plot.h, 1, pad, AXIS_COLOUR);
            let label = format_value(t);
            let w = i64::from(font::text_width(&label, scale));
            let lx = (x - w / 2).clamp(0, i64::from(self.width) - w);
            font::draw_text(
                image,
                lx,
                plot.y + plot.h + pad + 2,
                &label,
                AXIS_COLOUR,
                scale,
            );
        }
        for (&t, label) in y_axis.ticks.iter().zip(y_labels) {
            let y = plot.y + y_axis.to_px(t, plot.h as f64, true).round() as i64;
            image.fill_rect(plot.x, y, plot.w, 1, GRID_COLOUR);
            image.fill_rect(plot.x - pad, y, pad, 1, AXIS_COLOUR);
            let w = i64::from(font::text_width(label, scale));
            let cap = i64::from(font::CAP_HEIGHT * scale);
            font::draw_text(
                image,
                plot.x - pad - 3 - w,
                y - cap / 2,
                label,
                AXIS_COLOUR,
                scale,
            );
        }
        image.stroke_rect(plot.x, plot.y, plot.w + 1, plot.h + 1, AXIS_COLOUR);
    }

    /// The series' lines, clipped to the plot area by drawing into a sub-image.
    fn draw_series(
        &self,
        image: &mut RgbaImage,
        plot: &Rect,
        [x_axis, y_axis]: [&Axis; 2],
        colours: &[[u8; 3]],
        stroke: f64,
    ) -> Result<()> {
        let mut area = RgbaImage::new(plot.w as u32, plot.h as u32, [0, 0, 0, 0])?;
        let (pw, ph) = (plot.w as f64, plot.h as f64);
        for (series, &colour) in self.series.iter().zip(colours) {
            let pts: Vec<[f64; 2]> = series
                .points
                .iter()
                .map(|&[x, y]| {
                    let ok = x.is_finite()
                        && y.is_finite()
                        && (self.y_scale == YScale::Linear || y > 0.0);
                    if ok {
                        [x_axis.to_px(x, pw, false), y_axis.to_px(y, ph, true)]
                    } else {
                        [f64::NAN, f64::NAN]
                    }
                })
                .collect();
            let dash = (series.style == LineStyle::Dashed).then_some((6.0 * stroke, 4.0 * stroke));
            if pts.len() == 1 {
                let [x, y] = pts[0];
                if x.is_finite() {
                    area.draw_polyline(
                        &[[x - stroke, y], [x + stroke, y]],
                        colour,
                        2.0 * stroke,
                        None,
                    );
                }
            } else {
                area.draw_polyline(&pts, colour, stroke, dash);
            }
        }
        composite(image, &area, plot.x, plot.y);
        Ok(())
    }

    /// The title above the plot and the axis labels below and beside it.
    fn draw_titles(&self, image: &mut RgbaImage, layout: &Layout) {
        let Layout {
            ref plot,
            scale,
            line,
            pad,
        } = *layout;
        if !self.title.is_empty() {
            let w = i64::from(font::text_width(&self.title, scale));
            font::draw_text(
                image,
                (i64::from(self.width) - w) / 2,
                pad + pad / 2,
                &self.title,
                AXIS_COLOUR,
                scale,
            );
        }
        if !self.x_label.is_empty() {
            let w = i64::from(font::text_width(&self.x_label, scale));
            font::draw_text(
                image,
                plot.x + (plot.w - w) / 2,
                i64::from(self.height) - line - pad / 2,
                &self.x_label,
                AXIS_COLOUR,
                scale,
            );
        }
        if !self.y_label.is_empty() {
            let length = i64::from(font::text_width(&self.y_label, scale));
            font::draw_text_vertical(
                image,
                pad,
                plot.y + (plot.h - length) / 2,
                &self.y_label,
                AXIS_COLOUR,
                scale,
            );
        }
    }

    /// Renders and writes the chart as PNG, atomically.
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<()> {
        self.render()?.save_png(path)
    }

    fn draw_legend(
        &self,
        image: &mut RgbaImage,
        plot: &Rect,
        colours: &[[u8; 3]],
        scale: u32,
        stroke: f64,
    ) {
        let labelled: Vec<(usize, &Series)> = self
            .series
            .iter()
            .enumerate()
            .filter(|(_, s)| !s.label.is_empty())
            .collect();
        if labelled.is_empty() {
            return;
        }
        let s = i64::from(scale);
        let line = i64::from(font::text_height(scale)) + 3 * s;
        let swatch = 14 * s;
        let widest = labelled
            .iter()
            .map(|(_, se)| i64::from(font::text_width(&se.label, scale)))
            .max()
            .unwrap_or(0);
        let w = 4 * s + swatch + 4 * s + widest + 4 * s;
        let h = 3 * s + line * labelled.len() as i64;
        let x = plot.x + plot.w - w - 6 * s;
        let y = plot.y + 6 * s;
        // Opaque box: the legend must stay legible over curves and gridlines.
        image.fill_rect(x, y, w, h, [255, 255, 255, 255]);
        image.stroke_rect(x, y, w, h, [170, 170, 170, 255]);
        for (row, (i, series)) in labelled.iter().enumerate() {
            let ly = y + 3 * s + row as i64 * line;
            let mid = (ly + i64::from(font::CAP_HEIGHT * scale) / 2) as f64 + 0.5;
            let sx = (x + 4 * s) as f64;
            let dash = (series.style == LineStyle::Dashed).then_some((4.0 * stroke, 3.0 * stroke));
            image.draw_polyline(
                &[[sx, mid], [sx + swatch as f64, mid]],
                colours[*i],
                stroke,
                dash,
            );
            font::draw_text(
                image,
                x + 8 * s + swatch,
                ly,
                &series.label,
                AXIS_COLOUR,
                scale,
            );
        }
    }
}

struct Rect {
    x: i64,
    y: i64,
    w: i64,
    h: i64,
}

/// A chart's plot area and the text metrics it was laid out with.
struct Layout {
    plot: Rect,
    /// Font scale (1 or 2).
    scale: u32,
    /// Text line height, pixels.
    line: i64,
    pad: i64,
}

/// Alpha-composites `layer` (straight alpha) over `image` at (`x`, `y`).
fn composite(image: &mut RgbaImage, layer: &RgbaImage, x: i64, y: i64) {
    for ly in 0..layer.height() {
        for lx in 0..layer.width() {
            let [r, g, b, a] = layer.pixel(lx, ly);
            if a > 0 {
                image.blend_pixel(
                    x + i64::from(lx),
                    y + i64::from(ly),
                    [r, g, b],
                    f32::from(a) / 255.0,
                );
            }
        }
    }
}

/// One axis: its range in data units and where ticks go.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub min: f64,
    pub max: f64,
    pub ticks: Vec<f64>,
    pub log: bool,
}

/// Ticks wanted on a linear axis; the actual count lands within about 4 to 10.
const TARGET_TICKS: usize = 6;

impl Axis {
    fn transform(&self, v: f64) -> f64 {
        if self.log { v.log10() } else { v }
    }

    /// Pixel offset of `v` along an axis `len_px` long, from its low end (from its high
    /// end when `flip`, as y runs down an image).
    fn to_px(&self, v: f64, len_px: f64, flip: bool) -> f64 {
        let t = (self.transform(v) - self.transform(self.min))
            / (self.transform(self.max) - self.transform(self.min));
        if flip { len_px * (1.0 - t) } else { len_px * t }
    }

    /// A linear axis covering `[lo, hi]`, widened to the enclosing nice ticks.
    fn linear([lo, hi]: [f64; 2]) -> Self {
        let (lo, hi) = widen_degenerate(lo, hi);
        let step = nice_step(lo, hi, TARGET_TICKS);
        let min = (lo / step).floor() * step;
        let max = (hi / step).ceil() * step;
        Self {
            min,
            max,
            ticks: ticks_in(min, max, step),
            log: false,
        }
    }

    fn fixed_linear([lo, hi]: [f64; 2], which: &str) -> Result<Self> {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(RenderError::invalid(format!(
                "fixed {which} range [{lo}, {hi}] must be finite with min < max"
            )));
        }
        Ok(Self {
            min: lo,
            max: hi,
            ticks: nice_ticks(lo, hi, TARGET_TICKS),
            log: false,
        })
    }

    /// A log axis covering `[lo, hi]` (both > 0), widened to whole decades.
    fn log([lo, hi]: [f64; 2]) -> Self {
        let d0 = lo.log10().floor();
        let d1 = hi.log10().ceil().max(d0 + 1.0);
        let (min, max) = (10f64.powf(d0), 10f64.powf(d1));
        Self {
            min,
            max,
            ticks: log_ticks(min, max),
            log: true,
        }
    }

    fn fixed_log([lo, hi]: [f64; 2]) -> Result<Self> {
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo < hi) {
            return Err(RenderError::invalid(format!(
                "fixed log y range [{lo}, {hi}] must be finite with 0 < min < max"
            )));
        }
        Ok(Self {
            min: lo,
            max: hi,
            ticks: log_ticks(lo, hi),
            log: true,
        })
    }
}

fn widen_degenerate(lo: f64, hi: f64) -> (f64, f64) {
    if hi > lo {
        (lo, hi)
    } else {
        let half = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        (lo - half, hi + half)
    }
}

/// A step of 1, 2 or 5 times a power of ten that splits `[lo, hi]` into about `target`
/// intervals.
pub fn nice_step(lo: f64, hi: f64, target: usize) -> f64 {
    let (lo, hi) = widen_degenerate(lo, hi);
    let raw = (hi - lo) / target.max(1) as f64;
    let magnitude = 10f64.powf(raw.log10().floor());
    let residual = raw / magnitude;
    let nice = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .find(|&n| n >= residual - 1e-9)
        .unwrap_or(10.0);
    nice * magnitude
}

/// Nice tick values inside `[lo, hi]`: multiples of [`nice_step`].
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    let (lo, hi) = widen_degenerate(lo, hi);
    let step = nice_step(lo, hi, target);
    ticks_in(lo, hi, step)
}

fn ticks_in(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last)
        .map(|k| {
            let v = k as f64 * step;
            // Snap away floating-point dust so labels read "0.3", not "0.30000000000000004".
            if v.abs() < step * 1e-9 { 0.0 } else { v }
        })
        .collect()
}

/// Ticks for a log axis on `[lo, hi]`: powers of ten (every k-th decade when there are
/// many), plus 2x and 5x when the range spans less than two decades.
pub fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let d0 = (lo.log10() - 1e-9).ceil() as i32;
    let d1 = (hi.log10() + 1e-9).floor() as i32;
    let decades = (d1 - d0).max(0);
    let every = (decades / 8 + 1).max(1);
    let mut ticks: Vec<f64> = (d0..=d1)
        .filter(|d| (d - d0) % every == 0)
        .map(|d| 10f64.powi(d))
        .collect();
    if hi / lo < 100.0 {
        for d in (d0 - 1)..=d1 {
            for m in [2.0, 5.0] {
                let v = m * 10f64.powi(d);
                if v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9) {
                    ticks.push(v);
                }
            }
        }
        ticks.sort_by(f64::total_cmp);
    }
    ticks
}
