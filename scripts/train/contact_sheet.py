#!/usr/bin/env python3
"""Contact sheet of a talking head saying three sounds: a bilabial closure (m, b, p), a
rounded vowel (u), an open vowel (a), for one or more models and heads on one corpus
sentence.

For each model and head (`--heads`: ict, the ICT head driven by ARKit weights, and/or
canonical, the bare default face), `hava animate` renders the sentence's preview video
(still head); per kind the frame where the truth shows the shape most within that kind's
phonemes (the corpus's phonemes/KEY.json, shifted by the viseme lead) is cut out with
ffmpeg, and matplotlib lays the frames out, one row per model and head, titled with the
predicted and the true inner-lip gap (signed, vertices 13/14 of the default face) and mouth
width (outer corners 61/291) of that frame,
each as its change from the rest (the default face for the prediction, the subject's own
template for the truth: the subjects of a corpus made with `--head ict` are other heads),
and the ICT head's own, from its rest (the default face's rest expression on it).

  python3 scripts/train/contact_sheet.py --corpus runs/ict-model/corpus --heads ict \\
      --key Synth_11_en-029-m4_sentence04 --model before=OLD.safetensors \\
      --model after=assets/models/default.safetensors --out docs/images/ict_contact_sheet.png

Needs hava (HAVA_BIN or PATH), ffmpeg, numpy and matplotlib.
"""

import argparse
import json
import os
import pathlib
import pickle
import subprocess
import tempfile

import numpy as np

# (title, phoneme class as hava-synth names it, what the truth does most there)
KINDS = [
    ("closed on /{}/", "Bilabial", "min gap"),
    ("rounded on /{}/", "CloseRoundedVowel", "min width"),
    ("open on /{}/", "OpenVowel", "max gap"),
]
UPPER, LOWER, LEFT, RIGHT = 13, 14, 291, 61


def pick_frames(phonemes, truth, fps, lead_s):
    """Per kind, the frame within the class's phonemes (shifted earlier by the viseme lead,
    as the corpus's mouth leads its sound) where the truth shows the shape most: the
    smallest gap on a bilabial, the narrowest mouth on a rounded vowel, the widest opening
    on an open vowel."""
    picks = []
    for label, cls, extreme in KINDS:
        hits = [p for p in phonemes if p["class"] == cls]
        if not hits:
            raise SystemExit(f"the sentence has no {cls} phoneme")
        best = None
        for hit in hits:
            first = max(int(round((hit["start_s"] - lead_s) * fps)), 0)
            last = min(int(round((hit["end_s"] - lead_s) * fps)), len(truth) - 1)
            for frame in range(first, last + 1):
                value = gap_mm(truth, frame) if extreme.endswith("gap") else width_mm(truth, frame)
                score = -value if extreme.startswith("min") else value
                if best is None or score > best[0]:
                    best = (score, frame, hit["name"])
        if best is None:
            raise SystemExit(f"the sentence's {cls} phonemes have no frames")
        picks.append((label.format(best[2]), best[1]))
    return picks


def gap_mm(frames, index):
    """The signed vertical inner-lip gap (as hava eval measures it: below 0 when pressed)."""
    v = frames[index].reshape(-1, 3)
    return float((v[UPPER, 1] - v[LOWER, 1]) * 1000.0)


def width_mm(frames, index):
    v = frames[index].reshape(-1, 3)
    return float(np.linalg.norm(v[LEFT] - v[RIGHT]) * 1000.0)


DEFAULT_FACE = pathlib.Path(__file__).resolve().parents[2] / "assets/face/canonical_face.obj"


def load_obj_vertices(path):
    """The `v` lines of an OBJ file."""
    return [[float(x) for x in line.split()[1:4]]
            for line in pathlib.Path(path).read_text().splitlines() if line.startswith("v ")]


def head_landmarks(head_motion):
    """The default face's vertices on the ICT head's frames (assets/ict's correspondence:
    a triangle and barycentric weights per vertex), flattened per frame."""
    ict = np.load(pathlib.Path(__file__).resolve().parents[2] / "assets/ict/ict_head.npz")
    corners = ict["triangles"][ict["landmark_triangle"]]  # (468, 3) vertex ids
    bary = ict["landmark_barycentric"].astype(np.float64)  # (468, 3)
    points = np.einsum("tlcx,lc->tlx", head_motion[:, corners, :], bary)
    return points.reshape(points.shape[0], -1)


