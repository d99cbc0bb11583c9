"""Extracts the project's default head, MediaPipe's canonical face (Apache-2.0), into assets/face/.

Usage (from the repository root; needs npm and python3, no pip packages):

    python3 scripts/assets/extract_mediapipe_face.py            # (re)write assets/face/
    python3 scripts/assets/extract_mediapipe_face.py --check    # fail if assets/face/ differs
    python3 scripts/assets/extract_mediapipe_face.py --svg /tmp/canonical_face.svg

Steps:
1. `npm install --prefix <tmp> @mediapipe/face_mesh@<PACKAGE_VERSION>` (or --package-dir for
   an already installed copy). The package ships its data files in one Emscripten bundle,
   `face_mesh_solution_packed_assets.data`; the loader script next to it lists each file's
   byte range. The geometry file's sha256 is pinned, so a different upstream file fails.
2. Decodes `geometry_pipeline_metadata_landmarks.binarypb` (protobuf wire format, decoded
   by hand: MediaPipe's GeometryPipelineMetadata { canonical_mesh: Mesh3d = 1;
   procrustes_landmark_basis: repeated WeightedLandmarkRef = 2; input_source = 3 }, Mesh3d
   { vertex_type = 1 (VERTEX_PT: x, y, z, u, v); primitive_type = 2 (TRIANGLE);
   vertex_buffer = 3 (float); index_buffer = 4 (uint32) }; repeated fields are accepted
   packed or not, as protobuf parsers must).
3. The mesh closes the mouth and the eyes with triangles. Removes exactly the triangles
   whose three corners lie on the inner lip contour or on an eyelid contour (MediaPipe's
   FACEMESH_LIPS inner ring, FACEMESH_LEFT_EYE, FACEMESH_RIGHT_EYE) and whose centroid lies
   inside that contour's polygon in the texture layout (the front view will not do: the lips
   roll inward, so their inner surface overlaps the opening there); checks that both criteria agree, that each
   opening loses a full triangulation (n - 2 triangles), that no vertex becomes
   unreferenced, and that the boundary is then exactly 4 loops: the face contour
   (FACEMESH_FACE_OVAL), the mouth and the two eyes.
4. Writes canonical_face.obj (metres), procrustes_landmarks.json, regions.json, rig.toml
   (hava-synth's rig format, explicit vertex indices + falloffs), LICENSE (Apache-2.0) and
   NOTICE (provenance). Output is deterministic: the same package gives the same bytes.
"""

import argparse
import hashlib
import json
import math
import pathlib
import re
import struct
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT_DIR = ROOT / "assets/face"
PACKAGE = "@mediapipe/face_mesh"
PACKAGE_VERSION = "0.4.1657299874"
BUNDLE = "face_mesh_solution_packed_assets.data"
LOADER = "face_mesh_solution_packed_assets_loader.js"
GEOMETRY_PATH = "/third_party/mediapipe/modules/face_geometry/data/geometry_pipeline_metadata_landmarks.binarypb"
GEOMETRY_SHA256 = "bdbcda96dfcb7da883da124aaa2c55dee49770d934f0fcc71747f8c21bdc75b4"
# npm's integrity (sha512 of the package tarball) for PACKAGE_VERSION.
TARBALL_INTEGRITY = "sha512-Jdza+77HjDH4SQ6/DAYmnKUYdh2fU1GbhuGqXZbkK5rnJKpZLZe5KQeJmwUq9dmkYkCPSq4oe9vmcuveRPpwag=="
# sha256 of the Apache License 2.0 text as apache.org publishes it (LICENSE-2.0.txt).
APACHE_SHA256 = "cfc7749b96f63bd31c3c42b5c471bf756814053e847c10f3eb003417bc523d30"
APACHE_SYSTEM_COPY = pathlib.Path("/usr/share/common-licenses/Apache-2.0")
CM_TO_M = 0.01

# MediaPipe face mesh landmark contours (mediapipe/python/solutions/face_mesh_connections.py,
# as closed rings in edge order). "Left" is the subject's left, which is +x here.
LIPS_OUTER = [61, 146, 91, 181, 84, 17, 314, 405, 321, 375, 291, 409, 270, 269, 267, 0, 37, 39, 40, 185]
LIPS_INNER = [78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308, 415, 310, 311, 312, 13, 82, 81, 80, 191]
RIGHT_EYE = [33, 7, 163, 144, 145, 153, 154, 155, 133, 173, 157, 158, 159, 160, 161, 246]
LEFT_EYE = [263, 249, 390, 373, 374, 380, 381, 382, 362, 398, 384, 385, 386, 387, 388, 466]
FACE_OVAL = [10, 338, 297, 332, 284, 251, 389, 356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377,
             152, 148, 176, 149, 150, 136, 172, 58, 132, 93, 234, 127, 162, 21, 54, 103, 67, 109]
# FACEMESH_*_EYEBROW: upper and lower rows of each brow, lateral to medial.
RIGHT_BROW = [[70, 63, 105, 66, 107], [46, 53, 52, 65, 55]]
LEFT_BROW = [[300, 293, 334, 296, 336], [276, 283, 282, 295, 285]]
# Single landmarks used below.
UPPER_LIP_INNER_MID, LOWER_LIP_INNER_MID = 13, 14
LOWER_LIP_OUTER_MID = 17
RIGHT_MOUTH_CORNER, LEFT_MOUTH_CORNER = 61, 291
SUBNASALE = 2
RIGHT_CONTOUR_SIDE, LEFT_CONTOUR_SIDE = 234, 454  # widest points of the face contour, by the ears

# Anatomical offsets (mm) for points the face mask does not contain.
EYEBALL_DEPTH_MM = 12.0  # eyeball centre behind the lid opening (eyeball radius ~12 mm)
# Temporomandibular joint: in front of the ear, below and behind the contour's widest point.
JAW_PIVOT_OFFSET_MM = [0.0, -16.0, -8.0]
# Head-on-neck rotation centre (upper cervical spine), below and well behind the ears' front.
NECK_PIVOT_OFFSET_MM = [0.0, -50.0, -20.0]
CHIN_OFFSET_MM = [0.0, -20.0, -4.0]  # from the lower lip's lowest midline point, as rigs/flame.toml
BLINK_LOWER_SHARE = 0.2  # share of the lid closure done by the lower lid


class ExtractError(Exception):
    pass


# ---------------------------------------------------------------------------- protobuf


