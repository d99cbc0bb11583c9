//! The CPU rasteriser: triangles with a z-buffer under a perspective camera, smooth
//! per-pixel interpolated normals (perspective-correct) lit by a key light, a fill light,
//! ambient and a little Blinn-Phong specular, optional per-vertex scalars through a
//! [`ColourScale`], back faces drawn dark (so mouth and eye openings read as holes, not
//! stretched skin), and anti-aliasing by multisampling: coverage and depth are decided on
//! a grid `supersample` times finer, and each triangle is shaded once per output pixel it
//! touches.
//!
//! The camera is framed once from the template's bounding box ([`Camera::framing`]) and
//! then stays put, so head motion shows as motion. Work is split into horizontal bands of
//! output rows rendered in parallel; every sample goes to the nearest triangle, ties to the
//! earlier face, so the output is the same bytes whatever the thread count and whatever
//! order the triangles are drawn in. That freedom lets each band draw its front faces
//! first and then skip the back faces hidden behind them (most of a head's back half).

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
        self.project_camera(self.to_camera(p))
    }

    /// [`Camera::project`] of a point already in camera coordinates ([`Camera::to_camera`]),
    /// for callers that also need its depth.
    fn project_camera(&self, [x, y, depth]: [f32; 3]) -> Option<[f32; 2]> {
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
    /// Where the light is computed.
    pub lighting: Lighting,
}

/// Where the lighting is computed. Values shown through a colour scale (error maps) are
/// always lit per pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Lighting {
    /// Per vertex when the template's triangles average under
    /// [`VERTEX_LIGHTING_MAX_AREA`] pixels on screen (a dense head, where per-pixel
    /// lighting looks the same at several times the cost), per pixel otherwise.
    #[default]
    Auto,
    /// Normals interpolated and lit at every pixel.
    PerPixel,
    /// Vertices lit, their colours interpolated.
    PerVertex,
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
            lighting: Lighting::Auto,
        }
    }
}

/// The loop that decides which samples a triangle covers and wins (the rasteriser's
/// hottest); both give the same pixels, bit for bit (tested).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coverage {
    /// 8 samples at a time in AVX2 registers (x86-64 CPUs that have AVX2).
    Avx2,
    /// One sample at a time (every CPU).
    Scalar,
}

impl Coverage {
    /// The best this CPU runs.
    pub fn detect() -> Self {
        if Self::Avx2.is_available() {
            Self::Avx2
        } else {
            Self::Scalar
        }
    }

    pub fn is_available(self) -> bool {
        match self {
            Self::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Self::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(not(target_arch = "x86_64"))]
            Self::Avx2 => false,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Avx2 => "avx2",
            Self::Scalar => "scalar",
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
    /// Light the vertices and blend their colours rather than light every pixel
    /// ([`Lighting`], decided once from the template).
    vertex_lighting: bool,
    coverage: Coverage,
}

/// Mean on-screen triangle area (output pixels) below which [`Lighting::Auto`] lights
/// vertices instead of pixels. At 512 px: the ICT head's 48,836 drawn triangles average
/// 13 pixels, the 852-triangle default face's 137.
pub const VERTEX_LIGHTING_MAX_AREA: f64 = 16.0;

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

/// Sub-sample positions per sample along each axis: vertices snap to 1/16 of a sample,
/// so coverage is decided exactly in integers (no cracks or double cover on shared edges).
const SUBPIXEL: i64 = 16;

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
    /// Edge functions in sub-sample units: edge `k` (opposite vertex `k`) is
    /// `a x + b y + c` at sub-sample position (x, y), oriented to be >= 0 inside and
    /// biased by -1 on edges that do not own their boundary (top-left rule).
    edges: [[i64; 3]; 3],
    /// 1 / depth as a plane over sample positions: `[d/dx, d/dy, value at the sample
    /// (cols.0, rows.0)]`.
    inv_depth_plane: [f32; 3],
    /// An upper bound on the 1 / depth that [`cover_scalar`] computes at any sample of the
    /// triangle (the nearest vertex's, plus room for the plane's f32 rounding), so a
    /// tile whose every sample is nearer can skip it ([`render_band`]).
    nearest: f32,
    /// Lit per vertex: the third vertex's colour and the first two's differences from it
    /// (the side the triangle shows), so a pixel blends them without looking them up.
    colours: [[f32; 3]; 3],
}

/// A vertex on screen: its sample position and 1 / depth; `None` behind the camera.
type Projected = Option<([f32; 2], f32)>;

/// Output rows per band of parallel work.
const BAND_PIXEL_ROWS: u32 = 16;

/// The triangles reaching one band, front faces apart from back faces (each in face
/// order): the front faces are drawn first, so that the back faces behind them (the back
/// of a head, the inside of its mouth behind closed lips) can be skipped tile by tile.
///
/// `cols` is the span of sample columns they reach (inclusive): the band clears, draws
/// and resolves only that span, the rest of its pixels are background (about half of a
/// head's frame).
#[derive(Debug, Clone, Default)]
struct Bin {
    front: Vec<u32>,
    back: Vec<u32>,
    cols: Option<(u32, u32)>,
}

impl Bin {
    fn push(&mut self, t: u32, tri: &ScreenTriangle, culling: Culling) {
        if tri.back && culling == Culling::HiddenBackFaces {
            &mut self.back
        } else {
            &mut self.front
        }
        .push(t);
        self.cols = Some(match self.cols {
            None => tri.cols,
            Some((c0, c1)) => (c0.min(tri.cols.0), c1.max(tri.cols.1)),
        });
    }

    /// The sample columns to work on: `cols` widened to whole tiles and whole pixels, so
    /// no tile or pixel mixes samples of this frame with stale ones; `None` when no
    /// triangle reaches the band.
    fn span(&self, band: &Band) -> Option<(usize, usize)> {
        let (c0, c1) = self.cols?;
        let (tile, s) = (TILE as usize, band.supersample as usize);
        // The least common multiple of the tile side and the pixel side.
        let align = (1..=s)
            .map(|k| k * tile)
            .find(|m| m % s == 0)
            .unwrap_or(tile * s);
        let start = c0 as usize / align * align;
        let end = ((c1 as usize / align + 1) * align).min(band.width as usize);
        Some((start, end))
    }
}

/// Whether back faces hidden behind front faces are skipped ([`render_band`]); the
/// image is the same either way (tested), only the time differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Culling {
    /// Every triangle drawn in face order, as a plain z-buffer does.
    #[cfg_attr(not(test), allow(dead_code))]
    None,
    HiddenBackFaces,
}

