//! Rig descriptions: how the mouth, eyelids and brows of one template topology move.
//!
//! A rig is a small TOML file per topology (`rigs/flame.toml`). It names *points* (region
//! centroids, extreme vertices of a region along a direction, explicit vertices or
//! coordinates, each with an optional offset in mm) and vertex *groups* with weights in
//! `[0, 1]`. A group is a set of vertices (named regions of a regions file, explicit index
//! lists, or all vertices, minus excluded regions) whose weights are the product of smooth
//! geometric falloffs: a `plane` ramp (signed distance from a point along a normal, from
//! `from_mm` to `to_mm`) or a `sphere` (1 within `from_mm` of a point, 0 beyond `to_mm`).
//! Rules are resolved at run time on the actual template, so a rig for a licensed topology
//! (FLAME) stores no vertex data of it: only region names and geometry.
//!
//! ```toml
//! name = "example"
//! units_per_mm = 0.001          # mesh units per millimetre (metres here)
//! regions_file = "masks.pkl"    # relative to the rig file; optional
//! up = [0.0, 1.0, 0.0]
//! forward = [0.0, 0.0, 1.0]
//! [points]
//! mouth = { centroid = ["lips"] }
//! jaw_pivot = { centroid = ["left_ear", "right_ear"], offset_mm = [0.0, -10.0, 25.0] }
//! [groups.lower_lip]
//! regions = ["lips"]
//! falloff = [{ kind = "plane", point = "mouth", normal = [0.0, -1.0, 0.0], from_mm = -0.5, to_mm = 1.5 }]
//! [jaw]
//! pivot = "jaw_pivot"
//! axis = [1.0, 0.0, 0.0]
//! max_deg = 13.0
//! group = "jaw"
//! ```
//! (`[lips]`, `[[eyes]]`, `[blink]`, `[brows]`, `[pose]`: see [`RigSpec`] and `rigs/flame.toml`.)

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hava_mesh::regions::Regions;
use serde::Deserialize;

mod error;

pub use error::{Result, RigError};

/// The default face's rig (`assets/face/rig.toml`), built in for 468-vertex meshes.
pub const DEFAULT_FACE_RIG_TOML: &str = include_str!("../../../assets/face/rig.toml");
/// Vertices of the default face (MediaPipe's canonical face mesh).
pub const DEFAULT_FACE_VERTICES: usize = 468;
/// Where [`DEFAULT_FACE_RIG_TOML`] comes from, for messages.
pub const DEFAULT_FACE_RIG_ORIGIN: &str = "assets/face/rig.toml (built in)";

/// A rig file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSpec {
    pub name: String,
    /// Expected vertex count of the topology (checked when given).
    pub vertices: Option<usize>,
    /// Mesh units per millimetre (0.001 for metres, 0.1 for centimetres).
    pub units_per_mm: f64,
    /// Regions file (FLAME_masks.pkl style pickle of name -> indices), relative to the rig.
    pub regions_file: Option<String>,
    pub up: [f64; 3],
    pub forward: [f64; 3],
    #[serde(default)]
    pub points: BTreeMap<String, PointSpec>,
    #[serde(default)]
    pub groups: BTreeMap<String, GroupSpec>,
    pub jaw: JawSpec,
    pub lips: LipsSpec,
    #[serde(default)]
    pub eyes: Vec<EyeSpec>,
    pub blink: Option<BlinkSpec>,
    pub brows: Option<BrowSpec>,
    pub pose: Option<PoseSpec>,
    /// Vertices that articulation metrics track (`hava eval`): `upper_lip` / `lower_lip`
    /// (the inner-lip midline pair whose distance is the lip gap), `left_corner` /
    /// `right_corner` (mouth width), `left_eye` / `right_eye` (the inter-ocular scale).
    #[serde(default)]
    pub landmarks: BTreeMap<String, LandmarkSpec>,
}