def read_varint(buf, pos):
    result = shift = 0
    while True:
        if pos >= len(buf):
            raise ExtractError("truncated varint in the protobuf")
        byte = buf[pos]
        pos += 1
        result |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return result, pos
        if shift > 63:
            raise ExtractError("varint longer than 10 bytes in the protobuf")


def wire_fields(buf):
    """Yields (field number, wire type, value): int for varints, bytes otherwise."""
    pos = 0
    while pos < len(buf):
        key, pos = read_varint(buf, pos)
        field, wire = key >> 3, key & 7
        if wire == 0:
            value, pos = read_varint(buf, pos)
        elif wire == 1:
            value, pos = buf[pos:pos + 8], pos + 8
        elif wire == 2:
            length, pos = read_varint(buf, pos)
            value, pos = buf[pos:pos + length], pos + length
        elif wire == 5:
            value, pos = buf[pos:pos + 4], pos + 4
        else:
            raise ExtractError(f"unsupported wire type {wire} (field {field})")
        if pos > len(buf):
            raise ExtractError(f"field {field} runs past the end of the protobuf")
        yield field, wire, value


def repeated_floats(fields, number):
    out = []
    for field, wire, value in fields:
        if field != number:
            continue
        if wire == 5:
            out.append(struct.unpack("<f", value)[0])
        elif wire == 2:  # packed
            if len(value) % 4:
                raise ExtractError(f"packed float field {number} has {len(value)} bytes")
            out.extend(struct.unpack(f"<{len(value) // 4}f", value))
        else:
            raise ExtractError(f"float field {number} has wire type {wire}")
    return out


def repeated_varints(fields, number):
    out = []
    for field, wire, value in fields:
        if field != number:
            continue
        if wire == 0:
            out.append(value)
        elif wire == 2:  # packed
            pos = 0
            while pos < len(value):
                v, pos = read_varint(value, pos)
                out.append(v)
        else:
            raise ExtractError(f"varint field {number} has wire type {wire}")
    return out


def single_varint(fields, number, default=0):
    values = repeated_varints(fields, number)
    return values[-1] if values else default  # protobuf: the last occurrence wins


def decode_geometry(buf):
    top = list(wire_fields(buf))
    meshes = [v for f, w, v in top if f == 1 and w == 2]
    if len(meshes) != 1:
        raise ExtractError(f"expected one canonical_mesh, found {len(meshes)}")
    mesh = list(wire_fields(meshes[0]))
    vertex_type = single_varint(mesh, 1)
    primitive_type = single_varint(mesh, 2)
    if vertex_type != 0 or primitive_type != 0:
        raise ExtractError(f"expected VERTEX_PT/TRIANGLE (0/0), got {vertex_type}/{primitive_type}")
    vertex_buffer = repeated_floats(mesh, 3)
    index_buffer = repeated_varints(mesh, 4)
    if len(vertex_buffer) % 5 or len(index_buffer) % 3:
        raise ExtractError(f"buffer sizes {len(vertex_buffer)} / {len(index_buffer)} are not 5n / 3m")
    vertices = [vertex_buffer[i:i + 5] for i in range(0, len(vertex_buffer), 5)]
    triangles = [tuple(index_buffer[i:i + 3]) for i in range(0, len(index_buffer), 3)]
    if any(i >= len(vertices) for t in triangles for i in t):
        raise ExtractError("index buffer refers to a missing vertex")
    landmarks = []
    for f, w, v in top:
        if f == 2 and w == 2:
            ref = list(wire_fields(v))
            weights = repeated_floats(ref, 2)
            landmarks.append({"id": single_varint(ref, 1), "weight": weights[-1] if weights else 0.0})
    input_source = single_varint(top, 3)
    return vertices, triangles, landmarks, input_source


# ---------------------------------------------------------------------------- package


def install_package(tmp):
    cmd = ["npm", "install", "--prefix", str(tmp), "--no-audit", "--no-fund", "--ignore-scripts",
           f"{PACKAGE}@{PACKAGE_VERSION}"]
    print("+", " ".join(cmd), file=sys.stderr)
    subprocess.run(cmd, check=True, stdout=sys.stderr)
    return pathlib.Path(tmp) / "node_modules" / PACKAGE


def read_geometry_file(package_dir):
    manifest = json.loads((package_dir / "package.json").read_text())
    if manifest.get("version") != PACKAGE_VERSION or manifest.get("license") != "Apache-2.0":
        raise ExtractError(f"{package_dir}: expected {PACKAGE}@{PACKAGE_VERSION} under Apache-2.0, "
                           f"found {manifest.get('version')} under {manifest.get('license')}")
    loader = (package_dir / LOADER).read_text()
    match = re.search(r'loadPackage\((\{"files".*?\})\);', loader)
    if not match:
        raise ExtractError(f"{package_dir / LOADER}: no loadPackage({{...}}) file table")
    table = json.loads(match.group(1))
    entry = next((f for f in table["files"] if f["filename"] == GEOMETRY_PATH), None)
    if entry is None:
        raise ExtractError(f"{package_dir / LOADER}: {GEOMETRY_PATH} is not in the bundle")
    bundle = (package_dir / BUNDLE).read_bytes()
    data = bundle[entry["start"]:entry["end"]]
    digest = hashlib.sha256(data).hexdigest()
    if digest != GEOMETRY_SHA256:
        raise ExtractError(f"{package_dir / BUNDLE}: geometry file sha256 {digest}, expected {GEOMETRY_SHA256}")
    lock = package_dir.parent.parent / ".package-lock.json"
    if lock.exists():
        integrity = json.loads(lock.read_text()).get("packages", {}).get(
            f"node_modules/{PACKAGE}", {}).get("integrity")
        if integrity not in (None, TARBALL_INTEGRITY):
            raise ExtractError(f"{lock}: tarball integrity {integrity}, expected {TARBALL_INTEGRITY}")
    return data, entry


def apache_license_text():
    """The Apache-2.0 text: the package declares the licence but ships no licence file."""
    for candidate in (APACHE_SYSTEM_COPY, OUT_DIR / "LICENSE"):
        if candidate.exists():
            text = candidate.read_bytes()
            if hashlib.sha256(text).hexdigest() == APACHE_SHA256:
                return text
    raise ExtractError(f"no Apache-2.0 text with sha256 {APACHE_SHA256} at {APACHE_SYSTEM_COPY} or "
                       f"{OUT_DIR / 'LICENSE'} (Debian/Ubuntu: package base-files)")


