#!/usr/bin/env python3
"""How close can a model trained on the synthetic corpus come to a real speaker's lips?

The corpus's truth is the rig's motion for espeak-ng's phonemes. This script measures that
truth itself against real people: for each video clip whose words are known, the clip's
sentence is synthesised (`hava data synth --corpus-dir`, the default model's corpus
settings: `--head ict` (or `--head rig`), the 100 ms lead) by several espeak-ng voices, each utterance is
time-aligned to the real soundtrack by dynamic time warping (librosa's DTW on per-utterance
normalised MFCCs and their deltas), and its lip gap and mouth width, so warped, are
compared with the lips `hava eval-video` tracked on the video, with eval-video's
definitions (vertices 13/14 along the rig's up axis, corners 61/291, each relative to its
median and divided by the inter-ocular distance 33/263; Pearson r at zero lag, the best r
within +-3 frames, amplitude = (p95 - p5) over the video's). Beside it, the model's own
prediction on the real audio (eval-video's animation) on the same clips.

A perfect model of the corpus would reproduce the warped truth, so its figures are what
training on this corpus can reach at best, up to the warping's own error. That error is
measured too: each voice's utterance warped onto another voice's audio against that
voice's true motion (the rig's truth is known for both).

  python3 scripts/eval/rig_oracle.py --out runs/oracle \\
      ../shared/assets/video/obama/clip0{6,7,8,9}.mp4

Writes OUT/report.md, OUT/report.json and OUT/<clip>_oracle.png. Needs a release hava
(HAVA_BIN or PATH) with `hava setup` done, espeak-ng, ffmpeg, numpy, librosa, matplotlib.
The clips' sentences come from SOURCES.tsv beside the videos (the file-name sentence,
a leading "Speaker:" label dropped) or from --text CLIP=SENTENCE.
"""

import argparse
import csv
import functools
import json
import os
import pathlib
import subprocess

import librosa
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[2]
FACE = REPO / "assets" / "face"
UPPER, LOWER, LEFT_CORNER, RIGHT_CORNER, LEFT_EYE, RIGHT_EYE = 13, 14, 291, 61, 263, 33
UP = np.array([0.0, 1.0, 0.0])
VOICES = ["en-us", "en-gb-x-rp", "en-us+m3", "en-us+f2"]
SR = 16000
HOP = 160  # 10 ms
MAX_LAG = 3  # video frames, about +-100 ms at 29.97 fps
LOUDNESS_AHEAD_S = 0.1  # the corpus's lead: the mouth moves before its sound
LOUDNESS_K = (0.2, 0.4, 0.7, 1.0)


def hava():
    return os.environ.get("HAVA_BIN", "hava")


def signed_gap(points):
    """The inner lips' signed gap of frames of points [T, N, 3], along the up axis."""
    return (points[:, UPPER] - points[:, LOWER]) @ UP


def median_iod(points):
    return np.median(np.linalg.norm(points[:, LEFT_EYE] - points[:, RIGHT_EYE], axis=1))


def mouth_series(points):
    """(gap, width) of frames of points [T, N, 3], relative to their medians, in IODs."""
    gap = signed_gap(points)
    width = np.linalg.norm(points[:, LEFT_CORNER] - points[:, RIGHT_CORNER], axis=1)
    iod = median_iod(points)
    return (gap - np.median(gap)) / iod, (width - np.median(width)) / iod


def loudness_z(wav, fps, frames):
    """The speech's smoothed loudness (RMS dB, 90 ms) LOUDNESS_AHEAD_S ahead of each frame,
    as a z-score clipped to +-1.5."""
    y, _ = librosa.load(wav, sr=SR, mono=True)
    db = 20 * np.log10(librosa.feature.rms(y=y, frame_length=400, hop_length=HOP)[0] + 1e-4)
    db = np.convolve(db, np.ones(9) / 9, mode="same")
    e = np.interp(np.arange(frames) / fps + LOUDNESS_AHEAD_S, np.arange(len(db)) * HOP / SR, db)
    return np.clip((e - np.median(e)) / (np.std(e) + 1e-8), -1.5, 1.5)