/// A tracked vertex: exactly one of `vertex` (an explicit index, for topologies whose
/// indices may be committed) and `nearest` (the vertex nearest a named point, among the
/// vertices of `group` with weight >= 0.5 when a group is given; resolved on the template,
/// so a licensed topology's rig names no vertex).
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct LandmarkSpec {
    pub vertex: Option<u32>,
    pub nearest: Option<String>,
    pub group: Option<String>,
    /// Measure `nearest` in the front view (the up/right plane, depth ignored), as a lip
    /// contour is seen: FLAME's lips region also holds the mouth's inner surface, which
    /// lies nearer a point behind the seam than the lips' own front.
    #[serde(default)]
    pub in_plane: bool,
}

/// A named point: exactly one of `centroid`, `extreme`, `vertex`, `at`; plus `offset_mm`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PointSpec {
    /// Centroid of the union of these regions.
    pub centroid: Option<Vec<String>>,
    /// The vertex of this region furthest along `direction`.
    pub extreme: Option<String>,
    pub direction: Option<[f64; 3]>,
    /// An explicit vertex (for topologies whose indices may be committed).
    pub vertex: Option<u32>,
    /// Explicit coordinates in mesh units.
    pub at: Option<[f64; 3]>,
    /// Offset in mm along the mesh axes.
    pub offset_mm: Option<[f64; 3]>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct GroupSpec {
    /// Union of these named regions.
    #[serde(default)]
    pub regions: Vec<String>,
    /// Explicit vertex indices, added to the union.
    #[serde(default)]
    pub indices: Vec<u32>,
    /// Start from every vertex.
    #[serde(default)]
    pub all: bool,
    /// Regions removed from the union.
    #[serde(default)]
    pub exclude: Vec<String>,
    /// Weight factors, multiplied.
    #[serde(default)]
    pub falloff: Vec<Falloff>,
}