# ---------------------------------------------------------------------------- geometry


def sub(a, b):
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def add(a, b):
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]


def scale(a, s):
    return [a[0] * s, a[1] * s, a[2] * s]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def norm(a):
    return math.sqrt(dot(a, a))


def mean(points):
    return [sum(p[k] for p in points) / len(points) for k in range(3)]


def point_in_polygon(x, y, polygon):
    inside = False
    for i in range(len(polygon)):
        (x0, y0), (x1, y1) = polygon[i - 1], polygon[i]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def edge_counts(triangles):
    counts = {}
    for t in triangles:
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            key = (min(a, b), max(a, b))
            counts[key] = counts.get(key, 0) + 1
    return counts


def boundary_loops(triangles):
    """Vertex sets of the connected groups of boundary edges, largest first."""
    edges = [e for e, c in edge_counts(triangles).items() if c == 1]
    adjacency = {}
    for a, b in edges:
        adjacency.setdefault(a, set()).add(b)
        adjacency.setdefault(b, set()).add(a)
    seen, loops = set(), []
    for start in sorted(adjacency):
        if start in seen:
            continue
        stack, loop = [start], set()
        while stack:
            v = stack.pop()
            if v in loop:
                continue
            loop.add(v)
            stack.extend(adjacency[v] - loop)
        seen |= loop
        loops.append(loop)
    simple = all(len(n) == 2 for n in adjacency.values())
    return sorted(loops, key=lambda s: (-len(s), min(s))), simple


def neighbours(num_vertices, triangles):
    adj = [set() for _ in range(num_vertices)]
    for t in triangles:
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            adj[a].add(b)
            adj[b].add(a)
    return adj


def hop_distance(adj, sources, max_hops):
    dist = {v: 0 for v in sources}
    frontier = list(sources)
    for hop in range(1, max_hops + 1):
        nxt = []
        for v in frontier:
            for w in adj[v]:
                if w not in dist:
                    dist[w] = hop
                    nxt.append(w)
        frontier = nxt
    return dist


def check_ring(name, ring, edges):
    missing = [(ring[i - 1], ring[i]) for i in range(len(ring))
               if (min(ring[i - 1], ring[i]), max(ring[i - 1], ring[i])) not in edges]
    if missing:
        raise ExtractError(f"{name}: contour edges {missing} are not mesh edges")


def cut_openings(positions, uvs, triangles):
    """Removes the triangles that fill the mouth and eye openings; returns (kept, report)."""
    edges = edge_counts(triangles)
    for name, ring in (("face oval", FACE_OVAL), ("outer lips", LIPS_OUTER), ("inner lips", LIPS_INNER),
                       ("right eye", RIGHT_EYE), ("left eye", LEFT_EYE)):
        check_ring(name, ring, edges)
    removed, report = set(), {}
    for name, ring in (("mouth", LIPS_INNER), ("right_eye", RIGHT_EYE), ("left_eye", LEFT_EYE)):
        ring_set = set(ring)
        polygon = [uvs[v] for v in ring]
        on_ring = {i for i, t in enumerate(triangles) if set(t) <= ring_set}
        inside = {i for i, t in enumerate(triangles)
                  if point_in_polygon(sum(uvs[v][0] for v in t) / 3, sum(uvs[v][1] for v in t) / 3, polygon)}
        if on_ring != inside:
            raise ExtractError(f"{name}: triangles on the contour {sorted(on_ring - inside)} and inside it "
                               f"{sorted(inside - on_ring)} disagree")
        if len(on_ring) != len(ring) - 2:
            raise ExtractError(f"{name}: {len(on_ring)} triangles fill the {len(ring)}-gon, expected {len(ring) - 2}")
        removed |= on_ring
        report[name] = len(on_ring)
    kept = [t for i, t in enumerate(triangles) if i not in removed]
    used = {v for t in kept for v in t}
    if len(used) != len(positions):
        raise ExtractError(f"cutting left vertices unreferenced: {sorted(set(range(len(positions))) - used)}")
    loops, simple = boundary_loops(kept)
    expected = [set(FACE_OVAL), set(LIPS_INNER), set(RIGHT_EYE), set(LEFT_EYE)]
    if not simple or sorted(map(sorted, loops)) != sorted(map(sorted, expected)):
        raise ExtractError(f"boundary after cutting is {[len(s) for s in loops]} loops (simple: {simple}), "
                           "expected the face oval, the mouth and two eyes")
    return kept, report, loops


def orientation_report(positions, triangles):
    directed = set()
    for t in triangles:
        for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            if e in directed:
                raise ExtractError(f"inconsistent winding: directed edge {e} used twice")
            directed.add(e)
    normals = [[0.0, 0.0, 0.0] for _ in positions]
    front_faces = 0
    for t in triangles:
        n = cross(sub(positions[t[1]], positions[t[0]]), sub(positions[t[2]], positions[t[0]]))
        front_faces += n[2] > 0
        for v in t:
            normals[v] = add(normals[v], n)  # area-weighted
    front_vertices = sum(n[2] > 0 for n in normals)
    return front_faces, front_vertices


# ---------------------------------------------------------------------------- regions and rig


def smoothstep(x):
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def plane_weight(p, point, normal, from_mm, to_mm):
    """hava_synth::rig's plane falloff (mm)."""
    n = scale(normal, 1.0 / norm(normal))
    d = dot(sub(p, point), n) / 1e-3
    if from_mm == to_mm:
        return float(d >= to_mm)
    return smoothstep((d - from_mm) / (to_mm - from_mm))


def sphere_weight(p, point, from_mm, to_mm):
    """hava_synth::rig's sphere falloff (mm)."""
    d = norm(sub(p, point)) / 1e-3
    if to_mm <= from_mm:
        return float(d <= from_mm)
    return 1.0 - smoothstep((d - from_mm) / (to_mm - from_mm))


