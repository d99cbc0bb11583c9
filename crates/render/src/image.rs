//! [`RgbaImage`]: the RGBA8 frame buffer every picture in this crate is drawn into, with
//! the few 2-D primitives the charts and legends need (filled rectangles, alpha blending,
//! anti-aliased polylines) and an atomic PNG writer.

use std::io::Write;
use std::path::Path;

use crate::error::{RenderError, Result};
use hava_io::atomic::write_atomically;

/// Largest accepted side in pixels; keeps a typo (or a wrapped negative number) from
/// asking for gigabytes.
pub const MAX_IMAGE_SIDE: u32 = 16_384;

/// An 8-bit RGBA image, rows top to bottom, 4 bytes per pixel, not premultiplied.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbaImage {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl RgbaImage {
    /// An image filled with `fill`. Error when a side is 0 or above [`MAX_IMAGE_SIDE`].
    pub fn new(width: u32, height: u32, fill: [u8; 4]) -> Result<Self> {
        check_size(width, height)?;
        let data = fill.repeat(width as usize * height as usize);
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Wraps existing RGBA bytes; error when the length is not `width * height * 4`.
    pub fn from_bytes(width: u32, height: u32, data: Vec<u8>) -> Result<Self> {
        check_size(width, height)?;
        let expected = width as usize * height as usize * 4;
        if data.len() != expected {
            return Err(RenderError::invalid(format!(
                "{width}x{height} RGBA image needs {expected} bytes, got {}",
                data.len()
            )));
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// The pixels, row-major RGBA8 (what ffmpeg's `-pix_fmt rgba` reads).
    pub fn as_bytes(&self) -> &[u8] {
        &self.data
    }

    pub fn into_bytes(self) -> Vec<u8> {
        self.data
    }

    pub(crate) fn bytes_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    /// The pixel at (`x`, `y`); panics when outside the image (a programming error).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside image"
        );
        let i = (y as usize * self.width as usize + x as usize) * 4;
        [
            self.data[i],
            self.data[i + 1],
            self.data[i + 2],
            self.data[i + 3],
        ]
    }

    /// Sets a pixel; coordinates outside the image are ignored (drawing clips).
    pub fn set_pixel(&mut self, x: i64, y: i64, colour: [u8; 4]) {
        if let Some(i) = self.index(x, y) {
            self.data[i..i + 4].copy_from_slice(&colour);
        }
    }

    /// Blends `colour` over the pixel with opacity `alpha` in [0, 1]; clips.
    pub fn blend_pixel(&mut self, x: i64, y: i64, colour: [u8; 3], alpha: f32) {
        let Some(i) = self.index(x, y) else { return };
        let a = alpha.clamp(0.0, 1.0);
        for (channel, &new) in self.data[i..i + 3].iter_mut().zip(&colour) {
            let old = f32::from(*channel);
            *channel = (old + (f32::from(new) - old) * a).round() as u8;
        }
        let old_alpha = f32::from(self.data[i + 3]);
        self.data[i + 3] = (old_alpha + (255.0 - old_alpha) * a).round() as u8;
    }

    /// Fills the rectangle `[x, x + w) x [y, y + h)`, clipped to the image.
    pub fn fill_rect(&mut self, x: i64, y: i64, w: i64, h: i64, colour: [u8; 4]) {
        let x0 = x.max(0);
        let y0 = y.max(0);
        let x1 = (x + w).min(i64::from(self.width));
        let y1 = (y + h).min(i64::from(self.height));
        for yy in y0..y1 {
            for xx in x0..x1 {
                self.set_pixel(xx, yy, colour);
            }
        }
    }

    /// Draws a one-pixel rectangle outline.
    pub fn stroke_rect(&mut self, x: i64, y: i64, w: i64, h: i64, colour: [u8; 4]) {
        self.fill_rect(x, y, w, 1, colour);
        self.fill_rect(x, y + h - 1, w, 1, colour);
        self.fill_rect(x, y, 1, h, colour);
        self.fill_rect(x + w - 1, y, 1, h, colour);
    }

    /// Copies `other` with its top-left corner at (`x`, `y`), clipped.
    pub fn blit(&mut self, other: &RgbaImage, x: i64, y: i64) {
        for oy in 0..other.height {
            for ox in 0..other.width {
                self.set_pixel(x + i64::from(ox), y + i64::from(oy), other.pixel(ox, oy));
            }
        }
    }

    /// Draws an anti-aliased polyline of the given stroke `width` in pixels. Points are
    /// (x, y) in pixel coordinates (pixel centres at .5); a non-finite point breaks the
    /// line. Coverage is accumulated per pixel as the maximum over segments, then blended
    /// once, so joints do not darken where segments overlap. With `dash` = Some((on,
    /// off)) the line is dashed with that pattern length in pixels along the path.
    pub fn draw_polyline(
        &mut self,
        points: &[[f64; 2]],
        colour: [u8; 3],
        width: f64,
        dash: Option<(f64, f64)>,
    ) {
        let mut coverage = CoverageMask::default();
        let half = width.max(0.5) / 2.0;
        let mut travelled = 0.0;
        for pair in points.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            if !(a.iter().chain(b.iter()).all(|v| v.is_finite())) {
                continue;
            }
            let length = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            match dash {
                None => coverage.add_segment(a, b, half, self.width, self.height),
                Some((on, off)) => {
                    let period = (on + off).max(1.0);
                    let mut s = 0.0;
                    while s < length {
                        let phase = (travelled + s) % period;
                        let step = if phase < on {
                            on - phase
                        } else {
                            period - phase
                        };
                        let e = (s + step).min(length);
                        if phase < on {
                            let t0 = s / length;
                            let t1 = e / length;
                            let p = |t: f64| [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t];
                            coverage.add_segment(p(t0), p(t1), half, self.width, self.height);
                        }
                        s = e;
                    }
                }
            }
            travelled += length;
        }
        coverage.blend_into(self, colour);
    }

    /// Encodes the image as PNG bytes.
    pub fn encode_png(&self) -> Vec<u8> {
        let mut bytes = Vec::new();
        // Writing into a Vec cannot fail, and the buffer size matches the header.
        self.write_png_to(&mut bytes)
            .expect("PNG encoding into memory of a consistent image");
        bytes
    }

    /// Writes the image as a PNG file, atomically.
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        write_atomically(path, |w| {
            self.write_png_to(w)
                .map_err(|e| std::io::Error::other(format!("PNG encoding failed: {e}")))
        })
        .map_err(|source| RenderError::io(path, source))
    }

    fn write_png_to(&self, w: impl Write) -> std::result::Result<(), png::EncodingError> {
        let mut encoder = png::Encoder::new(w, self.width, self.height);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(&self.data)?;
        writer.finish()
    }

    fn index(&self, x: i64, y: i64) -> Option<usize> {
        if x < 0 || y < 0 || x >= i64::from(self.width) || y >= i64::from(self.height) {
            return None;
        }
        Some((y as usize * self.width as usize + x as usize) * 4)
    }
}

