"""Frames of the ICT head (assets/ict) driven by an arkit.json that `hava animate` wrote.

    python3 scripts/figures/ict_arkit_frames.py OUT/arkit.json docs/images/ict_arkit_frames.png [LABEL]

Picks the last frame (the speech's end: the rest), and the frames where jawOpen,
mouthPucker and mouthStretch peak; evaluates the head as ICT's face model does (neutral
plus each shape times its weight; an ARKit name drives both halves of a shape ICT splits)
and draws it front-on with numpy and matplotlib (painter's order, Lambert shading, the
asset's material colours; the eye overlays and the back of the head left out).
"""

import json
import pathlib
import sys

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

ASSET = pathlib.Path(__file__).resolve().parents[2] / "assets/ict"
HIDDEN = {"M_EyeOcclusion", "M_EyeBlend", "M_LacrimalFluid", "M_BackHead"}


def arkit_of(ict_name, arkit_names):
    """The ARKit weight index driving an ICT shape, or None."""
    for candidate in (ict_name, ict_name.replace("_L", "Left").replace("_R", "Right"), ict_name[:-2]):
        if candidate in arkit_names:
            return arkit_names.index(candidate)
    return None


def main():
    track_path, out_path = sys.argv[1], sys.argv[2]
    label_text = sys.argv[3] if len(sys.argv) > 3 else pathlib.Path(track_path).parent.name
    z = np.load(ASSET / "ict_head.npz")
    meta = json.loads((ASSET / "ict_head.json").read_text())
    names = meta["expressions"]
    neutral = z["neutral"].astype(np.float64)
    off = z["expression_offsets"]
    deltas = np.zeros((len(names),) + neutral.shape)
    for k in range(len(names)):
        a, b = off[k], off[k + 1]
        deltas[k, z["expression_vertices"][a:b]] = z["expression_deltas"][a:b] * z["expression_scale"][k]
    track = json.loads(pathlib.Path(track_path).read_text())
    weights = np.array(track["weights"])
    arkit = track["names"]
    drive = [arkit_of(n, arkit) for n in names]
    mats = [m["name"] for m in meta["materials"]]
    colours = np.array([m["colour"] for m in meta["materials"]])
    tm = z["triangle_material"]
    keep = np.array([mats[m] not in HIDDEN for m in tm])
    tris, tmat = z["triangles"][keep], tm[keep]

    col = lambda n: weights[:, arkit.index(n)]  # noqa: E731
    picks = [("rest (end)", len(weights) - 1), ("jawOpen peak", int(col("jawOpen").argmax())),
             ("mouthPucker peak", int(col("mouthPucker").argmax())),
             ("mouthStretch peak", int((col("mouthStretchLeft") + col("mouthStretchRight")).argmax()))]
    light = np.array([0.3, 0.4, 1.0]) / np.linalg.norm([0.3, 0.4, 1.0])
    fig, axes = plt.subplots(1, len(picks), figsize=(4 * len(picks), 4.8))
    for ax, (label, f) in zip(axes, picks):
        w = np.array([weights[f, i] if i is not None else 0.0 for i in drive])
        v = neutral + np.tensordot(w, deltas, 1)
        p = v[tris]
        normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12
        front = normal[:, 2] > 0
        p, normal, m = p[front], normal[front], tmat[front]
        order = np.argsort(p[:, :, 2].mean(1))
        shade = np.clip(normal @ light, 0.15, 1.0)[:, None]
        face_colours = np.clip(colours[m] * shade * 1.3, 0, 1)
        ax.add_collection(PolyCollection(p[order][:, :, :2], facecolors=face_colours[order], edgecolors="none"))
        ax.set_xlim(-0.045, 0.045)
        ax.set_ylim(-0.075, 0.0)
        ax.set_aspect("equal")
        ax.axis("off")
        ax.set_title(
            f"{label}, frame {f}\njawOpen {col('jawOpen')[f]:.2f}  mouthClose {col('mouthClose')[f]:.2f}\n"
            f"pucker {col('mouthPucker')[f]:.2f}  stretch {col('mouthStretchLeft')[f]:.2f}",
            fontsize=9,
        )
    fig.suptitle(f"ICT head driven by hava's ARKit weights ({label_text})", fontsize=10)
    plt.tight_layout()
    plt.savefig(out_path, dpi=80)
    print(f"ict_arkit_frames: wrote {out_path}")


if __name__ == "__main__":
    main()