/// Sample tiles (a side, in samples) over which [`render_band`] tests back faces.
const TILE: u32 = 8;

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
        let vertex_lighting = match options.lighting {
            Lighting::Auto => mean_screen_area(&camera, template)
                .is_some_and(|area| area < VERTEX_LIGHTING_MAX_AREA),
            Lighting::PerPixel => false,
            Lighting::PerVertex => true,
        };
        Ok(Self {
            vertex_lighting,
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
            coverage: Coverage::detect(),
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

    /// Decides coverage with `coverage` instead of the best this CPU has (to compare
    /// them); an error when this CPU cannot run it.
    pub fn with_coverage(mut self, coverage: Coverage) -> Result<Self> {
        if !coverage.is_available() {
            return Err(RenderError::invalid(format!(
                "this CPU cannot run the {} coverage loop",
                coverage.name()
            )));
        }
        self.coverage = coverage;
        Ok(self)
    }

    /// The coverage loop this renderer runs.
    pub fn coverage(&self) -> Coverage {
        self.coverage
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    pub fn options(&self) -> &RenderOptions {
        &self.options
    }

    /// Whether vertices are lit and their colours blended, rather than every pixel lit
    /// (decided from the template's triangle size on screen).
    pub fn lights_vertices(&self) -> bool {
        self.vertex_lighting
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
        Ok(self
            .rasterise_with(vertices, scalars, Culling::HiddenBackFaces)?
            .0)
    }

    /// [`Renderer::rasterise`] with the back-face culling chosen, and how many of a
    /// band's back faces it skipped (summed over bands).
    fn rasterise_with(
        &self,
        vertices: &[[f32; 3]],
        scalars: Option<(&[f32], &ColourScale)>,
        culling: Culling,
    ) -> Result<(RgbaImage, usize)> {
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
        // The normals (a serial sum over faces) beside the projection: the workers would
        // otherwise wait for both in turn.
        let (normals, projected): (Vec<[f32; 3]>, Vec<Projected>) = rayon::join(
            || {
                vertex_normals(vertices, &self.faces)
                    .into_iter()
                    .map(|n| {
                        let n = n.map(|c| c * sign);
                        [dot(n, camera.right), dot(n, camera.up), dot(n, camera.back)]
                    })
                    .collect()
            },
            || {
                vertices
                    .par_iter()
                    .map(|&p| {
                        let in_camera = camera.to_camera(p);
                        camera
                            .project_camera(in_camera)
                            .map(|xy| (xy, 1.0 / in_camera[2]))
                    })
                    .collect()
            },
        );
        let lights = lights();
        let lit = (self.vertex_lighting && scalars.is_none()).then(|| {
            vertex_colours_lit(
                &normals,
                self.vertex_colours.as_deref(),
                &self.options,
                &lights,
            )
        });
        let triangles = self.setup_triangles(&projected, lit.as_deref(), width, height);

        // Bands of whole output rows, so each band resolves its own pixels.
        let band_rows = BAND_PIXEL_ROWS * s;
        let band_count = height.div_ceil(band_rows) as usize;
        let mut bins: Vec<Bin> = vec![Bin::default(); band_count];
        for (t, tri) in triangles.iter().enumerate() {
            let Some(tri) = tri else { continue };
            for band in (tri.rows.0 / band_rows)..=(tri.rows.1 / band_rows) {
                bins[band as usize].push(t as u32, tri, culling);
            }
        }

        // Background where no triangle reaches ([`Bin::cols`]).
        let mut image = RgbaImage::new(
            self.options.width,
            self.options.height,
            self.options.background,
        )?;
        let band_bytes = (BAND_PIXEL_ROWS * self.options.width * 4) as usize;
        let skipped = image
            .bytes_mut()
            .par_chunks_mut(band_bytes)
            .zip(bins.par_iter())
            .enumerate()
            .map(|(band, (pixels, bin))| {
                let shading = Shading {
                    triangles: &triangles,
                    normals: &normals,
                    lit_per_vertex: lit.is_some(),
                    scalars,
                    colours: self.vertex_colours.as_deref(),
                    options: &self.options,
                    lights: &lights,
                };
                let band = Band {
                    y0: band as u32 * band_rows,
                    rows: (pixels.len() / (self.options.width as usize * 4)) as u32 * s,
                    width,
                    supersample: s,
                    coverage: self.coverage,
                };
                render_band(pixels, &band, bin, &shading)
            })
            .sum();
        Ok((image, skipped))
    }

    fn setup_triangles(
        &self,
        projected: &[Projected],
        lit: Option<&[[[f32; 3]; 2]]>,
        width: u32,
        height: u32,
    ) -> Vec<Option<ScreenTriangle>> {
        // In parallel, one slot per face (written in place, no concatenation of the
        // parts), so the triangles are numbered in face order whatever the thread count.
        let setup = |&face: &[u32; 3]| -> Option<ScreenTriangle> {
            // Triangles reaching behind the near plane are dropped, not clipped: the
            // camera is framed around the head, so this only happens to geometry pushed
            // absurdly far towards the lens.
            let [Some(a), Some(b), Some(c)] = face.map(|v| projected[v as usize]) else {
                return None;
            };
            let p = [a, b, c];
            let x = [p[0].0[0], p[1].0[0], p[2].0[0]];
            let y = [p[0].0[1], p[1].0[1], p[2].0[1]];
            let area = (x[1] - x[0]) * (y[2] - y[0]) - (y[1] - y[0]) * (x[2] - x[0]);
            if area == 0.0 || !area.is_finite() {
                return None;
            }
            // Geometry pushed absurdly far (beyond 2^24 samples) is dropped too, so the
            // fixed-point edge functions below cannot overflow.
            const FAR: f32 = (1 << 24) as f32;
            if x.iter().chain(&y).any(|v| v.abs() > FAR) {
                return None;
            }
            let (edges, fixed_area, fixed_box) = fixed_edges(x, y)?;
            // Sample centres at .5 (8 sub-samples): sample i is covered only if 16 i + 8 lies
            // in the snapped range, which is what the integer test decides.
            let first = |min: i64| (min - SUBPIXEL / 2 + SUBPIXEL - 1).div_euclid(SUBPIXEL);
            let last = |max: i64| (max - SUBPIXEL / 2).div_euclid(SUBPIXEL);
            let col0 = first(fixed_box[0]).max(0);
            let col1 = last(fixed_box[1]).min(i64::from(width) - 1);
            let row0 = first(fixed_box[2]).max(0);
            let row1 = last(fixed_box[3]).min(i64::from(height) - 1);
            if col0 > col1 || row0 > row1 {
                return None;
            }
            // With y pointing down, counter-clockwise (seen from outside) has negative area.
            let clockwise_on_screen = area > 0.0;
            let inv_depth = [p[0].1, p[1].1, p[2].1];
            let inv_depth_plane =
                depth_plane(&edges, fixed_area, inv_depth, (col0 as u32, row0 as u32));
            let back = clockwise_on_screen != self.flip_winding;
            let colours = lit.map_or([[0.0; 3]; 3], |lit| {
                let side = usize::from(back);
                let [a, b, c] = face.map(|v| lit[v as usize][side]);
                let minus = |p: [f32; 3]| [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
                [c, minus(a), minus(b)]
            });
            Some(ScreenTriangle {
                vertices: face,
                colours,
                x,
                y,
                inv_depth,
                inv_area: 1.0 / area,
                back,
                rows: (row0 as u32, row1 as u32),
                cols: (col0 as u32, col1 as u32),
                inv_depth_plane,
                nearest: nearest_bound(inv_depth, inv_depth_plane, (col1 - col0, row1 - row0)),
                edges,
            })
        };
        self.faces.par_iter().map(setup).collect()
    }
}

/// The three edge functions of a triangle with vertices at sample coordinates `x`, `y`
/// (see [`ScreenTriangle::edges`]), its doubled area in sub-sample units squared and its
/// snapped bounding box `[min x, max x, min y, max y]`; `None` when it snaps to nothing.
#[allow(clippy::type_complexity)]
fn fixed_edges(x: [f32; 3], y: [f32; 3]) -> Option<([[i64; 3]; 3], i64, [i64; 4])> {
    let fx = x.map(|v| round_to_i64(v * SUBPIXEL as f32));
    let fy = y.map(|v| round_to_i64(v * SUBPIXEL as f32));
    // Edge k runs from vertex k+1 to k+2: E_k(P) = (x2 - x1)(Py - y1) - (y2 - y1)(Px - x1).
    let mut edges = [0, 1, 2].map(|k| {
        let (i, j) = ((k + 1) % 3, (k + 2) % 3);
        let a = -(fy[j] - fy[i]);
        let b = fx[j] - fx[i];
        [a, b, -(a * fx[i] + b * fy[i])]
    });
    let at = |e: &[i64; 3], px: i64, py: i64| e[0] * px + e[1] * py + e[2];
    let mut area = at(&edges[0], fx[0], fy[0]);
    if area == 0 {
        return None;
    }
    if area < 0 {
        area = -area;
        for e in &mut edges {
            *e = e.map(|v| -v);
        }
    }
    for e in &mut edges {
        // A sample exactly on an edge shared by two triangles belongs to one of them:
        // the two see the edge with opposite (a, b), and only one passes this test.
        if !(e[0] > 0 || (e[0] == 0 && e[1] > 0)) {
            e[2] -= 1;
        }
    }
    let bounds = |v: [i64; 3]| (v.into_iter().min(), v.into_iter().max());
    let ((Some(x0), Some(x1)), (Some(y0), Some(y1))) = (bounds(fx), bounds(fy)) else {
        return None;
    };
    Some((edges, area, [x0, x1, y0, y1]))
}

/// `v.round() as i64` (halves away from zero) without the libm call that `round` is at
/// the x86-64 baseline: `v + 0.5` is exact in f64 for every f32, so truncating it rounds
/// as `round` does.
fn round_to_i64(v: f32) -> i64 {
    let v = f64::from(v);
    (v + 0.5f64.copysign(v)) as i64
}

/// 1 / depth over sample positions, linear in screen space: the edge functions (without
/// their bias, which is negligible) weight the vertices' 1 / depth. The value is taken at
/// the sample `origin` (the triangle's first covered column and row): extrapolating a
/// small steep triangle's plane from far away would cancel digits in f32.
fn depth_plane(
    edges: &[[i64; 3]; 3],
    area: i64,
    inv_depth: [f32; 3],
    origin: (u32, u32),
) -> [f32; 3] {
    let scale = 1.0 / area as f64;
    let px = f64::from(origin.0) * SUBPIXEL as f64 + SUBPIXEL as f64 / 2.0;
    let py = f64::from(origin.1) * SUBPIXEL as f64 + SUBPIXEL as f64 / 2.0;
    let mut plane = [0f64; 3];
    for (e, &z) in edges.iter().zip(&inv_depth) {
        let z = f64::from(z) * scale;
        plane[0] += e[0] as f64 * SUBPIXEL as f64 * z;
        plane[1] += e[1] as f64 * SUBPIXEL as f64 * z;
        plane[2] += (e[0] as f64 * px + e[1] as f64 * py + e[2] as f64) * z;
    }
    plane.map(|v| v as f32)
}

/// [`ScreenTriangle::nearest`]: inside the triangle the plane is a mean of the vertices'
/// 1 / depth, so it never exceeds the largest; [`cover_scalar`]'s f32 evaluation of the plane
/// (`value + row * d/dy`, then `+ column * d/dx`, four roundings) errs by a few 2^-24 of
/// its largest term, so 2^-10 of them is room to spare.
fn nearest_bound(inv_depth: [f32; 3], [dz_dx, dz_dy, z_origin]: [f32; 3], span: (i64, i64)) -> f32 {
    let largest = inv_depth[0].max(inv_depth[1]).max(inv_depth[2]);
    let terms = z_origin.abs() + dz_dx.abs() * span.0 as f32 + dz_dy.abs() * span.1 as f32;
    largest + (largest.abs() + terms) / 1024.0
}

struct Shading<'a> {
    /// Indexed by face; `None` for faces that cover no sample.
    triangles: &'a [Option<ScreenTriangle>],
    normals: &'a [[f32; 3]],
    /// Lit per vertex (the triangles too small for per-pixel lighting to show): the
    /// triangles carry their vertices' lit colours ([`ScreenTriangle::colours`]).
    lit_per_vertex: bool,
    scalars: Option<(&'a [f32], &'a ColourScale)>,
    colours: Option<&'a [[u8; 3]]>,
    options: &'a RenderOptions,
    lights: &'a Lights,
}

/// One band of sample rows: `rows` rows from `y0` of a sample grid `width` wide, which is
/// `supersample` times the output in each direction.
struct Band {
    y0: u32,
    rows: u32,
    width: u32,
    supersample: u32,
    coverage: Coverage,
}

impl Band {
    /// The sample rows of `tri` inside this band (absolute, inclusive).
    fn rows_of(&self, tri: &ScreenTriangle) -> (u32, u32) {
        (
            tri.rows.0.max(self.y0),
            tri.rows.1.min(self.y0 + self.rows - 1),
        )
    }
}

/// Rasterises the triangles of one band into a local z-buffer at sample resolution
/// (nearest wins, ties go to the earlier triangle in face order, so the order they are
/// drawn in does not matter), then resolves each output pixel: every triangle covering
/// some of its samples is shaded once, at the mean of those samples' barycentric weights,
/// and weighted by how many it covers (multisampling: edges are anti-aliased as by
/// shading every sample, at a fraction of the shading).
///
/// Front faces are drawn first; a back face is then skipped when every [`TILE`] it
/// reaches holds only samples nearer than its nearest point, which is exact (it would
/// have won no sample) and skips most of a head's back faces. Returns how many it skipped.
fn render_band(pixels: &mut [u8], band: &Band, bin: &Bin, shading: &Shading) -> usize {
    let Band {
        y0, rows, width, ..
    } = *band;
    let Some(span) = bin.span(band) else {
        return 0;
    };
    let n = (rows * width) as usize;
    BAND_BUFFERS.with_borrow_mut(|buffers| {
        let BandBuffers { depth, owner } = buffers;
        // Samples outside the span keep whatever an earlier band left: nothing reads them
        // (the coverage lanes past a row's end rewrite them unchanged).
        depth.resize(n, 0.0);
        owner.resize(n, u32::MAX);
        for row in 0..rows as usize {
            let samples = row * width as usize + span.0..row * width as usize + span.1;
            depth[samples.clone()].fill(0.0);
            owner[samples].fill(u32::MAX);
        }
        for &t_id in &bin.front {
            draw_triangle(depth, owner, band, t_id, shading.triangles);
        }
        let mut skipped = 0;
        if !bin.back.is_empty() {
            let tiles = TileDepths::farthest(depth, band, span);
            for &t_id in &bin.back {
                let tri = triangle(shading.triangles, t_id);
                let (row0, row1) = band.rows_of(tri);
                if tiles.all_nearer(tri.nearest, (row0 - y0, row1 - y0), tri.cols) {
                    skipped += 1;
                } else {
                    draw_triangle(depth, owner, band, t_id, shading.triangles);
                }
            }
        }
        resolve(pixels, band, owner, shading, span);
        skipped
    })
}

/// A band's z-buffer and sample owners, kept by each worker thread from band to band and
/// frame to frame: allocated afresh, a band's 2 x 128 KiB (512 px, 2 x 2 samples) were
/// mapped and page-faulted in for every band of every frame.
#[derive(Default)]
struct BandBuffers {
    depth: Vec<f32>,
    owner: Vec<u32>,
}

thread_local! {
    static BAND_BUFFERS: std::cell::RefCell<BandBuffers> = std::cell::RefCell::default();
}

/// The triangle of face `id`, one that a bin or a sample names (so set up).
fn triangle(triangles: &[Option<ScreenTriangle>], id: u32) -> &ScreenTriangle {
    triangles[id as usize]
        .as_ref()
        .expect("bins and samples name only faces that were set up")
}

/// Covers the band's rows of triangle `t_id` into its z-buffer.
fn draw_triangle(
    depth: &mut [f32],
    owner: &mut [u32],
    band: &Band,
    t_id: u32,
    triangles: &[Option<ScreenTriangle>],
) {
    let Band {
        y0,
        width,
        coverage,
        ..
    } = *band;
    let tri = triangle(triangles, t_id);
    let (row0, row1) = band.rows_of(tri);
    let (col0, col1) = tri.cols;
    // Sample centres: (col + 0.5, row + 0.5) in samples.
    let px = i64::from(col0) * SUBPIXEL + SUBPIXEL / 2;
    let py = i64::from(row0) * SUBPIXEL + SUBPIXEL / 2;
    let [dz_dx, dz_dy, z_origin] = tri.inv_depth_plane;
    let area = CoverArea {
        first: ((row0 - y0) * width + col0) as usize,
        stride: width as usize,
        rows: row1 - row0 + 1,
        len: (col1 - col0 + 1) as usize,
        edges: tri.edges.map(|e| e[0] * px + e[1] * py + e[2]),
        col_steps: tri.edges.map(|e| e[0] * SUBPIXEL),
        row_steps: tri.edges.map(|e| e[1] * SUBPIXEL),
        z_origin,
        dz_dy,
        dz_dx,
        first_row: row0 - tri.rows.0,
        t_id,
    };
    match coverage {
        // SAFETY: a renderer holds `Avx2` only where the CPU has it (`Coverage::detect`,
        // `Renderer::with_coverage`).
        #[cfg(target_arch = "x86_64")]
        Coverage::Avx2 => unsafe { cover_avx2(depth, owner, &area) },
        _ => cover_scalar(depth, owner, &area),
    }
}

/// The rows of one triangle that one band draws, and the planes over them: the edge
/// functions (`edges` at the first sample, stepping by `col_steps` and `row_steps`) and
/// 1 / depth (`z_origin + dz_dy * r + dz_dx * c` at the triangle's row `r`, column `c`
/// from its first covered sample).
struct CoverArea {
    /// The first sample's index in the band's buffers.
    first: usize,
    /// Samples from one row to the next.
    stride: usize,
    rows: u32,
    /// Samples in each row.
    len: usize,
    edges: [i64; 3],
    col_steps: [i64; 3],
    row_steps: [i64; 3],
    z_origin: f32,
    dz_dy: f32,
    dz_dx: f32,
    /// The triangle row of the area's first row.
    first_row: u32,
    t_id: u32,
}

impl CoverArea {
    /// 1 / depth at the start of the area's row `r`, as both loops compute it.
    fn row_depth(&self, r: u32) -> f32 {
        self.z_origin + self.dz_dy * (self.first_row + r) as f32
    }

    /// The edge functions at the start of the area's row `r`.
    fn row_edges(&self, r: u32) -> [i64; 3] {
        let r = i64::from(r);
        [0, 1, 2].map(|k| self.edges[k] + r * self.row_steps[k])
    }
}

/// Edge-function magnitude below which an area is tested in `i32` lanes: below 2^30 at
/// its four corners (where a plane's extremes lie) with steps below 2^26, no value in it
/// overflows.
const LANE_EDGE_LIMIT: i64 = 1 << 30;

/// Depth-tests a [`CoverArea`] one sample at a time: sample `c` of a row is covered when
/// all three edge functions are >= 0 there, and drawn when its 1 / depth
/// `row_depth + c * dz_dx` is nearer than what is there, or as near and the triangle comes
/// earlier in face order.
fn cover_scalar(depth: &mut [f32], owner: &mut [u32], area: &CoverArea) {
    for r in 0..area.rows {
        let start = area.first + r as usize * area.stride;
        cover_row_scalar(
            &mut depth[start..start + area.len],
            &mut owner[start..start + area.len],
            area,
            r,
            0,
        );
    }
}

/// Row `r` of `area` from its sample `from`; `depths` and `owners` are the row's.
fn cover_row_scalar(depths: &mut [f32], owners: &mut [u32], area: &CoverArea, r: u32, from: usize) {
    let steps = area.col_steps;
    let z0 = area.row_depth(r);
    let at = area.row_edges(r);
    let mut e = [0, 1, 2].map(|k| at[k] + from as i64 * steps[k]);
    // A triangle is convex: a row enters it once and leaves it once. Two loops (find the
    // entry, then cover up to the exit) rather than one with an "entered" flag.
    let len = area.len.min(depths.len()).min(owners.len());
    let mut i = from;
    while i < len && (e[0] | e[1] | e[2]) < 0 {
        e = [e[0] + steps[0], e[1] + steps[1], e[2] + steps[2]];
        i += 1;
    }
    while i < len && (e[0] | e[1] | e[2]) >= 0 {
        let z = z0 + i as f32 * area.dz_dx;
        let (d, o) = (&mut depths[i], &mut owners[i]);
        if z > *d || (z == *d && area.t_id < *o) {
            *d = z;
            *o = area.t_id;
        }
        e = [e[0] + steps[0], e[1] + steps[1], e[2] + steps[2]];
        i += 1;
    }
}

/// [`cover_scalar`] 8 samples at a time (one AVX2 register of `i32` edge values, of `f32`
/// depths, of `u32` owners; a third of a frame's time on the ICT head was the scalar
/// loop, branchy over rows of a few samples). Lanes past a row's end are masked, so they
/// may read and rewrite (unchanged) the samples after it; where fewer than 8 samples are
/// left in the band's buffers, and in areas whose edge functions need 64 bits, the scalar
/// loop takes over. The depth is computed as there (a product, then a sum, not fused), so
/// the two agree to the bit.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn cover_avx2(depth: &mut [f32], owner: &mut [u32], area: &CoverArea) {
    use std::arch::x86_64::*;
    const LANES: usize = 8;
    let (len, rows) = (area.len, area.rows);
    let last_col = len as i64 - 1;
    let last_row = i64::from(rows) - 1;
    let fits = |k: usize| {
        let (e, c, r) = (area.edges[k], area.col_steps[k], area.row_steps[k]);
        [
            e,
            e + last_col * c,
            e + last_row * r,
            e + last_col * c + last_row * r,
        ]
        .iter()
        .all(|v| v.abs() < LANE_EDGE_LIMIT)
            && c.abs() < LANE_EDGE_LIMIT >> 4
            && r.abs() < LANE_EDGE_LIMIT >> 4
    };
    let room = depth.len().min(owner.len());
    if !(fits(0) && fits(1) && fits(2)) || room > i32::MAX as usize {
        return cover_scalar(depth, owner, area);
    }
    // Written out per edge, without array `map`s: those are not compiled for AVX2, so
    // their 256-bit values would go through memory.
    let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let lanes_from = |k: usize| {
        _mm256_add_epi32(
            _mm256_set1_epi32(area.edges[k] as i32),
            _mm256_mullo_epi32(lane, _mm256_set1_epi32(area.col_steps[k] as i32)),
        )
    };
    let splat = |v: i64| _mm256_set1_epi32(v as i32);
    // The edge values of a row's first 8 samples, moved down a row at a time.
    let (mut row_e0, mut row_e1, mut row_e2) = (lanes_from(0), lanes_from(1), lanes_from(2));
    let (down0, down1, down2) = (
        splat(area.row_steps[0]),
        splat(area.row_steps[1]),
        splat(area.row_steps[2]),
    );
    let block = LANES as i64;
    let (right0, right1, right2) = (
        splat(area.col_steps[0] * block),
        splat(area.col_steps[1] * block),
        splat(area.col_steps[2] * block),
    );
    let dzv = _mm256_set1_ps(area.dz_dx);
    let id = _mm256_set1_epi32(area.t_id as i32);
    let len_v = _mm256_set1_epi32(len as i32);
    let outside = _mm256_set1_epi32(-1);
    // Unsigned order of owners (empty is u32::MAX) as a signed compare of biased values.
    let bias = _mm256_set1_epi32(i32::MIN);
    let id_biased = _mm256_xor_si256(id, bias);
    for r in 0..rows {
        let row_start = area.first + r as usize * area.stride;
        let z0v = _mm256_set1_ps(area.row_depth(r));
        let (mut e0, mut e1, mut e2) = (row_e0, row_e1, row_e2);
        let mut index = lane;
        let mut start = 0;
        while start < len && row_start + start + LANES <= room {
            let inside = _mm256_or_si256(_mm256_or_si256(e0, e1), e2);
            let covered = _mm256_and_si256(
                _mm256_cmpgt_epi32(inside, outside),
                _mm256_cmpgt_epi32(len_v, index),
            );
            if _mm256_testz_si256(covered, covered) == 0 {
                let z = _mm256_add_ps(z0v, _mm256_mul_ps(_mm256_cvtepi32_ps(index), dzv));
                let at = row_start + start;
                let d_slot = depth[at..at + LANES].as_mut_ptr();
                let o_slot = owner[at..at + LANES].as_mut_ptr().cast::<__m256i>();
                // SAFETY: both slots are 8 elements long (sliced just above).
                let (d, o) = unsafe { (_mm256_loadu_ps(d_slot), _mm256_loadu_si256(o_slot)) };
                let nearer = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GT_OQ>(z, d));
                let tie = _mm256_and_si256(
                    _mm256_castps_si256(_mm256_cmp_ps::<_CMP_EQ_OQ>(z, d)),
                    _mm256_cmpgt_epi32(_mm256_xor_si256(o, bias), id_biased),
                );
                let wins = _mm256_and_si256(covered, _mm256_or_si256(nearer, tie));
                if _mm256_testz_si256(wins, wins) == 0 {
                    let d = _mm256_blendv_ps(d, z, _mm256_castsi256_ps(wins));
                    let o = _mm256_blendv_epi8(o, id, wins);
                    // SAFETY: as for the loads.
                    unsafe {
                        _mm256_storeu_ps(d_slot, d);
                        _mm256_storeu_si256(o_slot, o);
                    }
                }
            }
            e0 = _mm256_add_epi32(e0, right0);
            e1 = _mm256_add_epi32(e1, right1);
            e2 = _mm256_add_epi32(e2, right2);
            index = _mm256_add_epi32(index, _mm256_set1_epi32(LANES as i32));
            start += LANES;
        }
        if start < len {
            let end = row_start + len;
            cover_row_scalar(
                &mut depth[row_start..end],
                &mut owner[row_start..end],
                area,
                r,
                start,
            );
        }
        row_e0 = _mm256_add_epi32(row_e0, down0);
        row_e1 = _mm256_add_epi32(row_e1, down1);
        row_e2 = _mm256_add_epi32(row_e2, down2);
    }
}