def loudness_scaled_gap(points, z, k):
    """The lip gap of frames `points` with its opening above the p5 level scaled by
    (1 + k z): targets that open more on loud (stressed) syllables. Relative to its median,
    in IODs, as mouth_series."""
    gap = signed_gap(points)
    floor = np.percentile(gap, 5)
    gap = floor + (gap - floor) * np.clip(1 + k * z, 0.2, 3.0)
    return (gap - np.median(gap)) / median_iod(points)


def agreement(video, predicted):
    """r at zero lag, the best r within +-MAX_LAG (and its lag: positive = late), amplitude."""

    def r(a, b):
        return float(np.corrcoef(a, b)[0, 1])

    n = len(video)
    best = (r(video, predicted), 0)
    for lag in range(-MAX_LAG, MAX_LAG + 1):
        # positive lag: the prediction is late, so its frame k + lag meets the video's k
        if lag >= 0:
            a, b = video[: n - lag], predicted[lag:]
        else:
            a, b = video[-lag:], predicted[: n + lag]
        value = r(a, b)
        if value > best[0]:
            best = (value, lag)
    amp = lambda x: np.percentile(x, 95) - np.percentile(x, 5)  # noqa: E731
    return {
        "r": r(video, predicted),
        "r_best": best[0],
        "lag": best[1],
        "amplitude": float(amp(predicted) / amp(video)),
    }


@functools.lru_cache(maxsize=None)
def features(wav):
    """Per-utterance normalised MFCCs and deltas, one column per 10 ms (each file read once:
    a soundtrack meets every voice)."""
    y, _ = librosa.load(wav, sr=SR, mono=True)
    mfcc = librosa.feature.mfcc(y=y, sr=SR, n_mfcc=13, n_fft=400, hop_length=HOP, n_mels=40)
    x = np.vstack([mfcc, librosa.feature.delta(mfcc)])
    return (x - x.mean(axis=1, keepdims=True)) / (x.std(axis=1, keepdims=True) + 1e-8)


def warp(target_wav, source_wav):
    """A function mapping target-audio seconds to source-audio seconds (DTW path)."""
    target, source = features(target_wav), features(source_wav)
    _, path = librosa.sequence.dtw(X=target, Y=source, metric="euclidean")
    path = path[::-1]
    mapped = np.zeros(target.shape[1])
    for i in range(target.shape[1]):
        mapped[i] = path[path[:, 0] == i, 1].mean()
    frame_times = np.arange(target.shape[1]) * HOP / SR
    return lambda t: np.interp(t, frame_times, mapped * HOP / SR)


def sample(series, fps, times):
    """series at `fps` read at `times` seconds (linear, ends held)."""
    return np.interp(times * fps, np.arange(len(series)), series)


