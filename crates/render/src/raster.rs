//! The CPU rasteriser: triangles with a z-buffer under a perspective camera, smooth
//! per-pixel interpolated normals (perspective-correct) lit by a key light, a fill light,
//! ambient and a little Blinn-Phong specular, optional per-vertex scalars through a
//! [`ColourScale`], back faces drawn dark (so mouth and eye openings read as holes, not
//! stretched skin), and anti-aliasing by supersampling.
//!
//! The camera is framed once from the template's bounding box ([`Camera::framing`]) and
//! then stays put, so head motion shows as motion. Work is split into horizontal bands
//! rendered in parallel; every pixel is decided by one band in triangle order, so the
//! output is the same bytes whatever the thread count.

use hava_mesh::{BoundingBox, Mesh, geometry::vertex_normals};
use rayon::prelude::*;

use crate::colormap::ColourScale;
use crate::error::{RenderError, Result};
use crate::image::{RgbaImage, check_size};

/// Where the camera looks from, relative to the template's front view (+z towards the
/// viewer, +y up, as FLAME and most head meshes are modelled).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraOptions {
    /// Rotation of the camera about the vertical axis, degrees; positive moves the camera
    /// towards +x (the subject's left side for FLAME), i.e. shows that side.
    pub yaw_deg: f32,
    /// Elevation of the camera, degrees; positive looks down on the head. Clamped to
    /// +-89 so "up" stays defined.
    pub pitch_deg: f32,
    /// Vertical field of view, degrees (narrow, like a portrait lens, keeps faces
    /// undistorted).
    pub fov_y_deg: f32,
    /// Fraction of the image kept free on each side of the framed bounding box.
    pub margin: f32,
}

impl Default for CameraOptions {
    fn default() -> Self {
        Self {
            yaw_deg: 0.0,
            pitch_deg: 0.0,
            fov_y_deg: 20.0,
            margin: 0.06,
        }
    }
}

/// A perspective camera: pinhole at `eye`, looking along `-back`, image `width` x
/// `height` pixels with the principal point at the centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    eye: [f32; 3],
    right: [f32; 3],
    up: [f32; 3],
    back: [f32; 3],
    focal_px: f32,
    width: u32,
    height: u32,
    near: f32,
}

impl Camera {
    /// A camera that sees the whole of `bbox` from the direction in `options`, as tightly
    /// as the margin allows: the distance is the smallest at which all eight corners
    /// project inside the image shrunk by the margin.
    pub fn framing(
        bbox: &BoundingBox,
        options: &CameraOptions,
        width: u32,
        height: u32,
    ) -> Result<Self> {
        check_size(width, height)?;
        let CameraOptions {
            yaw_deg,
            pitch_deg,
            fov_y_deg,
            margin,
        } = *options;
        if !(yaw_deg.is_finite() && pitch_deg.is_finite()) {
            return Err(RenderError::invalid(format!(
                "camera yaw {yaw_deg} and pitch {pitch_deg} must be finite"
            )));
        }
        if !(1.0..=150.0).contains(&fov_y_deg) {
            return Err(RenderError::invalid(format!(
                "camera field of view {fov_y_deg} degrees is outside 1..=150"
            )));
        }
        if !(0.0..0.45).contains(&margin) {
            return Err(RenderError::invalid(format!(
                "camera margin {margin} is outside [0, 0.45)"
            )));
        }
        let diagonal = bbox.diagonal() as f32;
        if !(diagonal.is_finite() && diagonal > 0.0) {
            return Err(RenderError::invalid(format!(
                "cannot frame a bounding box of diagonal {diagonal} (empty or a single point)"
            )));
        }
        let yaw = yaw_deg.to_radians();
        let pitch = pitch_deg.clamp(-89.0, 89.0).to_radians();
        let back = [
            yaw.sin() * pitch.cos(),
            pitch.sin(),
            yaw.cos() * pitch.cos(),
        ];
        let right = normalise(cross([0.0, 1.0, 0.0], back));
        let up = cross(back, right);
        let focal_px = 0.5 * height as f32 / (0.5 * fov_y_deg.to_radians()).tan();
        let half_w = 0.5 * width as f32 * (1.0 - 2.0 * margin);
        let half_h = 0.5 * height as f32 * (1.0 - 2.0 * margin);
        let centre = bbox.centre();
        let mut distance = 0f32;
        for corner in 0..8 {
            let q = [0, 1, 2].map(|k| {
                if corner >> k & 1 == 1 {
                    bbox.max[k]
                } else {
                    bbox.min[k]
                }
            });
            let rel = sub(q, centre);
            let (x, y, z) = (dot(rel, right), dot(rel, up), dot(rel, back));
            // Projected offset f * x / (d - z) must stay within the half extent.
            let need = z + (focal_px * x.abs() / half_w).max(focal_px * y.abs() / half_h);
            distance = distance.max(need).max(z + 0.05 * diagonal);
        }
        Ok(Self {
            eye: [0, 1, 2].map(|k| centre[k] + distance * back[k]),
            right,
            up,
            back,
            focal_px,
            width,
            height,
            // Geometry closer than this is culled rather than clipped (see `render`).
            near: 0.01 * diagonal,
        })
    }

