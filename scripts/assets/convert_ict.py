"""Derives hava's ICT head asset (assets/ict/) from ICT-FaceKit's Face Model Light (MIT).

Usage (from the repository root; needs numpy and scipy, see scripts/fixtures/requirements.txt):

    python3 scripts/assets/convert_ict.py                  # (re)write assets/ict/
    python3 scripts/assets/convert_ict.py --check          # fail if assets/ict/ differs
    python3 scripts/assets/convert_ict.py --source DIR     # an unpacked FaceXModel/ folder

By default it unpacks ../shared/assets/ict-facekit/FaceXModel.tar.xz into a temporary folder.

What it writes:
- `ict_head.npz` (numpy.savez_compressed; metres, +y up, +z toward the viewer, +x the
  subject's left, as the default face):
  - `neutral` f32 [26719, 3]: the generic neutral head.
  - `triangles` u32 [T, 3] and `triangle_material` u8 [T]: the OBJ's quads and triangles
    split into triangles (fan), each with its `usemtl` material (names in the JSON).
  - expression shapes (the 53 ARKit-named shapes, each minus the neutral), sparse and
    quantised: `expression_offsets` u32 [54] into `expression_vertices` u16 [nnz] and
    `expression_deltas` i16 [nnz, 3]; shape k's delta for its listed vertices is
    `expression_deltas[a:b] * expression_scale[k]` (metres per unit; |delta| < 0.01 mm
    dropped, quantisation step <= 2 um).
  - `identity_deltas` i16 [K, 26719, 3] with `identity_scale` f32 [K]: the leading K identity
    PCA modes (ICT orders them by variance; weights ~ N(0, 1)).
  - `landmark_triangle` u32 [468], `landmark_barycentric` f32 [468, 3]: each vertex of the
    default face (MediaPipe's canonical face, assets/face/) as a point on an ICT face
    triangle, so any ICT shape gives the 468 landmark positions (`sum_j b_j * v[tri_j]`).
  - `multipie68_vertices` u32 [68]: ICT's own Multi-PIE 68-point landmark vertices.
  - `mediapipe68` u32 [68, 2]: the usual MediaPipe -> 68-point subset (each 68-point
    landmark the mean of two canonical-face vertices; the same vertex twice where one
    suffices), the table PeizhiYan/Mediapipe_2_Dlib_Landmarks publishes.
- `ict_head.json`: expression and material names, material colours (the MTL's Kd), vertex
  ranges of the geometry parts (ICT's README tables), provenance and the fit's report.
- `LICENSE` (ICT-FaceKit's MIT licence) and `NOTICE` (what was derived, how).

The correspondence fit (468 canonical-face vertices -> points on the ICT face surface):
1. A similarity transform (Umeyama) takes the canonical face's 68-point subset onto ICT's
   68 landmark vertices, using the inner points (brows, nose, eyes, mouth: 17..67).
2. A smoothed 3-D thin-plate spline (kernel |r|, plus an affine part) warps the aligned
   face so that all 68 subset points move onto ICT's landmarks (smoothing LAMBDA).
3. Every warped vertex is projected to the closest point of the ICT face region's
   triangles. Near the mouth the two lips touch in ICT's neutral, so a vertex of the
   canonical face's upper lip (above its inner-lip seam) may only land on ICT triangles
   above ICT's seam, and a lower-lip vertex only below.
The check: leave-one-out over the 68 landmarks (each one's warp fitted without it, the
point then projected and compared with ICT's vertex), reported per facial part, and the
same distances for the final correspondence. The contour (jaw line) of a 68-point markup is
a silhouette in the image, not a fixed skin point, so it is reported apart.
"""

import argparse
import io
import json
import pathlib
import sys
import tarfile
import tempfile

import numpy as np
from scipy.spatial import cKDTree

REPO = pathlib.Path(__file__).resolve().parents[2]
DEFAULT_ARCHIVE = REPO.parent / "shared/assets/ict-facekit/FaceXModel.tar.xz"
OUT = REPO / "assets/ict"
CANONICAL = REPO / "assets/face/canonical_face.obj"