def corpus_lead_s(corpus):
    """The viseme lead hava data synth made the corpus with (its synth.json; for a corpus
    joined by hava data merge, its first part's), else 0."""
    manifest = corpus / "synth.json"
    if not manifest.exists() and (corpus / "dataset.json").exists():
        parts = json.loads((corpus / "dataset.json").read_text()).get("merged_from", [])
        manifest = pathlib.Path(parts[0]) / "synth.json" if parts else manifest
    if not manifest.exists():
        return 0.0
    return json.loads(manifest.read_text())["options"].get("viseme_lead_s", 0.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--corpus", required=True)
    ap.add_argument("--key", required=True)
    ap.add_argument("--model", action="append", required=True, help="LABEL=CHECKPOINT")
    ap.add_argument("--out", required=True)
    ap.add_argument("--heads", default="canonical",
                    help="comma-separated heads to show per model: ict, canonical")
    ap.add_argument("--lead-ms", type=float, default=None,
                    help="the corpus's viseme lead (default: its synth.json's, a merged "
                         "corpus's first part's, else 0): each phoneme is looked for that "
                         "much earlier")
    args = ap.parse_args()
    hava = os.environ.get("HAVA_BIN", "hava")
    corpus = pathlib.Path(args.corpus)
    info = json.loads((corpus / "phonemes" / f"{args.key}.json").read_text())
    fps = info["fps"]
    lead_s = args.lead_ms / 1000.0 if args.lead_ms is not None else corpus_lead_s(corpus)
    truth = np.load(corpus / "vertices_npy" / f"{args.key}.npy")
    truth = truth.reshape(truth.shape[0], -1)
    picks = pick_frames(info["phonemes"], truth, fps, lead_s)
    subject = args.key.rsplit("_sentence", 1)[0]
    with open(corpus / "templates.pkl", "rb") as f:
        truth_rest = np.asarray(pickle.load(f)[subject], dtype=np.float64).reshape(1, -1)
    wav = corpus / "wav" / f"{args.key}.wav"
    # The prediction's rest: the default face, what `hava animate` animates.
    rest = np.asarray(load_obj_vertices(DEFAULT_FACE)).reshape(1, -1)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [(label, ckpt, head) for label, ckpt in (m.split("=", 1) for m in args.model)
            for head in args.heads.split(",")]
    fig, axes = plt.subplots(len(rows), len(picks), figsize=(3.2 * len(picks), 3.4 * len(rows)))
    axes = np.atleast_2d(axes)
    with tempfile.TemporaryDirectory() as tmp:
        for row, (label, ckpt, head) in enumerate(rows):
            out = pathlib.Path(tmp) / f"{label}_{head}"
            subprocess.run([hava, "animate", str(wav), "--model", ckpt, "--pose", "none",
                            "--head", head, "--formats", "mp4,npy", "--out", str(out)],
                           check=True, stdout=subprocess.DEVNULL)
            video = next(out.glob("*.mp4"))
            # With the ICT head, face_motion.npy is the head's; the network's 468 vertices
            # are in landmarks.npy.
            motion = out / "landmarks.npy"
            predicted = np.load(motion if motion.exists() else out / "face_motion.npy")
            predicted = predicted.reshape(predicted.shape[0], -1)
            on_head = head_landmarks(np.load(out / "face_motion.npy")) if head == "ict" else None
            # The ICT head's rest: its frame where the network's face is nearest the
            # default face (the solver maps the template itself to the rest expression).
            nearest = int(np.argmin(np.linalg.norm(predicted - rest, axis=1)))
            head_rest = on_head[nearest:nearest + 1] if on_head is not None else None
            for col, (what, frame) in enumerate(picks):
                frame = min(frame, len(predicted) - 1)
                t = (frame + 0.5) / fps
                png = pathlib.Path(tmp) / f"{label}_{head}_{col}.png"
                subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-ss", f"{t:.3f}", "-i",
                                str(video), "-frames:v", "1", str(png)], check=True)
                ax = axes[row, col]
                img = plt.imread(png)
                h, w = img.shape[:2]
                # The lower face: the ICT preview frames the whole face and brow, the
                # canonical one the mask alone.
                top, bottom, side = (0.42, 0.9, 0.22) if head == "ict" else (0.45, 0.95, 0.2)
                ax.imshow(img[int(h * top):int(h * bottom), int(w * side):int(w * (1 - side))])
                ax.set_xticks([])
                ax.set_yticks([])
                d_gap = gap_mm(predicted, frame) - gap_mm(rest, 0)
                d_width = width_mm(predicted, frame) - width_mm(rest, 0)
                t_gap = gap_mm(truth, frame) - gap_mm(truth_rest, 0)
                t_width = width_mm(truth, frame) - width_mm(truth_rest, 0)
                title = (f"{label} ({head}): {what}\ngap {d_gap:+.1f} mm (truth {t_gap:+.1f}), "
                         f"width {d_width:+.1f} ({t_width:+.1f})")
                if on_head is not None:
                    # The ICT head's own lips: its neutral rests closed, the default
                    # face's 5.5 mm apart, so its gap reads lower by about that much.
                    title += (f"\non the head: gap {gap_mm(on_head, frame) - gap_mm(head_rest, 0):+.1f}, "
                              f"width {width_mm(on_head, frame) - width_mm(head_rest, 0):+.1f}")
                ax.set_title(title, fontsize=9)
        fig.suptitle(f"{args.key} ({info['voice']['name']}, never trained on): \"{info['text']}\"",
                     fontsize=9)
        fig.tight_layout()
        fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