    pub fn eye(&self) -> [f32; 3] {
        self.eye
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// `p` in camera coordinates: x right, y up, and the depth in front of the camera.
    pub fn to_camera(&self, p: [f32; 3]) -> [f32; 3] {
        let rel = sub(p, self.eye);
        [
            dot(rel, self.right),
            dot(rel, self.up),
            -dot(rel, self.back),
        ]
    }

    /// Pixel coordinates of `p` (x right, y down, pixel centres at .5), `None` when
    /// it is not in front of the near plane.
    pub fn project(&self, p: [f32; 3]) -> Option<[f32; 2]> {
        let [x, y, depth] = self.to_camera(p);
        (depth > self.near).then(|| {
            [
                0.5 * self.width as f32 + self.focal_px * x / depth,
                0.5 * self.height as f32 - self.focal_px * y / depth,
            ]
        })
    }

    /// The same camera for an image `factor` times larger in each direction.
    fn scaled(&self, factor: u32) -> Self {
        Self {
            focal_px: self.focal_px * factor as f32,
            width: self.width * factor,
            height: self.height * factor,
            ..*self
        }
    }
}

/// Rendering settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    pub camera: CameraOptions,
    pub background: [u8; 4],
    /// Samples per pixel along each axis (1 = no anti-aliasing, 2 = 4 samples); 1..=4.
    pub supersample: u32,
    /// Colour of the outside of the surface when no scalars are given.
    pub surface_colour: [u8; 3],
    /// Colour of back faces (the inside of the mouth and eye openings), before shading.
    pub inside_colour: [u8; 3],
    /// Which winding faces the viewer on the outside of the surface.
    pub front_faces: FrontFaces,
}

/// Which triangle winding is the outside of the surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrontFaces {
    /// Decided from the template: outward normals point away from its centroid on any
    /// roughly star-shaped surface such as a head, open or closed.
    #[default]
    Auto,
    /// Counter-clockwise seen from outside (OBJ / PLY / glTF convention; FLAME).
    CounterClockwise,
    Clockwise,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            width: 512,
            height: 512,
            camera: CameraOptions::default(),
            background: [38, 40, 46, 255],
            supersample: 2,
            surface_colour: [196, 190, 186],
            inside_colour: [56, 26, 28],
            front_faces: FrontFaces::Auto,
        }
    }
}

/// A rasteriser bound to one template topology and one fixed camera.
#[derive(Debug, Clone)]
pub struct Renderer {
    options: RenderOptions,
    camera: Camera,
    faces: Vec<[u32; 3]>,
    num_vertices: usize,
    /// Base colour per vertex (sRGB), in place of `surface_colour` when set.
    vertex_colours: Option<Vec<[u8; 3]>>,
    /// True when the template's faces wind clockwise seen from outside; normals and
    /// facing are then flipped so "front" means outside.
    flip_winding: bool,
}

/// Light set-up in camera coordinates (x right, y up, z towards the viewer).
const AMBIENT: f32 = 0.16;
const KEY_INTENSITY: f32 = 0.72;
const FILL_INTENSITY: f32 = 0.22;
const SPECULAR: f32 = 0.16;
const SHININESS: i32 = 32;