/// The farthest 1 / depth drawn in each [`TILE`] x [`TILE`] tile of a band's samples
/// (0 where any sample is still empty). Drawing only brings samples nearer, so the
/// figures stay lower bounds while more triangles are drawn.
struct TileDepths {
    farthest: Vec<f32>,
    columns: usize,
}

impl TileDepths {
    /// Over the sample columns `span` (whole tiles; the other tiles are never asked).
    fn farthest(depth: &[f32], band: &Band, span: (usize, usize)) -> Self {
        let width = band.width as usize;
        let columns = width.div_ceil(TILE as usize);
        let mut farthest =
            vec![f32::INFINITY; columns * (band.rows as usize).div_ceil(TILE as usize)];
        let first_tile = span.0 / TILE as usize;
        for (row, samples) in depth.chunks_exact(width).enumerate() {
            let tiles = &mut farthest[row / TILE as usize * columns + first_tile..][..];
            let samples = &samples[span.0..span.1];
            for (tile, samples) in tiles.iter_mut().zip(samples.chunks(TILE as usize)) {
                // A plain comparison rather than `f32::min` (depths are never NaN), so
                // the minimum vectorises.
                *tile = samples
                    .iter()
                    .fold(*tile, |far, &z| if z < far { z } else { far });
            }
        }
        Self { farthest, columns }
    }