pub(crate) fn check_size(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 || width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(RenderError::invalid(format!(
            "image size {width}x{height} is outside 1..={MAX_IMAGE_SIDE} pixels per side"
        )));
    }
    Ok(())
}

/// Sparse per-pixel coverage of one stroke (pixel index -> coverage in [0, 1]).
#[derive(Default)]
struct CoverageMask {
    cells: std::collections::BTreeMap<(u32, u32), f32>,
}

impl CoverageMask {
    /// Coverage of a capsule of radius `half` around segment `a`-`b`, approximated by
    /// the distance of each pixel centre to the segment with a one-pixel soft edge.
    fn add_segment(&mut self, a: [f64; 2], b: [f64; 2], half: f64, width: u32, height: u32) {
        let pad = half + 1.0;
        let x0 = (a[0].min(b[0]) - pad).floor().max(0.0);
        let x1 = (a[0].max(b[0]) + pad).ceil().min(f64::from(width) - 1.0);
        let y0 = (a[1].min(b[1]) - pad).floor().max(0.0);
        let y1 = (a[1].max(b[1]) + pad).ceil().min(f64::from(height) - 1.0);
        if x0 > x1 || y0 > y1 {
            return;
        }
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dy * dy;
        for y in y0 as u32..=y1 as u32 {
            for x in x0 as u32..=x1 as u32 {
                let (px, py) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
                let t = if len2 > 0.0 {
                    (((px - a[0]) * dx + (py - a[1]) * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (cx, cy) = (a[0] + t * dx, a[1] + t * dy);
                let dist = ((px - cx).powi(2) + (py - cy).powi(2)).sqrt();
                let c = (half + 0.5 - dist).clamp(0.0, 1.0) as f32;
                if c > 0.0 {
                    let cell = self.cells.entry((y, x)).or_insert(0.0);
                    *cell = cell.max(c);
                }
            }
        }
    }

    fn blend_into(&self, image: &mut RgbaImage, colour: [u8; 3]) {
        for (&(y, x), &c) in &self.cells {
            image.blend_pixel(i64::from(x), i64::from(y), colour, c);
        }
    }
}