/// A smooth weight factor (smoothstep ramps).
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Falloff {
    /// Signed distance `s = (p - point) . normal` in mm: 0 at `from_mm`, 1 at `to_mm`
    /// (either order).
    Plane {
        point: String,
        normal: [f64; 3],
        from_mm: f64,
        to_mm: f64,
    },
    /// Distance from `point` in mm: 1 within `from_mm`, 0 beyond `to_mm`.
    Sphere {
        point: String,
        from_mm: f64,
        to_mm: f64,
    },
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JawSpec {
    pub pivot: String,
    /// Rotation axis; a positive angle opens the mouth.
    pub axis: [f64; 3],
    pub max_deg: f64,
    pub group: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LipsSpec {
    /// Mouth centre (lateral direction is measured from here).
    pub centre: String,
    pub upper: String,
    pub lower: String,
    /// Lips and surrounding skin that protrude when rounding.
    pub area: String,
    /// Corner groups, combined by maximum (the side is taken from each vertex's position).
    pub corners: Vec<String>,
    pub protrude_mm: f64,
    pub narrow_mm: f64,
    pub spread_mm: f64,
    pub bite_up_mm: f64,
    pub bite_back_mm: f64,
    pub press_mm: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EyeSpec {
    /// Eyeball centre: the lids rotate about it.
    pub centre: String,
    pub upper_lid: String,
    pub lower_lid: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlinkSpec {
    /// Upper-lid rotation at a full blink (degrees).
    pub upper_deg: f64,
    /// Lower-lid rotation at a full blink (degrees, raising it).
    pub lower_deg: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BrowSpec {
    pub group: String,
    pub raise_mm: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Head rotation pivot (point name); default: hava-pose's default pivot.
    pub pivot: Option<String>,
}

/// Sparse weights of one group.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Group {
    pub vertices: Vec<u32>,
    pub weights: Vec<f32>,
}

impl Group {
    /// Dense weights (0 outside the group).
    pub fn dense(&self, n: usize) -> Vec<f32> {
        let mut w = vec![0.0; n];
        for (&v, &x) in self.vertices.iter().zip(&self.weights) {
            w[v as usize] = x;
        }
        w
    }

    /// Weighted centroid of the group's vertices in `positions`.
    pub fn centroid(&self, positions: &[[f32; 3]]) -> [f64; 3] {
        let mut sum = [0.0; 3];
        let mut total = 0.0;
        for (&v, &w) in self.vertices.iter().zip(&self.weights) {
            let p = positions[v as usize];
            for c in 0..3 {
                sum[c] += f64::from(w) * f64::from(p[c]);
            }
            total += f64::from(w);
        }
        sum.map(|s| s / total.max(1e-12))
    }
}

/// A rig resolved on one template: points in mesh units, unit axes, weighted groups.
#[derive(Debug, Clone)]
pub struct ResolvedRig {
    pub spec: RigSpec,
    pub num_vertices: usize,
    pub points: BTreeMap<String, [f64; 3]>,
    pub groups: BTreeMap<String, Group>,
    pub up: [f64; 3],
    pub forward: [f64; 3],
    /// `up x forward`.
    pub right: [f64; 3],
    /// The rig's `[landmarks]`, each resolved to one vertex index.
    pub landmarks: BTreeMap<String, u32>,
}

/// A rig file read from disk, with its directory for relative paths.
#[derive(Debug, Clone)]
pub struct Rig {
    pub path: PathBuf,
    pub spec: RigSpec,
}

/// `v` scaled to unit length; `None` when it has none.
pub fn normalize(v: [f64; 3]) -> Option<[f64; 3]> {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (n > 1e-12 && n.is_finite()).then(|| v.map(|c| c / n))
}

pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

impl Rig {
    /// Reads and checks a rig file (syntax, names used by the motion sections exist).
    pub fn load(path: impl AsRef<Path>) -> Result<Rig> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| RigError::io(path, e))?;
        Rig::from_toml(&text, path)
    }

    /// The built-in default face rig.
    pub fn default_face() -> Result<Rig> {
        Rig::from_toml(DEFAULT_FACE_RIG_TOML, Path::new(DEFAULT_FACE_RIG_ORIGIN))
    }

    /// The rig for meshes of `vertices` vertices: the file at `path`, else the built-in
    /// default face rig when the count is the default face's; `None` otherwise.
    pub fn load_or_default(path: Option<&Path>, vertices: usize) -> Result<Option<Rig>> {
        match path {
            Some(path) => Rig::load(path).map(Some),
            None if vertices == DEFAULT_FACE_VERTICES => Rig::default_face().map(Some),
            None => Ok(None),
        }
    }

    /// Resolves the rig on `template` with its regions (`regions_override`, else the rig's
    /// own `regions_file`), in one call.
    pub fn resolve_with_regions(
        &self,
        template: &[[f32; 3]],
        regions_override: Option<&Path>,
    ) -> Result<ResolvedRig> {
        let regions = self.load_regions(regions_override, template.len())?;
        self.resolve(template, &regions)
    }

    /// Parses rig TOML; `path` is used for messages and relative paths.
    pub fn from_toml(text: &str, path: &Path) -> Result<Rig> {
        let spec: RigSpec = toml::from_str(text)
            .map_err(|e| RigError::rig(path, e.to_string().replace('\n', " ")))?;
        let rig = Rig {
            path: path.to_path_buf(),
            spec,
        };
        rig.check_names()?;
        Ok(rig)
    }

    fn check_names(&self) -> Result<()> {
        let s = &self.spec;
        let err = |m: String| RigError::rig(&self.path, m);
        if !(s.units_per_mm.is_finite() && s.units_per_mm > 0.0) {
            return Err(err(format!("units_per_mm {} must be > 0", s.units_per_mm)));
        }
        let group = |name: &str, what: &str| {
            if s.groups.contains_key(name) {
                Ok(())
            } else {
                Err(err(format!(
                    "{what} refers to group {name:?}, which is not defined"
                )))
            }
        };
        let point = |name: &str, what: &str| {
            if s.points.contains_key(name) {
                Ok(())
            } else {
                Err(err(format!(
                    "{what} refers to point {name:?}, which is not defined"
                )))
            }
        };
        group(&s.jaw.group, "jaw.group")?;
        point(&s.jaw.pivot, "jaw.pivot")?;
        point(&s.lips.centre, "lips.centre")?;
        for (g, what) in [
            (&s.lips.upper, "lips.upper"),
            (&s.lips.lower, "lips.lower"),
            (&s.lips.area, "lips.area"),
        ] {
            group(g, what)?;
        }
        for g in &s.lips.corners {
            group(g, "lips.corners")?;
        }
        for eye in &s.eyes {
            point(&eye.centre, "eyes.centre")?;
            group(&eye.upper_lid, "eyes.upper_lid")?;
            group(&eye.lower_lid, "eyes.lower_lid")?;
        }
        if let Some(b) = &s.brows {
            group(&b.group, "brows.group")?;
        }
        if let Some(Some(p)) = s.pose.as_ref().map(|p| p.pivot.as_ref()) {
            point(p, "pose.pivot")?;
        }
        for (name, g) in &s.groups {
            for f in &g.falloff {
                let (Falloff::Plane { point: p, .. } | Falloff::Sphere { point: p, .. }) = f;
                point(p, &format!("group {name:?} falloff"))?;
            }
        }
        for (name, l) in &s.landmarks {
            let what = format!("landmark {name:?}");
            match (&l.vertex, &l.nearest) {
                (Some(_), None) if l.group.is_none() && !l.in_plane => {}
                (None, Some(p)) => {
                    point(p, &what)?;
                    if let Some(g) = &l.group {
                        group(g, &what)?;
                    }
                }
                _ => {
                    return Err(err(format!(
                        "{what} needs exactly one of vertex, nearest (group and in_plane only with nearest)"
                    )));
                }
            }
        }
        if normalize(s.up).is_none() || normalize(s.forward).is_none() {
            return Err(err("up and forward must be non-zero".into()));
        }
        Ok(())
    }

    /// The regions file to use: `override_path`, else the rig's `regions_file` relative to
    /// the rig. `None` when neither is set.
    pub fn regions_path(&self, override_path: Option<&Path>) -> Option<PathBuf> {
        override_path.map(Path::to_path_buf).or_else(|| {
            self.spec.regions_file.as_ref().map(|f| {
                let f = Path::new(f);
                if f.is_absolute() {
                    f.to_path_buf()
                } else {
                    self.path.parent().unwrap_or(Path::new(".")).join(f)
                }
            })
        })
    }

    /// Loads the regions (if the rig uses any) for a template of `num_vertices` vertices.
    pub fn load_regions(
        &self,
        override_path: Option<&Path>,
        num_vertices: usize,
    ) -> Result<Regions> {
        let uses_regions = self
            .spec
            .groups
            .values()
            .any(|g| !g.regions.is_empty() || !g.exclude.is_empty())
            || self
                .spec
                .points
                .values()
                .any(|p| p.centroid.is_some() || p.extreme.is_some());
        if !uses_regions {
            return Ok(Regions::new(num_vertices));
        }
        let path = self.regions_path(override_path).ok_or_else(|| {
            RigError::rig(
                &self.path,
                "the rig refers to named regions but names no regions_file; pass a regions file",
            )
        })?;
        if !path.exists() {
            return Err(RigError::rig(
                &self.path,
                format!(
                    "regions file {} not found (pass the regions file explicitly, e.g. FLAME_masks.pkl)",
                    path.display()
                ),
            ));
        }
        Ok(Regions::from_pickle(&path, num_vertices)?)
    }

    /// Resolves points and groups on `template`.
    pub fn resolve(&self, template: &[[f32; 3]], regions: &Regions) -> Result<ResolvedRig> {
        let s = &self.spec;
        let n = template.len();
        let on = Resolver {
            rig: self,
            template,
            regions,
        };
        if let Some(expected) = s.vertices
            && expected != n
        {
            return Err(on.err(format!(
                "rig is for meshes of {expected} vertices, the template has {n}"
            )));
        }
        let mut points = BTreeMap::new();
        for (name, p) in &s.points {
            points.insert(name.clone(), on.point(name, p)?);
        }
        let mut groups = BTreeMap::new();
        for (name, g) in &s.groups {
            groups.insert(name.clone(), on.group(name, g, &points)?);
        }
        let up = normalize(s.up).expect("checked on load");
        let forward = normalize(s.forward).expect("checked on load");
        let right = normalize(cross(up, forward))
            .ok_or_else(|| on.err("up and forward must not be parallel".into()))?;
        let mut landmarks = BTreeMap::new();
        for (name, l) in &s.landmarks {
            let vertex = on.landmark(name, l, &points, &groups, forward)?;
            landmarks.insert(name.clone(), vertex);
        }
        Ok(ResolvedRig {
            spec: s.clone(),
            num_vertices: n,
            points,
            groups,
            up,
            forward,
            right,
            landmarks,
        })
    }
}

/// A rig's points, groups and landmarks being found on one template.
struct Resolver<'a> {
    rig: &'a Rig,
    template: &'a [[f32; 3]],
    regions: &'a Regions,
}

impl Resolver<'_> {
    fn err(&self, message: String) -> RigError {
        RigError::rig(&self.rig.path, message)
    }

    fn region(&self, name: &str) -> Result<&[u32]> {
        self.regions.get(name).ok_or_else(|| {
            self.err(format!(
                "region {name:?} is not in the regions file (it has: {})",
                self.regions.names().collect::<Vec<_>>().join(", ")
            ))
        })
    }

    fn pos(&self, v: u32) -> [f64; 3] {
        self.template[v as usize].map(f64::from)
    }

    /// A point: a centroid of regions, a region's extreme vertex along a direction, a
    /// vertex or a position, then its offset.
    fn point(&self, name: &str, p: &PointSpec) -> Result<[f64; 3]> {
        let n = self.template.len();
        let chosen = [
            p.centroid.is_some(),
            p.extreme.is_some(),
            p.vertex.is_some(),
            p.at.is_some(),
        ]
        .iter()
        .filter(|&&b| b)
        .count();
        if chosen != 1 {
            return Err(self.err(format!(
                "point {name:?} needs exactly one of centroid, extreme, vertex, at"
            )));
        }
        let mut at = if let Some(names) = &p.centroid {
            let mut set: Vec<u32> = Vec::new();
            for r in names {
                set.extend_from_slice(self.region(r)?);
            }
            set.sort_unstable();
            set.dedup();
            if set.is_empty() {
                return Err(self.err(format!("point {name:?}: its regions are empty")));
            }
            let mut sum = [0.0; 3];
            for &v in &set {
                let q = self.pos(v);
                for c in 0..3 {
                    sum[c] += q[c];
                }
            }
            sum.map(|x| x / set.len() as f64)
        } else if let Some(r) = &p.extreme {
            let dir = p.direction.and_then(normalize).ok_or_else(|| {
                self.err(format!(
                    "point {name:?}: extreme needs a non-zero direction"
                ))
            })?;
            let best = self
                .region(r)?
                .iter()
                .copied()
                .max_by(|&a, &b| dot(self.pos(a), dir).total_cmp(&dot(self.pos(b), dir)))
                .ok_or_else(|| self.err(format!("point {name:?}: region {r:?} is empty")))?;
            self.pos(best)
        } else if let Some(v) = p.vertex {
            if v as usize >= n {
                return Err(self.err(format!(
                    "point {name:?}: vertex {v} is out of range for {n} vertices"
                )));
            }
            self.pos(v)
        } else {
            p.at.expect("one of the four is set")
        };
        if let Some(o) = p.offset_mm {
            for c in 0..3 {
                at[c] += o[c] * self.rig.spec.units_per_mm;
            }
        }
        Ok(at)
    }

    /// A group: its member vertices (regions, indices, exclusions) weighted by its falloffs.
    fn group(
        &self,
        name: &str,
        g: &GroupSpec,
        points: &BTreeMap<String, [f64; 3]>,
    ) -> Result<Group> {
        let n = self.template.len();
        let mut member = vec![g.all; n];
        for r in &g.regions {
            for &v in self.region(r)? {
                member[v as usize] = true;
            }
        }
        for &v in &g.indices {
            if v as usize >= n {
                return Err(self.err(format!(
                    "group {name:?}: vertex {v} is out of range for {n} vertices"
                )));
            }
            member[v as usize] = true;
        }
        for r in &g.exclude {
            for &v in self.region(r)? {
                member[v as usize] = false;
            }
        }
        let mut group = Group::default();
        for (v, _) in member.iter().enumerate().filter(|(_, m)| **m) {
            let p = self.pos(v as u32);
            let mut w = 1.0f64;
            for f in &g.falloff {
                w *= self.falloff(name, f, p, points)?;
            }
            if w > 1e-4 {
                group.vertices.push(v as u32);
                group.weights.push(w as f32);
            }
        }
        if group.vertices.is_empty() {
            return Err(self.err(format!(
                "group {name:?} resolves to no vertices on this template (check its regions and falloffs)"
            )));
        }
        Ok(group)
    }

    /// The weight a falloff of group `name` gives the position `p`.
    fn falloff(
        &self,
        name: &str,
        f: &Falloff,
        p: [f64; 3],
        points: &BTreeMap<String, [f64; 3]>,
    ) -> Result<f64> {
        let mm = self.rig.spec.units_per_mm;
        Ok(match f {
            Falloff::Plane {
                point,
                normal,
                from_mm,
                to_mm,
            } => {
                let nrm = normalize(*normal).ok_or_else(|| {
                    self.err(format!("group {name:?}: plane normal must be non-zero"))
                })?;
                let c = points[point];
                let d = dot([p[0] - c[0], p[1] - c[1], p[2] - c[2]], nrm) / mm;
                if from_mm == to_mm {
                    f64::from(u8::from(d >= *to_mm))
                } else {
                    smoothstep((d - from_mm) / (to_mm - from_mm))
                }
            }
            Falloff::Sphere {
                point,
                from_mm,
                to_mm,
            } => {
                let c = points[point];
                let d = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2))
                    .sqrt()
                    / mm;
                if to_mm <= from_mm {
                    f64::from(u8::from(d <= *from_mm))
                } else {
                    1.0 - smoothstep((d - from_mm) / (to_mm - from_mm))
                }
            }
        })
    }

    /// A landmark's vertex: given, or the one nearest a point (within a group's core, in the
    /// plane across `forward` when `in_plane`).
    fn landmark(
        &self,
        name: &str,
        l: &LandmarkSpec,
        points: &BTreeMap<String, [f64; 3]>,
        groups: &BTreeMap<String, Group>,
        forward: [f64; 3],
    ) -> Result<u32> {
        let n = self.template.len();
        match (l.vertex, &l.nearest) {
            (Some(v), _) if (v as usize) < n => Ok(v),
            (Some(v), _) => Err(self.err(format!(
                "landmark {name:?}: vertex {v} is out of range for {n} vertices"
            ))),
            (None, Some(p)) => {
                let c = points[p];
                let candidates: Vec<u32> = match &l.group {
                    Some(g) => {
                        let g = &groups[g];
                        g.vertices
                            .iter()
                            .zip(&g.weights)
                            .filter(|(_, w)| **w >= 0.5)
                            .map(|(v, _)| *v)
                            .collect()
                    }
                    None => (0..n as u32).collect(),
                };
                let dist = |v: u32| {
                    let q = self.pos(v);
                    let d = [q[0] - c[0], q[1] - c[1], q[2] - c[2]];
                    let depth = if l.in_plane { dot(d, forward) } else { 0.0 };
                    dot(d, d) - depth * depth
                };
                candidates
                    .into_iter()
                    .min_by(|&a, &b| dist(a).total_cmp(&dist(b)))
                    .ok_or_else(|| {
                        self.err(format!(
                            "landmark {name:?}: its group has no vertex of weight >= 0.5"
                        ))
                    })
            }
            (None, None) => Err(self.err(format!(
                "landmark {name:?} needs exactly one of vertex, nearest"
            ))),
        }
    }
}