def seam_height(x, positions):
    """Height of the closed mouth's seam at lateral position x: midway between the upper and
    lower inner lip contours, continued straight to the outer corners and flat beyond."""
    upper = LIPS_INNER[LIPS_INNER.index(308):] + LIPS_INNER[:1]  # 308 .. 13 .. 78 (upper arc)
    lower = LIPS_INNER[:LIPS_INNER.index(308) + 1]  # 78 .. 14 .. 308 (lower arc)

    def arc_y(arc):
        pts = sorted((positions[v][0], positions[v][1]) for v in arc)
        return pts

    def interp(pts, x):
        for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
            if x0 <= x <= x1:
                return y0 + (y1 - y0) * (x - x0) / (x1 - x0) if x1 > x0 else y0
        return None

    inner_half = positions[308][0]
    if abs(x) <= inner_half:
        return 0.5 * (interp(arc_y(upper), x) + interp(arc_y(lower), x))
    outer = positions[LEFT_MOUTH_CORNER if x > 0 else RIGHT_MOUTH_CORNER]
    inner = positions[308 if x > 0 else 78]
    if abs(x) >= abs(outer[0]):
        return outer[1]
    t = (abs(x) - abs(inner[0])) / (abs(outer[0]) - abs(inner[0]))
    return inner[1] + t * (outer[1] - inner[1])


def split_lips(lips, adj):
    """Upper and lower lip: each lip vertex goes to the side whose contour arcs (inner and
    outer, corners excluded) are fewer edges away within the lips; the corners, equidistant,
    go to both. (Heights will not do: the upper lip's inner surface rolls down below the seam
    near the corners.)"""
    inner_corners = (78, 308)
    outer_corners = (RIGHT_MOUTH_CORNER, LEFT_MOUTH_CORNER)
    i0, i1 = LIPS_INNER.index(inner_corners[0]), LIPS_INNER.index(inner_corners[1])
    o0, o1 = LIPS_OUTER.index(outer_corners[0]), LIPS_OUTER.index(outer_corners[1])
    lower_seeds = LIPS_INNER[i0 + 1:i1] + LIPS_OUTER[o0 + 1:o1]
    upper_seeds = LIPS_INNER[i1 + 1:] + LIPS_OUTER[o1 + 1:]
    if LOWER_LIP_INNER_MID not in lower_seeds or UPPER_LIP_INNER_MID not in upper_seeds:
        raise ExtractError("lip contour arcs are not split at the corners as expected")
    inside = set(lips)
    sub_adj = {v: adj[v] & inside for v in lips}

    def hops(seeds):
        dist, frontier = {v: 0 for v in seeds}, list(seeds)
        while frontier:
            nxt = []
            for v in frontier:
                for w in sub_adj[v]:
                    if w not in dist:
                        dist[w] = dist[v] + 1
                        nxt.append(w)
            frontier = nxt
        return dist

    up, low = hops(upper_seeds), hops(lower_seeds)
    upper = sorted(v for v in lips if up.get(v, 99) <= low.get(v, 99))
    lower = sorted(v for v in lips if low.get(v, 99) <= up.get(v, 99))
    both = set(upper) & set(lower)
    if not set(inner_corners + outer_corners) <= both or len(both) > 8:
        raise ExtractError(f"lip split: vertices on both lips {sorted(both)}, expected the corners")
    return upper, lower


def fit_sphere_falloff(centre, samples):
    """(from_mm, to_mm) of a sphere falloff about `centre` closest to the wanted weights."""
    best = None
    for from_tenths in range(0, 121, 2):
        for to_tenths in range(from_tenths + 10, 301, 2):
            f, t = from_tenths / 10, to_tenths / 10
            err = sum((sphere_weight(p, centre, f, t) - w) ** 2 for p, w in samples)
            if best is None or err < best[0] - 1e-12:
                best = (err, f, t)
    return best[1], best[2]


def lid_angle(p, centre):
    """Angle (degrees) of p about the left-right axis through centre, 0 straight ahead, + up."""
    return math.degrees(math.atan2(p[1] - centre[1], p[2] - centre[2]))