    /// Whether every tile over band rows `rows` and columns `cols` (inclusive, samples)
    /// holds only samples nearer than `nearest`.
    fn all_nearer(&self, nearest: f32, rows: (u32, u32), cols: (u32, u32)) -> bool {
        let (c0, c1) = ((cols.0 / TILE) as usize, (cols.1 / TILE) as usize);
        (rows.0 / TILE..=rows.1 / TILE).all(|tile_row| {
            let start = tile_row as usize * self.columns;
            self.farthest[start + c0..=start + c1]
                .iter()
                .all(|&far| far > nearest)
        })
    }
}

/// Output pixels of one band from its samples' owners (see [`render_band`]).
/// Over the sample columns `span` (whole pixels); the band's other pixels are left as
/// they are (background).
fn resolve(pixels: &mut [u8], band: &Band, owner: &[u32], shading: &Shading, span: (usize, usize)) {
    // The sample count as a constant: the pixel loops unroll and the averages divide by
    // a constant (at 2 x 2 samples a third less work per frame than a run-time count).
    match band.supersample {
        1 => resolve_with::<1>(pixels, band, owner, shading, span),
        2 => resolve_with::<2>(pixels, band, owner, shading, span),
        3 => resolve_with::<3>(pixels, band, owner, shading, span),
        _ => resolve_with::<4>(pixels, band, owner, shading, span),
    }
}