impl ResolvedRig {
    /// The rig resolved on `base`, carried onto `template` (the same topology, e.g. a
    /// subject's head made from `base`): groups and weights stay those of `base`, and each
    /// point moves with the surface around it (the inverse-distance-weighted displacement
    /// of its 8 nearest base vertices). Resolving on the deformed template instead would
    /// move every vertex against fixed `at` points and plane falloffs only a few mm wide:
    /// measured on the default face, one subject's lower lip left the jaw group entirely
    /// (its mouth never opened) while others' opened by up to 20 mm.
    pub fn carried_to(&self, base: &[[f32; 3]], template: &[[f32; 3]]) -> Result<ResolvedRig> {
        if base.len() != self.num_vertices || template.len() != self.num_vertices {
            return Err(RigError::Mismatch(format!(
                "rig resolved for {} vertices, carried from {} to {}",
                self.num_vertices,
                base.len(),
                template.len()
            )));
        }
        const NEAREST: usize = 8;
        let mut out = self.clone();
        for p in out.points.values_mut() {
            let mut near: Vec<(f64, usize)> = base
                .iter()
                .enumerate()
                .map(|(i, b)| {
                    let d = (0..3)
                        .map(|k| (f64::from(b[k]) - p[k]).powi(2))
                        .sum::<f64>();
                    (d.sqrt(), i)
                })
                .collect();
            let k = NEAREST.min(near.len());
            if k == 0 {
                continue;
            }
            near.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
            let (mut shift, mut total) = ([0.0f64; 3], 0.0f64);
            for &(d, i) in &near[..k] {
                let w = 1.0 / (d + 1e-9);
                for c in 0..3 {
                    shift[c] += w * (f64::from(template[i][c]) - f64::from(base[i][c]));
                }
                total += w;
            }
            for c in 0..3 {
                p[c] += shift[c] / total;
            }
        }
        Ok(out)
    }