def clip_sentences(videos, texts):
    sentences = {}
    for video in videos:
        stem = pathlib.Path(video).stem
        if stem in texts:
            sentences[stem] = texts[stem]
            continue
        sources = pathlib.Path(video).parent / "SOURCES.tsv"
        with open(sources, newline="") as f:
            for row in csv.DictReader(f, delimiter="\t"):
                if row["clip"] == f"{stem}.mp4":
                    text = row["sentence named by the source file"].strip()
                    head, _, rest = text.partition(":")
                    # "The President: We all know..." names the speaker
                    if rest and len(head.split()) <= 3 and head[:1].isupper():
                        text = rest.strip()
                    sentences[stem] = text
        if stem not in sentences:
            raise SystemExit(f"{video}: no sentence in {sources}; pass --text {stem}=...")
    return sentences


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("videos", nargs="+")
    ap.add_argument("--out", required=True, type=pathlib.Path)
    ap.add_argument("--model", help="checkpoint for eval-video (default: the default model)")
    ap.add_argument("--voices", default=",".join(VOICES))
    ap.add_argument("--text", action="append", default=[], help="CLIP=SENTENCE")
    ap.add_argument("--viseme-lead-ms", type=float, default=100.0,
                    help="the corpus's lead (the default model's corpus: 100)")
    ap.add_argument("--head", default="ict", choices=["ict", "rig"],
                    help="the corpus's faces (hava data synth --head; the default model's: ict)")
    ap.add_argument("--video-dir", type=pathlib.Path,
                    help="an earlier run's OUT/video to reuse (tracking takes minutes)")
    args = ap.parse_args()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    texts = dict(t.split("=", 1) for t in args.text)
    sentences = clip_sentences(args.videos, texts)
    voices = args.voices.split(",")

    video_dir = args.video_dir or out / "video"
    if not (video_dir / "report.json").exists():
        cmd = [hava(), "eval-video", *args.videos, "--out", str(video_dir)]
        if args.model:
            cmd += ["--model", args.model]
        subprocess.run(cmd, check=True)

    tts = out / "tts"
    if not (tts / "synth.json").exists():
        text_dir = out / "sentences"
        text_dir.mkdir(exist_ok=True)
        (text_dir / "en.txt").write_text("\n".join(sentences.values()) + "\n")
        subprocess.run(
            [hava(), "data", "synth", "--head", args.head,
             "--template", str(FACE / "canonical_face.obj"), "--rig", str(FACE / "rig.toml"),
             "--out", str(tts), "--sentences", str(len(sentences)), "--voices", ",".join(voices),
             "--corpus-dir", str(text_dir), "--viseme-lead-ms", str(args.viseme_lead_ms),
             "--seed", "0"],
            check=True,
        )
    fps_tts = json.loads((tts / "synth.json").read_text())["fps"]
    # (sentence, voice) -> sequence key
    utterances = {}
    for meta in sorted((tts / "phonemes").glob("*.json")):
        info = json.loads(meta.read_text())
        subject = meta.stem.rsplit("_sentence", 1)[0]
        utterances[(info["text"], subject)] = meta.stem
    subjects = sorted({s for _, s in utterances})

    def tts_points(key):
        v = np.load(tts / "vertices_npy" / f"{key}.npy")
        return v.reshape(len(v), -1, 3).astype(np.float64)

    def tts_series(key):
        return mouth_series(tts_points(key))

    def model_series(vertices_npy, wav):
        """The model's (gap, width) and its frame rate (frames over the audio's length)."""
        v = np.load(vertices_npy)
        v = v.reshape(len(v), -1, 3).astype(np.float64)
        return (*mouth_series(v), len(v) / librosa.get_duration(path=wav))

    def model_on_tts(key):
        """The model's animation of a synthetic utterance (made once, kept in OUT/tts_model)."""
        folder = out / "tts_model" / key
        wav = tts / "wav" / f"{key}.wav"
        if not (folder / "vertices.npy").exists():
            cmd = [hava(), "animate", str(wav), "--out", str(folder), "--formats", "npy",
                   "--pose", "none", "--head", "canonical"]
            if args.model:
                cmd += ["--model", args.model]
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        return model_series(folder / "vertices.npy", wav)

    cross_domain = {"gap": [], "width": []}
    # What simple changes of the truth would give: pooled (video gap, candidate) series.
    envelope = ([], [])
    scaled = {k: ([], []) for k in LOUDNESS_K}
    rows, pooled = [], {"oracle": ([], [], [], []), "model": ([], [], [], [])}
    for stem, sentence in sentences.items():
        track = np.load(video_dir / "track" / stem / "metric_landmarks.npy")
        fps_video = json.loads((video_dir / "track" / stem / "track.json").read_text())["fps"]
        v_gap, v_width = mouth_series(track.astype(np.float64))
        times = np.arange(len(v_gap)) / fps_video
        wav = video_dir / f"{stem}.wav"

        # the model's frames are at the animation's rate; eval-video resamples them too
        m_gap, m_width, fps_model = model_series(
            video_dir / "animation" / stem / "vertices.npy", wav)
        m_gap, m_width = sample(m_gap, fps_model, times), sample(m_width, fps_model, times)
        row = {"clip": stem, "frames": len(v_gap), "sentence": sentence,
               "model": {"gap": agreement(v_gap, m_gap), "width": agreement(v_width, m_width)},
               "voices": {}}
        pooled["model"][0].extend(v_gap)
        pooled["model"][1].extend(m_gap)
        pooled["model"][2].extend(v_width)
        pooled["model"][3].extend(m_width)

        oracle_gaps, oracle_widths = [], []
        scaled_gaps = {k: [] for k in LOUDNESS_K}
        envelope[0].extend(v_gap)
        envelope[1].extend(loudness_z(wav, fps_video, len(v_gap)))
        for subject in subjects:
            key = utterances[(sentence, subject)]
            to_tts = warp(wav, tts / "wav" / f"{key}.wav")
            s_gap, s_width = tts_series(key)
            o_gap = sample(s_gap, fps_tts, to_tts(times))
            o_width = sample(s_width, fps_tts, to_tts(times))
            # The warp across domains (synthetic voice onto the real one), checked where both
            # sides are known: the model's motion for the synthetic utterance, warped, against
            # its motion for the real audio.
            t_gap, t_width, fps_t = model_on_tts(key)
            cross_domain["gap"].append(
                agreement(m_gap, sample(t_gap, fps_t, to_tts(times))))
            cross_domain["width"].append(
                agreement(m_width, sample(t_width, fps_t, to_tts(times))))
            points = tts_points(key)
            z = loudness_z(tts / "wav" / f"{key}.wav", fps_tts, len(points))
            for k in LOUDNESS_K:
                scaled_gaps[k].append(
                    sample(loudness_scaled_gap(points, z, k), fps_tts, to_tts(times)))
            oracle_gaps.append(o_gap)
            oracle_widths.append(o_width)
            row["voices"][subject] = {
                "gap": agreement(v_gap, o_gap), "width": agreement(v_width, o_width)}
        # The voices' mean: what a model that averages over speakers would show.
        o_gap, o_width = np.mean(oracle_gaps, axis=0), np.mean(oracle_widths, axis=0)
        for k in LOUDNESS_K:
            scaled[k][0].extend(v_gap)
            scaled[k][1].extend(np.mean(scaled_gaps[k], axis=0))
        row["oracle"] = {"gap": agreement(v_gap, o_gap), "width": agreement(v_width, o_width)}
        pooled["oracle"][0].extend(v_gap)
        pooled["oracle"][1].extend(o_gap)
        pooled["oracle"][2].extend(v_width)
        pooled["oracle"][3].extend(o_width)
        rows.append(row)

        fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
        for a, (name, v, o, m) in zip(
            ax, [("lip gap", v_gap, o_gap, m_gap), ("mouth width", v_width, o_width, m_width)]
        ):
            a.plot(times, v, "k", label="video (tracked)")
            a.plot(times, o, "C0", label="corpus truth, warped (voices' mean)")
            a.plot(times, m, "C3--", label="model on the real audio")
            a.set_ylabel(f"{name}\n(IODs)")
        ax[0].set_title(f"{stem}: {sentence}", fontsize=9)
        ax[0].legend(fontsize=7)
        ax[1].set_xlabel("time (s)")
        fig.tight_layout()
        fig.savefig(out / f"{stem}_oracle.png", dpi=80)
        plt.close(fig)

    # The warping's own error: voice A's utterance warped onto voice B's audio against B's truth.
    calibration = {"gap": [], "width": []}
    for sentence in sentences.values():
        for a in subjects:
            for b in subjects:
                if a == b:
                    continue
                ka, kb = utterances[(sentence, a)], utterances[(sentence, b)]
                b_gap, b_width = tts_series(kb)
                times = np.arange(len(b_gap)) / fps_tts
                to_a = warp(tts / "wav" / f"{kb}.wav", tts / "wav" / f"{ka}.wav")
                a_gap, a_width = tts_series(ka)
                calibration["gap"].append(agreement(b_gap, sample(a_gap, fps_tts, to_a(times))))
                calibration["width"].append(
                    agreement(b_width, sample(a_width, fps_tts, to_a(times))))

    def pool(kind):
        vg, pg, vw, pw = (np.array(x) for x in pooled[kind])
        return {"gap": agreement(vg, pg), "width": agreement(vw, pw)}

    def median_of(agreements):
        return {k: {m: float(np.median([c[m] for c in v])) for m in ("r", "amplitude")}
                for k, v in agreements.items()}

    summary = {
        "clips": rows,
        "pooled": {"oracle": pool("oracle"), "model": pool("model")},
        "calibration": median_of(calibration),
        "cross_domain_calibration": median_of(cross_domain),
        "loudness_envelope_gap_r": float(np.corrcoef(*envelope)[0, 1]),
        "loudness_scaled_truth_gap_r": {
            str(k): float(np.corrcoef(*scaled[k])[0, 1]) for k in LOUDNESS_K},
    }
    (out / "report.json").write_text(json.dumps(summary, indent=2))

    lines = [
        "| clip | frames | truth warped: gap r (best, lag) | gap amp. | width r (best) | width amp."
        " | model: gap r (best) | gap amp. | width r (best) | width amp. |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]

    def cells(d):
        g, w = d["gap"], d["width"]
        return (f"{g['r']:.3f} ({g['r_best']:.3f}, {g['lag']:+d}) | {g['amplitude']:.2f} | "
                f"{w['r']:.3f} ({w['r_best']:.3f}) | {w['amplitude']:.2f}")

    for row in rows:
        lines.append(f"| {row['clip']} | {row['frames']} | {cells(row['oracle'])} | "
                     f"{cells(row['model'])} |")
    p = summary["pooled"]
    lines.append(f"| pooled | {sum(r['frames'] for r in rows)} | {cells(p['oracle'])} | "
                 f"{cells(p['model'])} |")
    lines.append("")
    lines.append("Per voice, gap r against the video (zero lag):")
    lines.append("")
    lines.append("| clip | " + " | ".join(subjects) + " |")
    lines.append("|---|" + "---|" * len(subjects))
    for row in rows:
        lines.append(f"| {row['clip']} | "
                     + " | ".join(f"{row['voices'][s]['gap']['r']:.3f}" for s in subjects) + " |")
    c = summary["calibration"]
    lines.append("")
    lines.append(
        f"Warping's own error (one voice's truth warped onto another's audio, against that "
        f"voice's truth, median of {len(calibration['gap'])} pairs): gap r {c['gap']['r']:.3f}, "
        f"amplitude {c['gap']['amplitude']:.2f}; width r {c['width']['r']:.3f}, "
        f"amplitude {c['width']['amplitude']:.2f}.")
    c = summary["cross_domain_calibration"]
    lines.append("")
    lines.append(
        f"The warp across domains (the model's motion for each synthetic utterance warped "
        f"onto the real audio, against its motion for the real audio, median of "
        f"{len(cross_domain['gap'])}): gap r {c['gap']['r']:.3f}, amplitude "
        f"{c['gap']['amplitude']:.2f}; width r {c['width']['r']:.3f}, amplitude "
        f"{c['width']['amplitude']:.2f}.")
    lines.append("")
    lines.append(
        f"Simple changes of the truth (pooled gap r, zero lag): the real speech's loudness "
        f"{LOUDNESS_AHEAD_S * 1000:.0f} ms ahead alone "
        f"{summary['loudness_envelope_gap_r']:.3f}; the truth's opening scaled by its own "
        f"speech's loudness, x(1 + k z): "
        + ", ".join(f"k {k} {summary['loudness_scaled_truth_gap_r'][str(k)]:.3f}"
                    for k in LOUDNESS_K) + ".")
    report = "\n".join(lines) + "\n"
    (out / "report.md").write_text(report)
    print(report, end="")


if __name__ == "__main__":
    main()