/// [`resolve`] at `S` x `S` samples per pixel.
fn resolve_with<const S: usize>(
    pixels: &mut [u8],
    band: &Band,
    owner: &[u32],
    shading: &Shading,
    span: (usize, usize),
) {
    let width = band.width as usize;
    let out_width = width / S;
    let pixel_span = span.0 / S..span.1.div_ceil(S);
    let count = (S * S) as u32;
    // Distinct owners of one pixel's samples (at most S * S), with their sample counts
    // and summed sample offsets within the pixel.
    let mut owners = [0u32; 16];
    let mut counts = [0u32; 16];
    let mut offsets = [[0u32; 2]; 16];
    for (oy, row) in pixels.chunks_exact_mut(out_width * 4).enumerate() {
        let samples = &owner[oy * S * width..(oy + 1) * S * width];
        let row = &mut row[pixel_span.start * 4..pixel_span.end.min(out_width) * 4];
        for (ox, out) in (pixel_span.start..).zip(row.chunks_exact_mut(4)) {
            // Most pixels lie wholly on the background or inside one triangle.
            let first = samples[ox * S];
            let uniform = (0..S).all(|dy| {
                samples[dy * width + ox * S..][..S]
                    .iter()
                    .all(|&o| o == first)
            });
            if uniform {
                out.copy_from_slice(&if first == u32::MAX {
                    shading.options.background
                } else {
                    // The centroid of all the pixel's samples: its centre.
                    let centre = |o: usize| (o * S) as f32 + S as f32 / 2.0;
                    let tri = triangle(shading.triangles, first);
                    let (sx, sy) = (centre(ox), band.y0 as f32 + centre(oy));
                    shade(tri, sx, sy, shading)
                });
                continue;
            }
            let mut distinct = 0;
            for dy in 0..S {
                for (dx, &o) in samples[dy * width + ox * S..][..S].iter().enumerate() {
                    let k = match owners[..distinct].iter().position(|&known| known == o) {
                        Some(k) => k,
                        None => {
                            owners[distinct] = o;
                            counts[distinct] = 0;
                            offsets[distinct] = [0, 0];
                            distinct += 1;
                            distinct - 1
                        }
                    };
                    counts[k] += 1;
                    offsets[k][0] += dx as u32;
                    offsets[k][1] += dy as u32;
                }
            }
            let colour = |k: usize| {
                if owners[k] == u32::MAX {
                    return shading.options.background;
                }
                // Shaded at the centroid of the samples it covers (inside the triangle:
                // a mean of points inside it).
                let n = counts[k] as f32;
                let sx = (ox * S) as f32 + offsets[k][0] as f32 / n + 0.5;
                let sy = (band.y0 as usize + oy * S) as f32 + offsets[k][1] as f32 / n + 0.5;
                let tri = triangle(shading.triangles, owners[k]);
                shade(tri, sx, sy, shading)
            };
            if distinct == 1 {
                out.copy_from_slice(&colour(0));
                continue;
            }
            let mut total = [0u32; 4];
            for (k, &covered) in counts[..distinct].iter().enumerate() {
                let [r, g, b, a] = colour(k);
                total[0] += covered * u32::from(r);
                total[1] += covered * u32::from(g);
                total[2] += covered * u32::from(b);
                total[3] += covered * u32::from(a);
            }
            for (out, sum) in out.iter_mut().zip(total) {
                *out = ((sum + count / 2) / count) as u8;
            }
        }
    }
}