struct Lights {
    key: [f32; 3],
    fill: [f32; 3],
    half: [f32; 3],
}

fn lights() -> Lights {
    let key = normalise([-0.35, 0.45, 1.0]);
    let fill = normalise([0.65, 0.05, 0.75]);
    Lights {
        key,
        fill,
        half: normalise([key[0], key[1], key[2] + 1.0]),
    }
}

/// A triangle after projection, in supersampled pixel coordinates.
struct ScreenTriangle {
    vertices: [u32; 3],
    x: [f32; 3],
    y: [f32; 3],
    inv_depth: [f32; 3],
    inv_area: f32,
    back: bool,
    rows: (u32, u32),
    cols: (u32, u32),
}

const BAND_ROWS: u32 = 32;

impl Renderer {
    /// A renderer for meshes with `template`'s topology; the camera is framed on the
    /// template's bounding box and never moves afterwards.
    pub fn new(template: &Mesh, options: RenderOptions) -> Result<Self> {
        let bbox = template
            .bounding_box()
            .ok_or_else(|| RenderError::invalid("template mesh has no vertices"))?;
        Self::framed_on(template, options, &bbox)
    }

    /// As [`Renderer::new`], with the camera framed on `bbox` (a part of the template,
    /// such as a head's face, rather than all of it).
    pub fn framed_on(template: &Mesh, options: RenderOptions, bbox: &BoundingBox) -> Result<Self> {
        template
            .validate()
            .map_err(|e| RenderError::invalid(format!("template mesh: {e}")))?;
        if template.faces.is_empty() {
            return Err(RenderError::invalid("template mesh has no faces to render"));
        }
        if !(1..=4).contains(&options.supersample) {
            return Err(RenderError::invalid(format!(
                "supersample factor {} is outside 1..=4",
                options.supersample
            )));
        }
        check_size(
            options.width.saturating_mul(options.supersample),
            options.height.saturating_mul(options.supersample),
        )?;
        let camera = Camera::framing(bbox, &options.camera, options.width, options.height)?;
        Ok(Self {
            flip_winding: match options.front_faces {
                FrontFaces::Auto => winds_clockwise(&template.vertices, &template.faces),
                FrontFaces::CounterClockwise => false,
                FrontFaces::Clockwise => true,
            },
            options,
            camera,
            faces: template.faces.clone(),
            num_vertices: template.vertices.len(),
            vertex_colours: None,
        })
    }

    /// Paints the surface with one base colour per vertex (interpolated across each
    /// triangle) instead of the options' surface colour.
    pub fn with_vertex_colours(mut self, colours: Vec<[u8; 3]>) -> Result<Self> {
        if colours.len() != self.num_vertices {
            return Err(RenderError::invalid(format!(
                "{} vertex colours for a mesh of {} vertices",
                colours.len(),
                self.num_vertices
            )));
        }
        self.vertex_colours = Some(colours);
        Ok(self)
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    pub fn options(&self) -> &RenderOptions {
        &self.options
    }

    pub fn num_vertices(&self) -> usize {
        self.num_vertices
    }

    /// Renders the surface in the plain surface colour.
    pub fn render(&self, vertices: &[[f32; 3]]) -> Result<RgbaImage> {
        self.rasterise(vertices, None)
    }

    /// Renders the surface coloured by one scalar per vertex through `scale`
    /// (interpolated per pixel, then mapped; non-finite values show as grey).
    pub fn render_scalars(
        &self,
        vertices: &[[f32; 3]],
        values: &[f32],
        scale: &ColourScale,
    ) -> Result<RgbaImage> {
        if values.len() != self.num_vertices {
            return Err(RenderError::invalid(format!(
                "{} scalar values for a mesh of {} vertices",
                values.len(),
                self.num_vertices
            )));
        }
        self.rasterise(vertices, Some((values, scale)))
    }

    fn rasterise(
        &self,
        vertices: &[[f32; 3]],
        scalars: Option<(&[f32], &ColourScale)>,
    ) -> Result<RgbaImage> {
        if vertices.len() != self.num_vertices {
            return Err(RenderError::invalid(format!(
                "{} vertices given to a renderer for a mesh of {} vertices",
                vertices.len(),
                self.num_vertices
            )));
        }
        if let Some(i) = vertices
            .iter()
            .position(|p| p.iter().any(|c| !c.is_finite()))
        {
            return Err(RenderError::invalid(format!(
                "vertex {i} has a non-finite coordinate {:?}",
                vertices[i]
            )));
        }
        let s = self.options.supersample;
        let camera = self.camera.scaled(s);
        let (width, height) = (camera.width, camera.height);

        let sign = if self.flip_winding { -1.0 } else { 1.0 };
        let normals: Vec<[f32; 3]> = vertex_normals(vertices, &self.faces)
            .into_iter()
            .map(|n| {
                let n = n.map(|c| c * sign);
                [dot(n, camera.right), dot(n, camera.up), dot(n, camera.back)]
            })
            .collect();
        let projected: Vec<Option<([f32; 2], f32)>> = vertices
            .iter()
            .map(|&p| {
                let depth = camera.to_camera(p)[2];
                camera.project(p).map(|xy| (xy, 1.0 / depth))
            })
            .collect();
        let triangles = self.setup_triangles(&projected, width, height);

        let band_count = height.div_ceil(BAND_ROWS) as usize;
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); band_count];
        for (t, tri) in triangles.iter().enumerate() {
            for band in (tri.rows.0 / BAND_ROWS)..=(tri.rows.1 / BAND_ROWS) {
                bins[band as usize].push(t as u32);
            }
        }