def build_rig(positions, uvs, triangles):
    """Points (metres), groups {name: (indices, falloffs)}, blink angles and regions."""
    n = len(positions)
    adj = neighbours(n, triangles)
    p = positions
    mm = 1e-3
    midpoint = lambda a, b: scale(add(p[a], p[b]), 0.5)  # noqa: E731
    sides = midpoint(RIGHT_CONTOUR_SIDE, LEFT_CONTOUR_SIDE)
    points = {
        "mouth": {"at": midpoint(UPPER_LIP_INNER_MID, LOWER_LIP_INNER_MID),
                  "why": "midway between the inner lip contour's midline vertices 13 and 14"},
        "left_corner": {"vertex": LEFT_MOUTH_CORNER, "why": "outer lip corner"},
        "right_corner": {"vertex": RIGHT_MOUTH_CORNER, "why": "outer lip corner"},
        "chin": {"vertex": LOWER_LIP_OUTER_MID, "offset_mm": CHIN_OFFSET_MM,
                 "why": "below the lower lip's lowest midline vertex, as rigs/flame.toml"},
        "jaw_pivot": {"at": sides, "offset_mm": JAW_PIVOT_OFFSET_MM,
                      "why": "temporomandibular joint: below and behind the face contour's widest "
                             "points 234/454 (in front of the ears)"},
        "neck_pivot": {"at": sides, "offset_mm": NECK_PIVOT_OFFSET_MM,
                       "why": "head-on-neck rotation centre, below and behind the ears"},
    }
    for side, ring in (("left", LEFT_EYE), ("right", RIGHT_EYE)):
        c = mean([p[v] for v in ring])
        points[f"{side}_eye"] = {"at": c, "offset_mm": [0.0, 0.0, -EYEBALL_DEPTH_MM],
                                 "why": f"eyeball centre: {EYEBALL_DEPTH_MM:g} mm behind the centroid of the "
                                        "eyelid contour"}
    points["eyes"] = {"at": mean([p[v] for v in LEFT_EYE + RIGHT_EYE]), "offset_mm": [0.0, 0.0, -EYEBALL_DEPTH_MM],
                      "why": "midway between the eyeball centres"}

    def resolve(name):
        spec = points[name]
        base = p[spec["vertex"]] if "vertex" in spec else spec["at"]
        return add(base, scale(spec.get("offset_mm", [0.0, 0.0, 0.0]), mm))

    at = {name: resolve(name) for name in points}
    up, down = [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]

    # Regions by rule.
    outer_polygon = [uvs[v] for v in LIPS_OUTER]
    lips = sorted(set(LIPS_OUTER) | {v for v in range(n) if point_in_polygon(*uvs[v], outer_polygon)})
    upper_lip, lower_lip = split_lips(lips, adj)
    seam = {v: seam_height(p[v][0], p) for v in range(n)}
    alae = max(abs(p[v][0]) for v in (98, 327, 129, 358, 64, 294))
    eye_level = at["eyes"][1]
    nose = sorted(v for v in range(n)
                  if p[SUBNASALE][1] - 0.5 * mm <= p[v][1] <= eye_level and abs(p[v][0]) <= alae + 2 * mm
                  and p[v][2] >= p[LEFT_EYE[8]][2])  # in front of the inner eye corners' depth
    not_nose = [v for v in range(n) if v not in set(nose)]
    lower_face = sorted(set(lower_lip) | {v for v in range(n) if p[v][1] < seam[v] and v not in set(upper_lip)})

    groups = {}

    def group(name, indices, falloffs, comment):
        weights = {}
        for v in indices:
            w = 1.0
            for f in falloffs:
                if f["kind"] == "plane":
                    w *= plane_weight(p[v], at[f["point"]], f["normal"], f["from_mm"], f["to_mm"])
                else:
                    w *= sphere_weight(p[v], at[f["point"]], f["from_mm"], f["to_mm"])
            if w > 1e-4:  # as hava_synth::rig keeps them
                weights[v] = w
        if not weights:
            raise ExtractError(f"rig group {name} is empty")
        groups[name] = {"indices": sorted(weights), "falloff": falloffs, "comment": comment, "weights": weights}

    group("jaw", lower_face,
          [{"kind": "plane", "point": "mouth", "normal": down, "from_mm": 0.0, "to_mm": 3.0},
           {"kind": "sphere", "point": "chin", "from_mm": 38.0, "to_mm": 75.0}],
          "Lower lip and everything below the mouth's seam, fading with distance from the chin. The plane "
          "ramps over the 3 mm below the mouth's centre, where the lower lip's inner contour rises to "
          "the corners: the mouth opens widest at the midline and its corners stay nearly put.")
    # MediaPipe's neutral mouth is parted (FLAME's is closed). Closure and labiodentals must
    # first bridge that gap, column by column along the inner lip contour: the lip taper is
    # fitted so each inner contour vertex's weight is its column's share of the midline gap.
    inner_upper = LIPS_INNER[LIPS_INNER.index(308) + 1:]
    inner_lower = LIPS_INNER[1:LIPS_INNER.index(308)]
    lip_columns = [(lo, min(inner_upper, key=lambda u: abs(p[u][0] - p[lo][0]))) for lo in inner_lower]
    lip_gaps = {col: p[col[1]][1] - p[col[0]][1] for col in lip_columns}
    rest_gap = p[UPPER_LIP_INNER_MID][1] - p[LOWER_LIP_INNER_MID][1]
    lip_samples = [(p[v], gap / rest_gap) for (lo, hi), gap in lip_gaps.items() for v in (lo, hi)]
    lip_samples += [(p[v], 0.0) for v in (78, 308)]
    lip_from, lip_to = fit_sphere_falloff(at["mouth"], lip_samples)
    lip_taper = {"kind": "sphere", "point": "mouth", "from_mm": lip_from, "to_mm": lip_to}
    group("upper_lip", upper_lip, [lip_taper],
          "Upper lip (inside the outer lip contour, nearer the upper contour arcs), tapering to the corners "
          "as the rest gap between the lips narrows.")
    group("lower_lip", lower_lip, [lip_taper],
          "Lower lip (inside the outer lip contour, nearer the lower contour arcs), tapering likewise.")
    # As rigs/flame.toml from closed lips (press 0.6 mm each, bite 3 mm up) plus the rest gap.
    lip_motion = {"rest_gap_mm": rest_gap / mm,
                  "press_mm": round(rest_gap / mm / 2 + 0.6, 1), "bite_up_mm": round(rest_gap / mm + 3.0, 1)}
    for (lo, hi), gap in lip_gaps.items():
        closed = gap / mm - lip_motion["press_mm"] * (groups["upper_lip"]["weights"].get(hi, 0.0)
                                                     + groups["lower_lip"]["weights"].get(lo, 0.0))
        if not -2.0 <= closed <= 0.5:
            raise ExtractError(f"pressed lips at columns {lo}/{hi} end {closed:.2f} mm apart; the taper fit failed")
    group("lip_area", not_nose, [{"kind": "sphere", "point": "mouth", "from_mm": 14.0, "to_mm": 30.0}],
          "Lips and the skin around them, which protrude when rounding (not the nose).")
    for side in ("left", "right"):
        group(f"{side}_corner", not_nose,
              [{"kind": "sphere", "point": f"{side}_corner", "from_mm": 4.0, "to_mm": 18.0}],
              f"Skin around the {side} lip corner.")

    blink = {}
    lid_rows = {}
    for side, ring in (("left", LEFT_EYE), ("right", RIGHT_EYE)):
        centre = at[f"{side}_eye"]
        outer_corner, inner_corner = ring[0], ring[8]
        lower_arc = ring[1:8]
        upper_arc = ring[9:]
        # Columns: lower-arc vertex paired with the upper-arc vertex nearest in x.
        columns = [(lo, min(upper_arc, key=lambda u: abs(p[u][0] - p[lo][0]))) for lo in lower_arc]
        gaps = {col: lid_angle(p[col[1]], centre) - lid_angle(p[col[0]], centre) for col in columns}
        widest = max(gaps.values())
        blink[side] = (widest, gaps)
        # Where each margin vertex must go for the lids to meet: a weight proportional to the
        # opening of its column, so that the corners (which do not open) stay put.
        samples = []
        for (lo, hi), gap in gaps.items():
            samples += [(p[lo], gap / widest), (p[hi], gap / widest)]
        samples += [(p[outer_corner], 0.0), (p[inner_corner], 0.0)]
        surface = f"{side}_eye_front"
        points[surface] = {"at": mean([p[v] for v in ring]), "why": "centroid of the eyelid contour"}
        at[surface] = resolve(surface)
        sphere_from, sphere_to = fit_sphere_falloff(at[surface], samples)
        hops = hop_distance(adj, ring, 3)
        above = [v for v, h in hops.items() if h <= 2 and v not in (outer_corner, inner_corner)
                 and (v in upper_arc or (h > 0 and p[v][1] > centre[1]))]
        below = [v for v, h in hops.items() if h <= 2 and v not in (outer_corner, inner_corner)
                 and (v in lower_arc or (h > 0 and p[v][1] < centre[1]))]
        lid_rows[side] = hops
        taper = {"kind": "sphere", "point": surface, "from_mm": sphere_from, "to_mm": sphere_to}
        group(f"{side}_upper_lid", above,
              [taper, {"kind": "plane", "point": f"{side}_eye", "normal": up, "from_mm": 16.0, "to_mm": 4.0}],
              f"{side.capitalize()} upper lid: the contour's upper arc and two rings of skin above it; the "
              "sphere is fitted so each margin vertex's weight matches its column's share of the opening.")
        group(f"{side}_lower_lid", below,
              [taper, {"kind": "plane", "point": f"{side}_eye", "normal": down, "from_mm": 10.0, "to_mm": 2.5}],
              f"{side.capitalize()} lower lid: the contour's lower arc and two rings of skin below it.")
    brow_rows = [v for rows in RIGHT_BROW + LEFT_BROW for v in rows]
    # Full weight from 1 mm below the lowest eyebrow landmark, fading over 6 mm below that.
    brow_full = math.floor((min(p[v][1] for v in brow_rows) - eye_level) / mm) - 1.0
    group("brows", [v for v in range(n) if p[v][1] > eye_level],
          [{"kind": "plane", "point": "eyes", "normal": up, "from_mm": brow_full - 6.0, "to_mm": brow_full},
           {"kind": "plane", "point": "eyes", "normal": up, "from_mm": 48.0, "to_mm": 30.0}],
          "A band of forehead above the eyes holding the eyebrows at full weight, as rigs/flame.toml.")
    if any(v not in groups["brows"]["weights"] or groups["brows"]["weights"][v] < 0.99 for v in brow_rows):
        raise ExtractError("the brows group does not hold every eyebrow landmark at full weight")

    # Lids meet: together they turn through the widest column's angle, the lower lid doing
    # BLINK_LOWER_SHARE of it, scaled down where the fitted weights would make any column's
    # lids pass through each other.
    fits = []
    for side, (widest, gaps) in blink.items():
        wu, wl = groups[f"{side}_upper_lid"]["weights"], groups[f"{side}_lower_lid"]["weights"]
        for (lo, hi), gap in gaps.items():
            turn = widest * ((1 - BLINK_LOWER_SHARE) * wu.get(hi, 0.0) + BLINK_LOWER_SHARE * wl.get(lo, 0.0))
            fits.append((gap / turn) if turn > 0 else 1.0)
    opening = min(w for w, _ in blink.values()) * min(1.0, min(fits))
    blink_deg = {"upper_deg": round(opening * (1 - BLINK_LOWER_SHARE), 1),
                 "lower_deg": round(opening * BLINK_LOWER_SHARE, 1)}

    eye_regions = {side: sorted(v for v, h in lid_rows[side].items() if h <= 3) for side in ("left", "right")}
    brow_level = sum(p[v][1] for v in RIGHT_BROW[0] + LEFT_BROW[0]) / (2 * len(RIGHT_BROW[0]))
    regions = {
        "face": list(range(n)),
        "lips": lips,
        "upper_lip": upper_lip,
        "lower_lip": lower_lip,
        "mouth_opening": sorted(LIPS_INNER),
        "nose": nose,
        "left_eye_region": eye_regions["left"],
        "right_eye_region": eye_regions["right"],
        "eye_region": sorted(set(eye_regions["left"]) | set(eye_regions["right"])),
        "left_eye_opening": sorted(LEFT_EYE),
        "right_eye_opening": sorted(RIGHT_EYE),
        "left_eyebrow": sorted({v for row in LEFT_BROW for v in row}),
        "right_eyebrow": sorted({v for row in RIGHT_BROW for v in row}),
        "forehead": sorted(v for v in range(n) if p[v][1] >= brow_level),
        "boundary": sorted(FACE_OVAL),
    }
    for name, g in groups.items():
        regions[f"rig_{name}"] = g["indices"]
    return points, at, groups, blink_deg, lip_motion, regions