/// Screen-space (affine) weights of the first two vertices at sample position (px, py).
fn screen_weights(tri: &ScreenTriangle, px: f32, py: f32) -> [f32; 2] {
    let [x0, x1, x2] = tri.x;
    let [ya, yb, yc] = tri.y;
    let l0 = ((x2 - x1) * (py - yb) - (yc - yb) * (px - x1)) * tri.inv_area;
    let l1 = ((x0 - x2) * (py - yc) - (ya - yc) * (px - x2)) * tri.inv_area;
    // Snapping can put a covered sample a hair outside the float triangle.
    [l0.clamp(0.0, 1.0), l1.clamp(0.0, 1.0)]
}

/// Perspective-correct weights of the first two vertices at sample position (px, py).
fn perspective_weights(tri: &ScreenTriangle, px: f32, py: f32) -> [f32; 2] {
    let [l0, l1] = screen_weights(tri, px, py);
    let l2 = (1.0 - l0 - l1).max(0.0);
    let w = [
        l0 * tri.inv_depth[0],
        l1 * tri.inv_depth[1],
        l2 * tri.inv_depth[2],
    ];
    let sum = w[0] + w[1] + w[2];
    if sum > 0.0 {
        [w[0] / sum, w[1] / sum]
    } else {
        [1.0 / 3.0; 2]
    }
}

/// The colour of `tri` at sample position (px, py).
fn shade(tri: &ScreenTriangle, px: f32, py: f32, shading: &Shading) -> [u8; 4] {
    // `as u8` saturates, so adding 0.5 rounds without a libm call.
    let to_pixel = |rgb: [f32; 3]| {
        [
            (rgb[0] + 0.5) as u8,
            (rgb[1] + 0.5) as u8,
            (rgb[2] + 0.5) as u8,
            255,
        ]
    };
    if shading.lit_per_vertex {
        // Lit per vertex, which is chosen for triangles of a few pixels: the colours
        // blend with screen-space weights (perspective changes them by far less than a
        // level there), from the colours the triangle was set up with.
        let [l0, l1] = screen_weights(tri, px, py);
        let [c, d0, d1] = tri.colours;
        return to_pixel([
            c[0] + l0 * d0[0] + l1 * d1[0],
            c[1] + l0 * d0[1] + l1 * d1[1],
            c[2] + l0 * d0[2] + l1 * d1[2],
        ]);
    }
    to_pixel(lit_per_pixel(
        tri,
        perspective_weights(tri, px, py),
        shading,
    ))
}