        let lights = lights();
        let mut samples = vec![0u8; width as usize * height as usize * 4];
        let band_bytes = (BAND_ROWS * width * 4) as usize;
        samples
            .par_chunks_mut(band_bytes)
            .zip(bins.par_iter())
            .enumerate()
            .for_each(|(band, (pixels, bin))| {
                let y0 = band as u32 * BAND_ROWS;
                let rows = (pixels.len() / (width as usize * 4)) as u32;
                let shading = Shading {
                    triangles: &triangles,
                    normals: &normals,
                    scalars,
                    colours: self.vertex_colours.as_deref(),
                    options: &self.options,
                    lights: &lights,
                };
                render_band(pixels, y0, rows, width, bin, &shading);
            });

        let mut image = RgbaImage::new(self.options.width, self.options.height, [0; 4])?;
        downsample(&samples, width, s, image.bytes_mut());
        Ok(image)
    }

    fn setup_triangles(
        &self,
        projected: &[Option<([f32; 2], f32)>],
        width: u32,
        height: u32,
    ) -> Vec<ScreenTriangle> {
        let mut out = Vec::with_capacity(self.faces.len());
        for &face in &self.faces {
            // Triangles reaching behind the near plane are dropped, not clipped: the
            // camera is framed around the head, so this only happens to geometry pushed
            // absurdly far towards the lens.
            let Some(p) = face
                .iter()
                .map(|&v| projected[v as usize])
                .collect::<Option<Vec<_>>>()
            else {
                continue;
            };
            let x = [p[0].0[0], p[1].0[0], p[2].0[0]];
            let y = [p[0].0[1], p[1].0[1], p[2].0[1]];
            let area = (x[1] - x[0]) * (y[2] - y[0]) - (y[1] - y[0]) * (x[2] - x[0]);
            if area == 0.0 || !area.is_finite() {
                continue;
            }
            let min_x = x.iter().copied().fold(f32::INFINITY, f32::min);
            let max_x = x.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let min_y = y.iter().copied().fold(f32::INFINITY, f32::min);
            let max_y = y.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            // Pixel centres at .5: pixel i is covered only if i + 0.5 lies in range.
            let col0 = (min_x - 0.5).ceil().max(0.0);
            let col1 = (max_x - 0.5).floor().min(width as f32 - 1.0);
            let row0 = (min_y - 0.5).ceil().max(0.0);
            let row1 = (max_y - 0.5).floor().min(height as f32 - 1.0);
            if col0 > col1 || row0 > row1 {
                continue;
            }
            // With y pointing down, counter-clockwise (seen from outside) has negative area.
            let clockwise_on_screen = area > 0.0;
            out.push(ScreenTriangle {
                vertices: face,
                x,
                y,
                inv_depth: [p[0].1, p[1].1, p[2].1],
                inv_area: 1.0 / area,
                back: clockwise_on_screen != self.flip_winding,
                rows: (row0 as u32, row1 as u32),
                cols: (col0 as u32, col1 as u32),
            });
        }
        out
    }
}