# ---------------------------------------------------------------------------- writers


def fmt(x, decimals):
    s = f"{x:.{decimals}f}"
    return "0." + "0" * decimals if s.strip("-0.") == "" else s  # no "-0.000"


def shortest_f32(x):
    """Shortest decimal that reads back as the same float32."""
    target = struct.pack("<f", x)
    for digits in range(1, 18):
        s = f"{x:.{digits}g}"
        if struct.pack("<f", float(s)) == target:
            return float(s)
    return x


def write_obj(path, positions, uvs, triangles, header):
    lines = [f"# {h}" if h else "#" for h in header]
    lines += [f"v {fmt(x, 8)} {fmt(y, 8)} {fmt(z, 8)}" for x, y, z in positions]
    lines += [f"vt {fmt(u, 6)} {fmt(v, 6)}" for u, v in uvs]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}" for i in t) for t in triangles]
    path.write_text("\n".join(lines) + "\n")


def toml_list(values, per_line=16):
    if len(values) <= per_line:
        return "[" + ", ".join(str(v) for v in values) + "]"
    rows = [", ".join(str(v) for v in values[i:i + per_line]) for i in range(0, len(values), per_line)]
    return "[\n  " + ",\n  ".join(rows) + ",\n]"


def toml_vec(v, decimals):
    return "[" + ", ".join(fmt(x, decimals) for x in v) + "]"


def falloff_toml(f):
    if f["kind"] == "plane":
        return (f'{{ kind = "plane", point = "{f["point"]}", normal = {toml_vec(f["normal"], 1)}, '
                f'from_mm = {fmt(f["from_mm"], 1)}, to_mm = {fmt(f["to_mm"], 1)} }}')
    return (f'{{ kind = "sphere", point = "{f["point"]}", from_mm = {fmt(f["from_mm"], 1)}, '
            f'to_mm = {fmt(f["to_mm"], 1)} }}')


# Canonical-face vertices of the articulation metrics (MediaPipe's FACEMESH_LIPS inner
# midline 13/14, outer lip corners 291/61, outer eye corners 263/33).
ARTICULATION_LANDMARKS = [
    ("upper_lip", 13),
    ("lower_lip", 14),
    ("left_corner", 291),
    ("right_corner", 61),
    ("left_eye", 263),
    ("right_eye", 33),
]