/// The colour (0..=255 per channel, unclamped) of `tri` lit at the point of weights
/// `[w0, w1]` (per-pixel lighting).
fn lit_per_pixel(tri: &ScreenTriangle, [w0, w1]: [f32; 2], shading: &Shading) -> [f32; 3] {
    // Written out per channel: the array `map`s this replaced were not inlined and were a
    // fifth of a frame's time on the ICT head.
    let w2 = 1.0 - w0 - w1;
    let [a, b, c] = tri.vertices;
    let (a, b, c) = (a as usize, b as usize, c as usize);
    let blend = |ca: [f32; 3], cb: [f32; 3], cc: [f32; 3]| {
        [
            w0 * ca[0] + w1 * cb[0] + w2 * cc[0],
            w0 * ca[1] + w1 * cb[1] + w2 * cc[1],
            w0 * ca[2] + w1 * cb[2] + w2 * cc[2],
        ]
    };
    let n = blend(shading.normals[a], shading.normals[b], shading.normals[c]);
    let base = if tri.back {
        rgb_f32(shading.options.inside_colour)
    } else {
        match shading.scalars {
            Some((values, scale)) => {
                let value = w0 * values[a] + w1 * values[b] + w2 * values[c];
                rgb_f32(scale.rgb(value))
            }
            None => match shading.colours {
                Some(colours) => blend(
                    rgb_f32(colours[a]),
                    rgb_f32(colours[b]),
                    rgb_f32(colours[c]),
                ),
                None => rgb_f32(shading.options.surface_colour),
            },
        }
    };
    let style = match (tri.back, shading.scalars.is_some()) {
        (true, _) => Surface::Inside,
        (false, true) => Surface::Map,
        (false, false) => Surface::Outside,
    };
    lit_colour(n, base, style, shading.lights)
}

fn rgb_f32([r, g, b]: [u8; 3]) -> [f32; 3] {
    [f32::from(r), f32::from(g), f32::from(b)]
}

/// How a surface takes the light.
#[derive(Clone, Copy)]
enum Surface {
    /// The outside of the mesh: lit, with a highlight.
    Outside,
    /// The outside coloured by values (error maps): lighting only modulates the colour.
    Map,
    /// Back faces (mouth and eye openings): dim, no highlight.
    Inside,
}

/// The colour (0..=255 per channel, unclamped) of `base` on a surface facing `normal`
/// (camera coordinates, any length): the lighting model in one place, for pixels and
/// vertices alike.
fn lit_colour(normal: [f32; 3], base: [f32; 3], surface: Surface, lights: &Lights) -> [f32; 3] {
    let n = match surface {
        Surface::Inside => normal.map(|v| -v),
        _ => normal,
    };
    let len = dot(n, n).sqrt();
    let n = if len > 1e-12 {
        n.map(|v| v / len)
    } else {
        [0.0, 0.0, 1.0]
    };
    let diffuse =
        KEY_INTENSITY * dot(n, lights.key).max(0.0) + FILL_INTENSITY * dot(n, lights.fill).max(0.0);
    let highlight = || SPECULAR * dot(n, lights.half).max(0.0).powi(SHININESS) * 255.0;
    let (light, specular) = match surface {
        Surface::Inside => (0.35 + 0.65 * diffuse, 0.0),
        Surface::Map => (0.45 + 0.55 * (AMBIENT + diffuse), highlight()),
        Surface::Outside => (AMBIENT + diffuse, highlight()),
    };
    base.map(|v| v * light + specular)
}

/// Each vertex's colour lit from outside and from inside (see [`Renderer::vertex_lighting`]).
fn vertex_colours_lit(
    normals: &[[f32; 3]],
    colours: Option<&[[u8; 3]]>,
    options: &RenderOptions,
    lights: &Lights,
) -> Vec<[[f32; 3]; 2]> {
    let inside = options.inside_colour.map(f32::from);
    normals
        .par_iter()
        .enumerate()
        .map(|(v, &n)| {
            let base = colours
                .map_or(options.surface_colour, |c| c[v])
                .map(f32::from);
            [
                lit_colour(n, base, Surface::Outside, lights),
                lit_colour(n, inside, Surface::Inside, lights),
            ]
        })
        .collect()
}