CM = 0.01  # ICT's OBJ files are in centimetres.
IDENTITY_MODES = 40
DROP_BELOW_M = 1e-5
LAMBDA = 1e-3

# ICT README "Face Model Topology": geometry parts as inclusive vertex ranges.
PARTS = [
    ("face", 0, 9408),
    ("head_and_neck", 9409, 11247),
    ("mouth_socket", 11248, 13293),
    ("eye_socket_left", 13294, 13677),
    ("eye_socket_right", 13678, 14061),
    ("gums_and_tongue", 14062, 17038),
    ("teeth", 17039, 21450),
    ("eyeball_left", 21451, 23020),
    ("eyeball_right", 23021, 24590),
    ("lacrimal_fluid_left", 24591, 24794),
    ("lacrimal_fluid_right", 24795, 24998),
    ("eye_blend_left", 24999, 25022),
    ("eye_blend_right", 25023, 25046),
    ("eye_occlusion_left", 25047, 25198),
    ("eye_occlusion_right", 25199, 25350),
    ("eyelashes_left", 25351, 26034),
    ("eyelashes_right", 26035, 26718),
]
FACE_VERTICES = 9409

# MediaPipe canonical-face vertices for the 68-point markup (two per point, averaged).
MEDIAPIPE68 = [
    [127], [234], [93], [132, 58], [58, 172], [136], [150], [176], [152],
    [400], [379], [365], [397, 288], [361], [323], [454], [356],
    [70], [63], [105], [66], [107],
    [336], [296], [334], [293], [300],
    [168, 6], [197, 195], [5], [4], [75], [97], [2], [326], [305],
    [33], [160], [158], [133], [153], [144],
    [362], [385], [387], [263], [373], [380],
    [61], [39], [37], [0], [267], [269], [291],
    [321], [314], [17], [84], [91],
    [78], [82], [13], [312], [308],
    [317], [14], [87],
]
GROUPS68 = {
    "contour": range(0, 17),
    "brows": range(17, 27),
    "nose": range(27, 36),
    "eyes": range(36, 48),
    "mouth": range(48, 68),
}
# The canonical face's inner-lip contour (MediaPipe FACEMESH_LIPS inner ring), corner to corner.
CANONICAL_INNER_UPPER = [78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308]
CANONICAL_INNER_LOWER = [78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308]
# ICT's inner-lip seam from its 68 landmarks (60 and 64 the corners).
ICT_INNER_UPPER = [60, 61, 62, 63, 64]
ICT_INNER_LOWER = [60, 67, 66, 65, 64]


def parse_obj(text):
    """Vertices, polygons (vertex index lists) and each polygon's material name."""
    vertices, polygons, materials = [], [], []
    material = ""
    for line in text.splitlines():
        if line.startswith("v "):
            vertices.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            polygons.append([int(c.split("/")[0]) - 1 for c in line.split()[1:]])
            materials.append(material)
        elif line.startswith("usemtl "):
            material = line.split(None, 1)[1].strip()
    return np.asarray(vertices, dtype=np.float64), polygons, materials


def parse_mtl(text):
    colours, name = {}, None
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "newmtl":
            name = parts[1]
            colours[name] = [0.6, 0.6, 0.6]
        elif parts[0] == "Kd" and name is not None:
            colours[name] = [float(x) for x in parts[1:4]]
    return colours


def read_vertices(path):
    return parse_obj(pathlib.Path(path).read_text())[0] * CM