struct Shading<'a> {
    triangles: &'a [ScreenTriangle],
    normals: &'a [[f32; 3]],
    scalars: Option<(&'a [f32], &'a ColourScale)>,
    colours: Option<&'a [[u8; 3]]>,
    options: &'a RenderOptions,
    lights: &'a Lights,
}

/// Rasterises the triangles of one band into a local z-buffer (nearest wins, ties go
/// to the earlier triangle), then shades each covered pixel once.
fn render_band(pixels: &mut [u8], y0: u32, rows: u32, width: u32, bin: &[u32], shading: &Shading) {
    let n = (rows * width) as usize;
    let mut depth = vec![0f32; n];
    let mut owner = vec![u32::MAX; n];
    let mut weights = vec![[0f32; 2]; n];
    for &t_id in bin {
        let tri = &shading.triangles[t_id as usize];
        let row0 = tri.rows.0.max(y0);
        let row1 = tri.rows.1.min(y0 + rows - 1);
        let [x0, x1, x2] = tri.x;
        let [ya, yb, yc] = tri.y;
        // Barycentric derivatives along x: each l_i is linear in the pixel position.
        let d0 = -(yc - yb) * tri.inv_area;
        let d1 = -(ya - yc) * tri.inv_area;
        let d2 = -d0 - d1;
        for row in row0..=row1 {
            let py = row as f32 + 0.5;
            let px0 = tri.cols.0 as f32 + 0.5;
            let l0_start = ((x2 - x1) * (py - yb) - (yc - yb) * (px0 - x1)) * tri.inv_area;
            let l1_start = ((x0 - x2) * (py - yc) - (ya - yc) * (px0 - x2)) * tri.inv_area;
            let l2_start = 1.0 - l0_start - l1_start;
            // Columns where all three are >= 0, widened by a pixel against rounding;
            // the exact test below decides.
            let (mut lo, mut hi) = (0f32, (tri.cols.1 - tri.cols.0) as f32);
            for (l, d) in [(l0_start, d0), (l1_start, d1), (l2_start, d2)] {
                if d > 0.0 {
                    lo = lo.max(-l / d - 1.0);
                } else if d < 0.0 {
                    hi = hi.min(-l / d + 1.0);
                } else if l < 0.0 {
                    hi = -1.0;
                }
            }
            if lo > hi {
                continue;
            }
            let (first, last) = (lo.ceil().max(0.0) as u32, hi.floor() as u32);
            let row_base = ((row - y0) * width) as usize;
            for step in first..=last {
                let t = step as f32;
                let l0 = l0_start + d0 * t;
                let l1 = l1_start + d1 * t;
                let l2 = 1.0 - l0 - l1;
                if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                    continue;
                }
                let w = [
                    l0 * tri.inv_depth[0],
                    l1 * tri.inv_depth[1],
                    l2 * tri.inv_depth[2],
                ];
                let inv_depth = w[0] + w[1] + w[2];
                let i = row_base + (tri.cols.0 + step) as usize;
                if inv_depth > depth[i] {
                    depth[i] = inv_depth;
                    owner[i] = t_id;
                    weights[i] = [w[0] / inv_depth, w[1] / inv_depth];
                }
            }
        }
    }
    for i in 0..n {
        let rgba = if owner[i] == u32::MAX {
            shading.options.background
        } else {
            shade(&shading.triangles[owner[i] as usize], weights[i], shading)
        };
        pixels[i * 4..i * 4 + 4].copy_from_slice(&rgba);
    }
}