    pub fn group(&self, name: &str) -> &Group {
        &self.groups[name]
    }

    pub fn point(&self, name: &str) -> [f64; 3] {
        self.points[name]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"
name = "tiny"
units_per_mm = 1.0
up = [0.0, 1.0, 0.0]
forward = [0.0, 0.0, 1.0]
[points]
mouth = { at = [0.0, 0.0, 0.0] }
pivot = { vertex = 0, offset_mm = [0.0, 0.0, -10.0] }
[groups.below]
all = true
falloff = [{ kind = "plane", point = "mouth", normal = [0.0, -1.0, 0.0], from_mm = 0.0, to_mm = 2.0 }]
[groups.above]
indices = [2]
[groups.near]
all = true
falloff = [{ kind = "sphere", point = "mouth", from_mm = 1.0, to_mm = 3.0 }]
[jaw]
pivot = "pivot"
axis = [1.0, 0.0, 0.0]
max_deg = 10.0
group = "below"
[lips]
centre = "mouth"
upper = "above"
lower = "below"
area = "near"
corners = ["near"]
protrude_mm = 1.0
narrow_mm = 1.0
spread_mm = 1.0
bite_up_mm = 1.0
bite_back_mm = 1.0
press_mm = 0.5
"#;

    #[test]
    fn explicit_indices_and_geometric_rules_resolve_to_smooth_weights() {
        let rig = Rig::from_toml(SMALL, Path::new("tiny.toml")).unwrap();
        let verts = [
            [0.0f32, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -5.0, 0.0],
        ];
        let r = rig.resolve(&verts, &Regions::new(4)).unwrap();
        assert_eq!(r.point("pivot"), [0.0, 0.0, -10.0]);
        let below = r.group("below").dense(4);
        assert_eq!(below[0], 0.0);
        assert!(
            (below[1] - 0.5).abs() < 1e-6,
            "smoothstep midpoint: {below:?}"
        );
        assert_eq!(below[3], 1.0);
        assert_eq!(r.group("above").vertices, vec![2]);
        let near = r.group("near").dense(4);
        assert_eq!((near[0], near[1], near[3]), (1.0, 1.0, 0.0));
        assert_eq!(r.right, [1.0, 0.0, 0.0]);
    }

    #[test]
    fn a_rig_carried_to_a_deformed_head_keeps_its_weights_and_moves_its_points() {
        let rig = Rig::from_toml(SMALL, Path::new("tiny.toml")).unwrap();
        let base = [
            [0.0f32, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -5.0, 0.0],
        ];
        // The head moved up by 2: resolving on it would move every vertex against the
        // fixed `mouth` point and change the plane falloff's weights.
        let moved: Vec<[f32; 3]> = base.iter().map(|v| [v[0], v[1] + 2.0, v[2]]).collect();
        let on_base = rig.resolve(&base, &Regions::new(4)).unwrap();
        let carried = on_base.carried_to(&base, &moved).unwrap();
        assert_eq!(carried.groups, on_base.groups);
        let (m0, m1) = (on_base.point("mouth"), carried.point("mouth"));
        assert!(
            (m1[1] - m0[1] - 2.0).abs() < 1e-9 && m1[0] == m0[0],
            "{m1:?}"
        );
        let p = carried.point("pivot");
        assert!(
            (p[1] - 2.0).abs() < 1e-9 && (p[2] + 10.0).abs() < 1e-9,
            "{p:?}"
        );
        let resolved_on_moved = rig.resolve(&moved, &Regions::new(4)).unwrap();
        assert_ne!(resolved_on_moved.groups["below"], on_base.groups["below"]);
        assert!(on_base.carried_to(&base[..3], &moved).is_err());
    }

    #[test]
    fn bad_rigs_give_one_line_errors_naming_the_file() {
        let cases = [
            (
                SMALL.replace("group = \"below\"", "group = \"nope\""),
                "nope",
            ),
            (
                SMALL.replace("max_deg = 10.0", "max_deg = \"x\""),
                "max_deg",
            ),
            (
                SMALL.replace("units_per_mm = 1.0", "units_per_mm = 0.0"),
                "units_per_mm",
            ),
            (SMALL.replace("[lips]", "[lipz]"), "lipz"),
        ];
        for (text, needle) in cases {
            let e = Rig::from_toml(&text, Path::new("dir/bad.toml"))
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with("dir/bad.toml: rig:") && e.contains(needle) && !e.contains('\n'),
                "{e}"
            );
        }
        let rig = Rig::from_toml(SMALL, Path::new("tiny.toml")).unwrap();
        let e = rig
            .resolve(&[[0.0; 3]; 1], &Regions::new(1))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("group"),
            "out-of-range index or empty group: {e}"
        );
        let regions_rig = SMALL.replace("indices = [2]", "regions = [\"lips\"]");
        let rig = Rig::from_toml(&regions_rig, Path::new("r.toml")).unwrap();
        let e = rig.load_regions(None, 4).unwrap_err().to_string();
        assert!(e.contains("r.toml") && e.contains("regions_file"), "{e}");
        let verts = [[0.0f32; 3]; 4];
        let e = rig
            .resolve(&verts, &Regions::new(4))
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"lips\""), "{e}");
    }
}