def umeyama(src, dst):
    """Similarity (s, R, t) minimising |s R src + t - dst|^2."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    u, sig, vt = np.linalg.svd(b.T @ a / len(src))
    d = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        d[-1] = -1
    rot = u @ np.diag(d) @ vt
    scale = (sig * d).sum() / (a**2).sum(1).mean()
    return scale, rot, mu_d - scale * rot @ mu_s


def tps_fit(src, dst, smoothing):
    """3-D thin-plate spline (kernel |r|) from src to dst points; returns a warp function."""
    n = len(src)
    k = np.linalg.norm(src[:, None] - src[None], axis=2) + smoothing * np.eye(n)
    p = np.hstack([np.ones((n, 1)), src])
    a = np.zeros((n + 4, n + 4))
    a[:n, :n], a[:n, n:], a[n:, :n] = k, p, p.T
    rhs = np.vstack([dst, np.zeros((4, 3))])
    coef = np.linalg.solve(a, rhs)
    w, affine = coef[:n], coef[n:]

    def warp(x):
        kx = np.linalg.norm(x[:, None] - src[None], axis=2)
        return kx @ w + np.hstack([np.ones((len(x), 1)), x]) @ affine

    return warp


def closest_on_triangles(p, a, b, c):
    """Closest points on triangles (a, b, c) [M, 3] to the point p: (points, barycentrics)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(1), (ac * ap).sum(1)
    bp = p - b
    d3, d4 = (ab * bp).sum(1), (ac * bp).sum(1)
    cp = p - c
    d5, d6 = (ab * cp).sum(1), (ac * cp).sum(1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    bary = np.zeros((len(a), 3))
    # Interior by default; the region tests below overwrite (Ericson, Real-Time Collision Detection 5.1.5).
    denom = va + vb + vc
    denom = np.where(np.abs(denom) < 1e-30, 1e-30, denom)
    v, w = vb / denom, vc / denom
    bary[:] = np.stack([1 - v - w, v, w], 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        region = [
            ((d1 <= 0) & (d2 <= 0), lambda: np.stack([np.ones_like(d1), 0 * d1, 0 * d1], 1)),
            ((d3 >= 0) & (d4 <= d3), lambda: np.stack([0 * d1, np.ones_like(d1), 0 * d1], 1)),
            ((d6 >= 0) & (d5 <= d6), lambda: np.stack([0 * d1, 0 * d1, np.ones_like(d1)], 1)),
        ]
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        edges = [
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), np.stack([1 - t_ab, t_ab, 0 * t_ab], 1)),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), np.stack([1 - t_ac, 0 * t_ac, t_ac], 1)),
            ((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), np.stack([0 * t_bc, 1 - t_bc, t_bc], 1)),
        ]
    # Edges before vertices: a vertex region is also on its edges' lines, vertices win.
    for mask, value in edges:
        bary[mask] = value[mask]
    for mask, value in region:
        bary[mask] = value()[mask]
    points = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    return points, bary


def seam_side(points, upper, lower, corner_margin, band):
    """+1 above the inner-lip seam, -1 below, 0 away from the mouth (no constraint)."""

    def along_x(contour, x):
        order = np.argsort(contour[:, 0])
        return np.interp(x, contour[order, 0], contour[order, 1])

    # The seam: midway between the upper and lower inner contours, as a function of x.
    seam_y = (along_x(upper, points[:, 0]) + along_x(lower, points[:, 0])) / 2
    half_width = max(np.abs(upper[:, 0]).max(), np.abs(lower[:, 0]).max())
    near = (np.abs(points[:, 0]) < half_width + corner_margin) & (np.abs(points[:, 1] - seam_y) < band)
    return np.where(near, np.where(points[:, 1] >= seam_y, 1, -1), 0)


def project(points, sides, verts, tris, tri_sides, tree):
    """Closest surface point per input point, restricted by lip side where sides != 0."""
    out_tri = np.zeros(len(points), dtype=np.int64)
    out_bary = np.zeros((len(points), 3))
    out_pos = np.zeros((len(points), 3))
    k = min(400, len(tris))
    for i, (p, side) in enumerate(zip(points, sides)):
        _, cand = tree.query(p, k=k)
        if side != 0:
            cand = cand[(tri_sides[cand] == side) | (tri_sides[cand] == 0)]
            if len(cand) == 0:
                cand = np.nonzero((tri_sides == side) | (tri_sides == 0))[0]
        t = tris[cand]
        pos, bary = closest_on_triangles(p, verts[t[:, 0]], verts[t[:, 1]], verts[t[:, 2]])
        j = np.argmin(((pos - p) ** 2).sum(1))
        out_tri[i], out_bary[i], out_pos[i] = cand[j], bary[j], pos[j]
    return out_tri, out_bary, out_pos