fn shade(tri: &ScreenTriangle, [w0, w1]: [f32; 2], shading: &Shading) -> [u8; 4] {
    let w = [w0, w1, 1.0 - w0 - w1];
    let [a, b, c] = tri.vertices.map(|v| v as usize);
    let mut n = [0, 1, 2].map(|k| {
        w[0] * shading.normals[a][k] + w[1] * shading.normals[b][k] + w[2] * shading.normals[c][k]
    });
    if tri.back {
        n = n.map(|v| -v);
    }
    let len = dot(n, n).sqrt();
    let n = if len > 1e-12 {
        n.map(|v| v / len)
    } else {
        [0.0, 0.0, 1.0]
    };
    let lights = shading.lights;
    let diffuse =
        KEY_INTENSITY * dot(n, lights.key).max(0.0) + FILL_INTENSITY * dot(n, lights.fill).max(0.0);
    let (base, light, specular) = if tri.back {
        let inside = shading.options.inside_colour.map(f32::from);
        (inside, 0.35 + 0.65 * diffuse, 0.0)
    } else {
        let base = match shading.scalars {
            Some((values, scale)) => {
                let value = w[0] * values[a] + w[1] * values[b] + w[2] * values[c];
                scale.rgb(value).map(f32::from)
            }
            None => match shading.colours {
                Some(colours) => {
                    let [ca, cb, cc] = [a, b, c].map(|v| colours[v].map(f32::from));
                    [0, 1, 2].map(|k| w[0] * ca[k] + w[1] * cb[k] + w[2] * cc[k])
                }
                None => shading.options.surface_colour.map(f32::from),
            },
        };
        // Error maps keep more of their colour: lighting only modulates them.
        let light = match shading.scalars {
            Some(_) => 0.45 + 0.55 * (AMBIENT + diffuse),
            None => AMBIENT + diffuse,
        };
        let specular = SPECULAR * dot(n, lights.half).max(0.0).powi(SHININESS) * 255.0;
        (base, light, specular)
    };
    // `as u8` saturates, so adding 0.5 rounds without a libm call.
    let rgb = base.map(|v| (v * light + specular + 0.5) as u8);
    [rgb[0], rgb[1], rgb[2], 255]
}

/// Box filter of `factor` x `factor` samples per output pixel.
fn downsample(samples: &[u8], sample_width: u32, factor: u32, out: &mut [u8]) {
    if factor == 1 {
        out.copy_from_slice(samples);
        return;
    }
    let out_width = (sample_width / factor) as usize;
    let f = factor as usize;
    let sw = sample_width as usize;
    let count = (f * f) as u32;
    out.par_chunks_mut(out_width * 4)
        .enumerate()
        .for_each(|(y, row)| {
            for x in 0..out_width {
                let mut sum = [0u32; 4];
                for dy in 0..f {
                    let base = ((y * f + dy) * sw + x * f) * 4;
                    for dx in 0..f {
                        for k in 0..4 {
                            sum[k] += u32::from(samples[base + dx * 4 + k]);
                        }
                    }
                }
                for k in 0..4 {
                    row[x * 4 + k] = ((sum[k] + count / 2) / count) as u8;
                }
            }
        });
}

/// Whether the faces wind clockwise seen from outside, judged by the sign of the summed
/// face normals dotted with the direction from the mesh centroid to each face: outward
/// normals give a positive sum on any roughly star-shaped surface such as a head, even an
/// open one (holes at the neck, eyes and mouth).
fn winds_clockwise(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> bool {
    let n = vertices.len().max(1) as f64;
    let mut centroid = [0f64; 3];
    for p in vertices {
        for k in 0..3 {
            centroid[k] += f64::from(p[k]) / n;
        }
    }
    let mut outwardness = 0f64;
    for &[a, b, c] in faces {
        let [pa, pb, pc] = [a, b, c].map(|i| vertices[i as usize].map(f64::from));
        let e1 = [0, 1, 2].map(|k| pb[k] - pa[k]);
        let e2 = [0, 1, 2].map(|k| pc[k] - pa[k]);
        let normal = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let to_face = [0, 1, 2].map(|k| (pa[k] + pb[k] + pc[k]) / 3.0 - centroid[k]);
        outwardness += (0..3).map(|k| normal[k] * to_face[k]).sum::<f64>();
    }
    outwardness < 0.0
}

pub(crate) fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub(crate) fn normalise(v: [f32; 3]) -> [f32; 3] {
    let len = dot(v, v).sqrt();
    v.map(|c| c / len)
}