def write_rig(path, num_vertices, points, groups, blink_deg, lip_motion, provenance):
    out = [
        f"# Rig for the project's default face: MediaPipe's canonical face mesh ({num_vertices} vertices,",
        "# canonical_face.obj in this folder; metres, +Y up, +Z toward the viewer, +X the subject's left).",
        f"# Generated by scripts/assets/extract_mediapipe_face.py from {provenance}; do not edit.",
        "#",
        "# The mesh is Apache-2.0, so unlike rigs/flame.toml this rig may name vertices: every group is",
        "# an explicit vertex list (derived from MediaPipe's landmark contours and the geometry) whose",
        "# weights come from the falloffs, resolved by hava_synth::rig. Offsets and distances in mm.",
        "#",
        "# Head pose: the per-vertex pose weight is 1 for every vertex (a face mask, no neck), rotating",
        "# about neck_pivot.",
        "",
        'name = "mediapipe_canonical_face"',
        f"vertices = {num_vertices}",
        "units_per_mm = 0.001",
        "up = [0.0, 1.0, 0.0]",
        "forward = [0.0, 0.0, 1.0]",
        "",
        "[points]",
    ]
    for name in sorted(points):
        spec = points[name]
        out.append(f"# {spec['why']}")
        fields = [f"vertex = {spec['vertex']}" if "vertex" in spec else f"at = {toml_vec(spec['at'], 6)}"]
        if "offset_mm" in spec:
            fields.append(f"offset_mm = {toml_vec(spec['offset_mm'], 1)}")
        out.append(f"{name} = {{ {', '.join(fields)} }}")
    for name in sorted(groups):
        g = groups[name]
        out += ["", f"# {g['comment']}", f"[groups.{name}]", f"indices = {toml_list(g['indices'])}"]
        out.append("falloff = [\n  " + ",\n  ".join(falloff_toml(f) for f in g["falloff"]) + ",\n]")
    out += [
        "",
        "[jaw]",
        'pivot = "jaw_pivot"',
        "axis = [1.0, 0.0, 0.0]",
        "max_deg = 12.0",
        'group = "jaw"',
        "",
        f"# The lips rest {lip_motion['rest_gap_mm']:.1f} mm apart at the midline: closure presses each lip",
        "# half that plus 0.6 mm, a labiodental lifts the lower lip by the gap plus 3 mm (rigs/flame.toml,",
        "# whose lips rest closed, uses 0.6 and 3 mm).",
        "[lips]",
        'centre = "mouth"',
        'upper = "upper_lip"',
        'lower = "lower_lip"',
        'area = "lip_area"',
        'corners = ["left_corner", "right_corner"]',
        "protrude_mm = 4.0",
        "narrow_mm = 5.0",
        "spread_mm = 4.5",
        f"bite_up_mm = {lip_motion['bite_up_mm']}",
        "bite_back_mm = 2.5",
        f"press_mm = {lip_motion['press_mm']}",
    ]
    for side in ("left", "right"):
        out += ["", "[[eyes]]", f'centre = "{side}_eye"', f'upper_lid = "{side}_upper_lid"',
                f'lower_lid = "{side}_lower_lid"']
    out += [
        "",
        "# Together the lids turn through the eye opening's widest angle about the eyeball centre,",
        f"# the lower lid doing {BLINK_LOWER_SHARE:g} of it, so that a full blink closes the eye.",
        "[blink]",
        f"upper_deg = {blink_deg['upper_deg']}",
        f"lower_deg = {blink_deg['lower_deg']}",
        "",
        "[brows]",
        'group = "brows"',
        "raise_mm = 2.5",
        "",
        "[pose]",
        'pivot = "neck_pivot"',
        "",
        "# What articulation metrics track (hava eval; crates/eval/src/articulation.rs): the inner-lip midline",
        "# pair (lip gap), the outer lip corners (mouth width), the outer eye corners (the scale).",
        "# MediaPipe's tracked landmarks carry the same indices.",
        "[landmarks]",
    ]
    for name, vertex in ARTICULATION_LANDMARKS:
        out.append(f"{name} = {{ vertex = {vertex} }}")
    path.write_text("\n".join(out) + "\n")


def write_svg(path, positions, triangles, loops):
    xs = [q[0] for q in positions]
    ys = [q[1] for q in positions]
    s = 500 / (max(xs) - min(xs))
    x0, y1 = min(xs), max(ys)
    pt = lambda v: (f"{(positions[v][0] - x0) * s + 20:.1f}", f"{(y1 - positions[v][1]) * s + 20:.1f}")  # noqa: E731
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="540" height="{(y1 - min(ys)) * s + 40:.0f}">',
           '<rect width="100%" height="100%" fill="white"/>']
    for t in triangles:
        a, b, c = (pt(v) for v in t)
        out.append(f'<polygon points="{a[0]},{a[1]} {b[0]},{b[1]} {c[0]},{c[1]}" fill="#f3d9c4" '
                   'stroke="#a0785a" stroke-width="0.4"/>')
    for loop in loops:
        for v in loop:
            x, y = pt(v)
            out.append(f'<circle cx="{x}" cy="{y}" r="1.6" fill="#c00"/>')
    out.append("</svg>")
    path.write_text("\n".join(out) + "\n")


# ---------------------------------------------------------------------------- main