def mp68_points(verts):
    return np.array([verts[ix].mean(0) for ix in MEDIAPIPE68])


def fit_correspondence(canonical, neutral, tris, lm68):
    """The fit described in the module docstring; returns (tri, bary, report)."""
    face_tris = np.nonzero((tris < FACE_VERTICES).all(1))[0]
    ftris = tris[face_tris]
    centroids = neutral[ftris].mean(1)
    tree = cKDTree(centroids)
    target = neutral[lm68]
    src68 = mp68_points(canonical)
    inner = np.arange(17, 68)
    s, rot, t = umeyama(src68[inner], target[inner])
    aligned = canonical @ rot.T * s + t
    a68 = mp68_points(aligned)

    # Lip sides: canonical by its own inner contours, ICT triangles by ICT's seam.
    can_sides = seam_side(aligned, aligned[CANONICAL_INNER_UPPER], aligned[CANONICAL_INNER_LOWER], 0.004, 0.015)
    tri_sides = seam_side(centroids, target[ICT_INNER_UPPER], target[ICT_INNER_LOWER], 0.004, 0.015)

    def land(warp_src, warp_dst, pts, sides):
        warp = tps_fit(warp_src, warp_dst, LAMBDA)
        return project(warp(pts), sides, neutral, ftris, tri_sides, tree)

    # Leave one out: the 68-point position each landmark gets when the warp never saw it.
    # The pair-averaged points are warped as the mean of their two vertices' landings.
    loo = np.zeros(68)
    for i in range(68):
        keep = np.array([j for j in range(68) if j != i])
        ix = MEDIAPIPE68[i]
        tri, bary, pos = land(a68[keep], target[keep], aligned[ix], can_sides[ix])
        loo[i] = np.linalg.norm(pos.mean(0) - target[i])

    tri, bary, pos = land(a68, target, aligned, can_sides)
    final = np.array([np.linalg.norm(pos[ix].mean(0) - target[i]) for i, ix in enumerate(MEDIAPIPE68)])

    def summary(err):
        return {
            g: {"median_mm": round(float(np.median(err[list(r)]) * 1000), 2), "max_mm": round(float(err[list(r)].max() * 1000), 2)}
            for g, r in GROUPS68.items()
        }

    report = {
        "similarity_scale": round(float(s), 4),
        "leave_one_out": summary(loo),
        "final": summary(final),
        "surface_distance_mm": {
            "median": round(float(np.median(np.linalg.norm(pos - tps_fit(a68, target, LAMBDA)(aligned), axis=1)) * 1000), 2),
        },
    }
    return face_tris[tri], bary, report


def quantise(delta):
    """int16 values and the scale (metres per unit) of a delta array."""
    peak = float(np.abs(delta).max())
    scale = peak / 32767 if peak > 0 else 1.0
    return np.round(delta / scale).astype(np.int16), np.float32(scale)