/// Mean area in pixels of `mesh`'s triangles as `camera` sees them (those in front of
/// it); `None` when none is.
fn mean_screen_area(camera: &Camera, mesh: &Mesh) -> Option<f64> {
    let (mut total, mut count) = (0f64, 0usize);
    for face in &mesh.faces {
        let [Some(a), Some(b), Some(c)] = face.map(|v| camera.project(mesh.vertices[v as usize]))
        else {
            continue;
        };
        let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        total += 0.5 * f64::from(area.abs());
        count += 1;
    }
    (count > 0).then(|| total / count as f64)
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

#[cfg(test)]
mod tests {
    use super::*;
    use hava_rng::SplitMix64;

    fn mesh(vertices: Vec<[f32; 3]>, faces: Vec<[u32; 3]>) -> Mesh {
        Mesh {
            vertices,
            faces,
            uvs: None,
            normals: None,
        }
    }

    /// A UV sphere of radius 1 wound counter-clockwise from outside; `open` leaves out
    /// the cap above that height, so its inside shows through the hole.
    fn sphere(rings: u32, segments: u32, open: Option<f32>) -> Mesh {
        let mut vertices = Vec::new();
        for r in 0..=rings {
            let theta = std::f32::consts::PI * r as f32 / rings as f32;
            for k in 0..segments {
                let phi = 2.0 * std::f32::consts::PI * k as f32 / segments as f32;
                vertices.push([
                    theta.sin() * phi.cos(),
                    theta.cos(),
                    theta.sin() * phi.sin(),
                ]);
            }
        }
        let at = |r: u32, k: u32| r * segments + k % segments;
        let mut faces = Vec::new();
        for r in 0..rings {
            if open.is_some_and(|h| vertices[at(r, 0) as usize][1] > h) {
                continue;
            }
            for k in 0..segments {
                faces.push([at(r, k), at(r, k + 1), at(r + 1, k)]);
                faces.push([at(r, k + 1), at(r + 1, k + 1), at(r + 1, k)]);
            }
        }
        mesh(vertices, faces)
    }

    /// Triangles of random size, place and winding, most of them crossing others.
    fn soup(count: usize, seed: u64) -> Mesh {
        let mut rng = SplitMix64::seeded(seed);
        let mut vertices = Vec::new();
        let mut faces = Vec::new();
        for t in 0..count as u32 {
            let centre = [0, 1, 2].map(|_| rng.range(-1.0, 1.0) as f32);
            let size = rng.range(0.02, 0.6) as f32;
            for _ in 0..3 {
                vertices.push([0, 1, 2].map(|k| centre[k] + size * rng.range(-1.0, 1.0) as f32));
            }
            faces.push([3 * t, 3 * t + 1, 3 * t + 2]);
        }
        mesh(vertices, faces)
    }

    fn both_ways(mesh: &Mesh, vertices: &[[f32; 3]], options: RenderOptions) -> usize {
        let renderer = Renderer::new(mesh, options).unwrap();
        let (plain, none_skipped) = renderer
            .rasterise_with(vertices, None, Culling::None)
            .unwrap();
        let (culled, skipped) = renderer
            .rasterise_with(vertices, None, Culling::HiddenBackFaces)
            .unwrap();
        assert_eq!(none_skipped, 0);
        let differing = plain
            .as_bytes()
            .iter()
            .zip(culled.as_bytes())
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differing, 0, "culling changed {differing} bytes");
        skipped
    }

    #[test]
    fn culling_hidden_back_faces_changes_no_pixel() {
        // A closed sphere: every back face is behind a front face.
        let closed = sphere(48, 64, None);
        let back_faces = closed.faces.len() / 2;
        for supersample in [1, 2, 3] {
            let options = RenderOptions {
                width: 160,
                height: 120,
                supersample,
                lighting: Lighting::PerPixel,
                ..RenderOptions::default()
            };
            let skipped = both_ways(&closed, &closed.vertices, options);
            // Tiles on the silhouette hold background, so those back faces are drawn.
            assert!(
                skipped > back_faces / 2,
                "{skipped} of about {back_faces} hidden back faces skipped"
            );
        }
        // An open sphere seen from above and from the side: its inside shows through.
        let open = sphere(40, 56, Some(0.6));
        for pitch_deg in [0.0, 35.0, 70.0] {
            let options = RenderOptions {
                width: 128,
                height: 128,
                camera: CameraOptions {
                    pitch_deg,
                    ..CameraOptions::default()
                },
                ..RenderOptions::default()
            };
            both_ways(&open, &open.vertices, options);
        }
        // Crossing triangles of either winding, per-vertex lighting too.
        for seed in 0..6 {
            let soup = soup(300, seed);
            for lighting in [Lighting::PerPixel, Lighting::PerVertex] {
                let options = RenderOptions {
                    width: 96,
                    height: 80,
                    lighting,
                    ..RenderOptions::default()
                };
                both_ways(&soup, &soup.vertices, options);
            }
        }
    }

    /// The AVX2 coverage loop against the scalar one, byte for byte: spheres filling the
    /// frame (rows running into the band buffers' last samples), crossing triangles of
    /// either winding, and triangles reaching far off screen on a large frame (edge
    /// functions past the `i32` lanes, which fall back to the scalar loop).
    #[test]
    fn both_coverage_loops_draw_the_same_bytes() {
        if !Coverage::Avx2.is_available() {
            hava_testkit::skip_optional("this CPU has no AVX2, only the scalar coverage loop runs");
            return;
        }
        let same = |mesh: &Mesh, options: RenderOptions| {
            let fast = Renderer::new(mesh, options).unwrap();
            assert_eq!(fast.coverage(), Coverage::Avx2);
            let scalar = fast.clone().with_coverage(Coverage::Scalar).unwrap();
            let (a, b) = (
                fast.render(&mesh.vertices).unwrap(),
                scalar.render(&mesh.vertices).unwrap(),
            );
            let differing = a
                .as_bytes()
                .iter()
                .zip(b.as_bytes())
                .filter(|(x, y)| x != y)
                .count();
            assert_eq!(
                differing, 0,
                "the coverage loops differ in {differing} bytes"
            );
        };
        for supersample in [1, 2, 3, 4] {
            for (w, h) in [(64, 64), (61, 37)] {
                let options = RenderOptions {
                    width: w,
                    height: h,
                    supersample,
                    camera: CameraOptions {
                        margin: 0.0,
                        ..CameraOptions::default()
                    },
                    ..RenderOptions::default()
                };
                same(&sphere(24, 32, None), options.clone());
                same(&sphere(20, 28, Some(0.5)), options);
            }
        }
        for seed in 0..4 {
            let options = RenderOptions {
                width: 90,
                height: 70,
                ..RenderOptions::default()
            };
            same(&soup(250, seed), options.clone());
            // Every triangle twice, the copy wound the other way: depths tie exactly, and
            // the earlier face must win in both loops.
            let mut doubled = soup(120, seed + 10);
            let flipped: Vec<[u32; 3]> = doubled.faces.iter().map(|&[a, b, c]| [a, c, b]).collect();
            doubled.faces.extend(flipped.into_iter().rev());
            same(&doubled, options);
        }
        // Slivers reaching 50 frame widths off screen on a 1200 px frame at 4 x 4 samples.
        let mut far = soup(40, 9);
        for (i, v) in far.vertices.iter_mut().enumerate() {
            if i % 3 == 0 {
                v[0] *= 100.0;
            }
        }
        far.vertices
            .extend([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0]]);
        let options = RenderOptions {
            width: 1200,
            height: 64,
            supersample: 4,
            ..RenderOptions::default()
        };
        let framed = BoundingBox {
            min: [-1.0, -1.0, -1.0],
            max: [1.0, 1.0, 1.0],
        };
        let fast = Renderer::framed_on(&far, options, &framed).unwrap();
        let scalar = fast.clone().with_coverage(Coverage::Scalar).unwrap();
        assert_eq!(
            fast.render(&far.vertices).unwrap().as_bytes(),
            scalar.render(&far.vertices).unwrap().as_bytes()
        );
    }

    #[test]
    fn coincident_triangles_show_the_earlier_one_whatever_its_facing() {
        let quad = [
            [-1.0, -1.0, 0.0],
            [1.0, -1.0, 0.0],
            [1.0, 1.0, 0.0],
            [-1.0, 1.0, 0.0],
        ];
        let front = [[0, 1, 2], [0, 2, 3]];
        let back = [[0, 2, 1], [0, 3, 2]];
        let options = RenderOptions {
            width: 64,
            height: 64,
            front_faces: FrontFaces::CounterClockwise,
            ..RenderOptions::default()
        };
        let centre = |faces: Vec<[u32; 3]>| {
            let mesh = mesh(quad.to_vec(), faces);
            let renderer = Renderer::new(&mesh, options.clone()).unwrap();
            renderer.render(&mesh.vertices).unwrap().pixel(32, 32)
        };
        let alone = |faces: &[[u32; 3]]| centre(faces.to_vec());
        let (front_alone, back_alone) = (alone(&front), alone(&back));
        assert_ne!(front_alone, back_alone);
        assert_eq!(centre([front, back].concat()), front_alone);
        assert_eq!(centre([back, front].concat()), back_alone);
    }

    #[test]
    fn rounding_matches_round() {
        let mut rng = SplitMix64::seeded(7);
        let mut values = vec![
            0.5,
            -0.5,
            1.5,
            -2.5,
            0.49999997,
            -0.49999997,
            8388607.5,
            0.0,
        ];
        values.extend((0..10_000).map(|_| rng.range(-3e7, 3e7) as f32));
        values.extend((0..10_000).map(|_| (rng.range(-64.0, 64.0) as f32 * 2.0).round() / 4.0));
        for v in values {
            assert_eq!(round_to_i64(v), v.round() as i64, "{v}");
        }
    }
}