def generate(out_dir, package_dir, svg=None):
    data, entry = read_geometry_file(package_dir)
    vertices, triangles, landmarks, input_source = decode_geometry(data)
    if len(vertices) != 468:
        raise ExtractError(f"expected 468 canonical vertices, found {len(vertices)}")
    positions = [[c * CM_TO_M for c in v[:3]] for v in vertices]
    uvs = [(v[3], 1.0 - v[4]) for v in vertices]  # MediaPipe's v runs down the texture; OBJ's up
    front_before, _ = orientation_report(positions, triangles)
    if front_before < len(triangles) / 2:
        raise ExtractError("the index buffer winds away from the viewer")
    kept, removed, loops = cut_openings(positions, uvs, triangles)
    front_faces, front_vertices = orientation_report(positions, kept)
    lo = [min(q[k] for q in positions) for k in range(3)]
    hi = [max(q[k] for q in positions) for k in range(3)]
    provenance = f"{PACKAGE}@{PACKAGE_VERSION}"

    out_dir.mkdir(parents=True, exist_ok=True)
    header = [
        f"MediaPipe canonical face model: {len(vertices)} vertices, {len(kept)} triangles.",
        f"From {provenance}, {GEOMETRY_PATH.rsplit('/', 1)[1]} (sha256 {GEOMETRY_SHA256}).",
        "Licence: Apache-2.0 (MediaPipe, Copyright The MediaPipe Authors); see LICENSE and NOTICE here.",
        "Units: metres. MediaPipe's canonical face is in centimetres; coordinates scaled by 0.01.",
        "Axes: +x the subject's left, +y up, +z toward the viewer. Vertex k is MediaPipe landmark k.",
        "Texture coordinates: vt = (u, 1 - v), MediaPipe's v running down the texture.",
        f"Openings: the {removed['mouth']} triangles across the mouth and {removed['left_eye']} + "
        f"{removed['right_eye']} across the eyes removed from MediaPipe's {len(triangles)};",
        "boundary loops: face contour, mouth, right eye, left eye.",
        "Generated by scripts/assets/extract_mediapipe_face.py; do not edit.",
    ]
    write_obj(out_dir / "canonical_face.obj", positions, uvs, kept, header)

    weight_sum = sum(shortest_f32(l["weight"]) for l in landmarks)
    procrustes = {
        "description": "MediaPipe's procrustes_landmark_basis: the landmarks and weights of the weighted "
                       "Procrustes fit that estimates head pose against canonical_face.obj.",
        "source": {"package": PACKAGE, "version": PACKAGE_VERSION, "file": GEOMETRY_PATH,
                   "sha256": GEOMETRY_SHA256},
        "input_source": {0: "DEFAULT", 1: "FACE_LANDMARK_PIPELINE", 2: "FACE_DETECTION_PIPELINE"}.get(
            input_source, str(input_source)),
        "units": "canonical_face.obj is in metres (MediaPipe's centimetres x 0.01); the weights are unitless",
        "weight_sum": round(weight_sum, 6),
        "landmarks": [{"id": l["id"], "weight": shortest_f32(l["weight"])} for l in landmarks],
    }
    (out_dir / "procrustes_landmarks.json").write_text(json.dumps(procrustes, indent=1) + "\n")

    points, at, groups, blink_deg, lip_motion, regions = build_rig(positions, uvs, kept)
    write_rig(out_dir / "rig.toml", len(vertices), points, groups, blink_deg, lip_motion, provenance)
    regions_doc = {
        "description": "Vertex regions of canonical_face.obj (name -> sorted 0-based vertex indices), named like "
                       "FLAME_masks.pkl where a counterpart exists (face, lips, eye_region, left/right_eye_region, "
                       "forehead, nose, boundary); rig_* are the vertex sets of rig.toml's groups.",
        "num_vertices": len(vertices),
        "units": "metres",
        "pose_weights": "1 for every vertex: the face is a mask with no neck, so head pose moves it rigidly",
        "regions": regions,
    }
    text = json.dumps(regions_doc, indent=1)
    text = re.sub(r"\[\s+([0-9,\s]+?)\s+\]", lambda m: "[" + re.sub(r"\s+", " ", m.group(1)) + "]", text)
    (out_dir / "regions.json").write_text(text + "\n")

    (out_dir / "LICENSE").write_bytes(apache_license_text())
    notice = [
        "The files in this folder are derived from MediaPipe's canonical face model.",
        "",
        "MediaPipe (https://github.com/google/mediapipe), Copyright The MediaPipe Authors.",
        "Licensed under the Apache License, Version 2.0 (the text is in LICENSE here).",
        "",
        "Source:",
        f"  npm package  {PACKAGE} {PACKAGE_VERSION} (package.json: \"license\": \"Apache-2.0\"; the package",
        "               ships no licence file, so LICENSE is the Apache-2.0 text as apache.org publishes it)",
        f"  tarball      {TARBALL_INTEGRITY}",
        f"  bundle       {BUNDLE}, bytes {entry['start']}..{entry['end']}",
        f"  file         {GEOMETRY_PATH}",
        f"  sha256       {GEOMETRY_SHA256}",
        "",
        "Changes (scripts/assets/extract_mediapipe_face.py):",
        "  - canonical_face.obj: the canonical mesh converted from centimetres to metres, texture v",
        f"    flipped (1 - v), and the {removed['mouth'] + removed['left_eye'] + removed['right_eye']} triangles "
        "that close the mouth and the eye openings",
        "    removed (vertex order and count unchanged).",
        "  - procrustes_landmarks.json: the procrustes_landmark_basis (landmark ids and weights).",
        "  - regions.json, rig.toml: vertex regions and an animation rig derived from the mesh.",
    ]
    (out_dir / "NOTICE").write_text("\n".join(notice) + "\n")

    if svg:
        write_svg(pathlib.Path(svg), positions, kept, loops)
    summary = {
        "vertices": len(vertices),
        "triangles_before": len(triangles),
        "triangles_after": len(kept),
        "removed": removed,
        "boundary_loop_sizes": [len(s) for s in loops],
        "front_facing_triangles": f"{front_faces}/{len(kept)}",
        "front_facing_vertex_normals": f"{front_vertices}/{len(vertices)}",
        "bbox_min_m": [round(x, 6) for x in lo],
        "bbox_max_m": [round(x, 6) for x in hi],
        "procrustes_landmarks": len(landmarks),
        "procrustes_weight_sum": round(weight_sum, 6),
        "blink_deg": blink_deg,
        "lip_motion": lip_motion,
        "group_sizes": {k: len(g["indices"]) for k, g in groups.items()},
        "points_m": {k: [round(x, 5) for x in v] for k, v in at.items()},
    }
    return summary


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--package-dir", type=pathlib.Path,
                        help=f"an installed {PACKAGE}@{PACKAGE_VERSION} (default: npm install into a temporary folder)")
    parser.add_argument("--check", action="store_true", help="regenerate into a temporary folder and compare")
    parser.add_argument("--svg", help="also write a front-view SVG of the mesh with its boundary loops")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        package_dir = args.package_dir or install_package(tmp / "npm")
        target = tmp / "out" if args.check else OUT_DIR
        try:
            summary = generate(target, package_dir, args.svg)
        except ExtractError as e:
            sys.exit(f"extract_mediapipe_face: {e}")
        for key, value in summary.items():
            print(f"{key}: {json.dumps(value)}")
        if args.check:
            differ = [f.name for f in sorted(target.iterdir())
                      if not (OUT_DIR / f.name).exists() or (OUT_DIR / f.name).read_bytes() != f.read_bytes()]
            if differ:
                sys.exit(f"extract_mediapipe_face: assets/face differs from a fresh extraction: {', '.join(differ)}")
            print("assets/face matches a fresh extraction", file=sys.stderr)


if __name__ == "__main__":
    main()