def build(source):
    source = pathlib.Path(source)
    indices = json.loads((source / "vertex_indices.json").read_text())
    text = (source / "generic_neutral_mesh.obj").read_text()
    neutral, polygons, poly_materials = parse_obj(text)
    neutral *= CM
    colours = parse_mtl((source / "ICTFaceModelMaterial.mtl").read_text())
    material_names = sorted(set(poly_materials))
    mat_index = {m: i for i, m in enumerate(material_names)}
    tris, tri_mat = [], []
    for poly, m in zip(polygons, poly_materials):
        for j in range(1, len(poly) - 1):
            tris.append([poly[0], poly[j], poly[j + 1]])
            tri_mat.append(mat_index[m])
    tris = np.asarray(tris, dtype=np.int64)

    names = indices["expressions"]
    offsets, ex_vertices, ex_deltas, ex_scales = [0], [], [], []
    for name in names:
        delta = read_vertices(source / f"{name}.obj") - neutral
        keep = np.nonzero(np.linalg.norm(delta, axis=1) >= DROP_BELOW_M)[0]
        q, scale = quantise(delta[keep])
        ex_vertices.append(keep.astype(np.uint16))
        ex_deltas.append(q)
        ex_scales.append(scale)
        offsets.append(offsets[-1] + len(keep))
    id_q, id_scales = [], []
    for k in range(IDENTITY_MODES):
        q, scale = quantise(read_vertices(source / f"identity{k:03d}.obj") - neutral)
        id_q.append(q)
        id_scales.append(scale)

    lm68 = np.asarray(indices["idx_to_landmark_verts"], dtype=np.int64)
    canonical = parse_obj(CANONICAL.read_text())[0]
    tri, bary, report = fit_correspondence(canonical, neutral, tris, lm68)

    arrays = {
        "neutral": neutral.astype(np.float32),
        "triangles": tris.astype(np.uint32),
        "triangle_material": np.asarray(tri_mat, dtype=np.uint8),
        "expression_offsets": np.asarray(offsets, dtype=np.uint32),
        "expression_vertices": np.concatenate(ex_vertices),
        "expression_deltas": np.concatenate(ex_deltas),
        "expression_scale": np.asarray(ex_scales, dtype=np.float32),
        "identity_deltas": np.stack(id_q),
        "identity_scale": np.asarray(id_scales, dtype=np.float32),
        "landmark_triangle": tri.astype(np.uint32),
        "landmark_barycentric": bary.astype(np.float32),
        "multipie68_vertices": lm68.astype(np.uint32),
        "mediapipe68": np.asarray([ix * 2 if len(ix) == 1 else ix for ix in MEDIAPIPE68], dtype=np.uint32),
    }
    meta = {
        "name": "ict_facekit_light",
        "vertices": int(len(neutral)),
        "units": "metres",
        "expressions": names,
        "identity_modes": IDENTITY_MODES,
        "materials": [{"name": m, "colour": colours.get(m, [0.6, 0.6, 0.6])} for m in material_names],
        "parts": [{"name": n, "first": a, "last": b} for n, a, b in PARTS],
        "source": "ICT-VGL/ICT-FaceKit @da5f95a, FaceXModel/ (ICT Face Model Light), MIT",
        "derived_by": "scripts/assets/convert_ict.py",
        "correspondence_fit": report,
    }
    return arrays, meta


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", help="an unpacked FaceXModel/ folder")
    ap.add_argument("--check", action="store_true", help="fail if assets/ict/ differs")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        source = args.source
        if source is None:
            if not DEFAULT_ARCHIVE.exists():
                sys.exit(f"convert_ict: {DEFAULT_ARCHIVE} not found (pass --source)")
            with tarfile.open(DEFAULT_ARCHIVE) as tar:
                tar.extractall(tmp, filter="data")
            source = pathlib.Path(tmp) / "FaceXModel"
        arrays, meta = build(source)
    licence = (DEFAULT_ARCHIVE.parent / "LICENSE").read_text() if DEFAULT_ARCHIVE.exists() else None
    meta_text = json.dumps(meta, indent=1) + "\n"
    if args.check:
        with np.load(OUT / "ict_head.npz") as old:
            for k, v in arrays.items():
                if k not in old or old[k].dtype != v.dtype or not np.array_equal(old[k], v):
                    sys.exit(f"convert_ict: assets/ict/ict_head.npz differs in {k}")
        if (OUT / "ict_head.json").read_text() != meta_text:
            sys.exit("convert_ict: assets/ict/ict_head.json differs")
        print("convert_ict: assets/ict/ is up to date")
        return
    OUT.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    (OUT / "ict_head.npz").write_bytes(buf.getvalue())
    (OUT / "ict_head.json").write_text(meta_text)
    if licence is not None:
        (OUT / "LICENSE").write_text(licence)
    print(json.dumps(meta["correspondence_fit"], indent=1))
    print(f"convert_ict: wrote {OUT} ({len(buf.getvalue()) / 1e6:.1f} MB npz)")


if __name__ == "__main__":
    main()
