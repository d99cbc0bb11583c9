#!/usr/bin/env python3
"""Checks for scripts/soak/kill9.sh.

  compare.py checkpoints A B        the two safetensors files hold the same tensors (bit for
                                    bit) and metadata, the provenance's command line aside
  compare.py whole FILE...          each safetensors file present is complete (header parses,
                                    every tensor's bytes inside the file)
  compare.py subset CLEAN OUT [--ignore NAME ...]
                                    every file under OUT (hidden names aside) is byte-equal to
                                    the same path under CLEAN: a kill left nothing partial
                                    under a final name; prints how many hidden temporaries
                                    (a killed process's) remain
  compare.py complete FOLDER        every file under FOLDER (hidden names aside) is whole as
                                    far as its format tells: checkpoints, JSON, JSONL, npy
                                    arrays, PNGs; prints how many hidden temporaries remain
  compare.py experiment CLEAN OUT   a finished `hava experiment synth` folder equals a clean
                                    run's: every file of CLEAN is in OUT; checkpoints' tensors
                                    bit for bit; JSON, JSONL, CSV, TOML and text equal once the
                                    folders' own paths, the wall-clock fields (seconds,
                                    frames_per_second, timings, command_line) and the training
                                    logs' resume records (and their line count) are set aside;
                                    PNGs byte-equal; the Markdown reports are renderings of
                                    the JSON ones and are only required to exist
"""

import json
import os
import struct
import sys


def read_safetensors(path):
    with open(path, "rb") as f:
        data = f.read()
    if len(data) < 8:
        raise ValueError(f"{path}: {len(data)} bytes, shorter than the header length")
    (n,) = struct.unpack("<Q", data[:8])
    if 8 + n > len(data):
        raise ValueError(f"{path}: header of {n} bytes runs past the end")
    header = json.loads(data[8 : 8 + n])
    body = data[8 + n :]
    tensors = {}
    for name, info in header.items():
        if name == "__metadata__":
            continue
        start, end = info["data_offsets"]
        if end > len(body):
            raise ValueError(f"{path}: tensor {name} runs past the end")
        tensors[name] = (info["dtype"], tuple(info["shape"]), body[start:end])
    return header.get("__metadata__", {}), tensors


def checkpoints(a, b):
    meta_a, tensors_a = read_safetensors(a)
    meta_b, tensors_b = read_safetensors(b)
    if tensors_a != tensors_b:
        differ = sorted(k for k in set(tensors_a) | set(tensors_b) if tensors_a.get(k) != tensors_b.get(k))
        print(f"tensors differ: {differ[:5]}", file=sys.stderr)
        return 1
    for meta in (meta_a, meta_b):
        if "hava.provenance" in meta:
            provenance = json.loads(meta["hava.provenance"])
            provenance.pop("command_line", None)
            meta["hava.provenance"] = provenance
    if meta_a != meta_b:
        keys = sorted(k for k in set(meta_a) | set(meta_b) if meta_a.get(k) != meta_b.get(k))
        print(f"metadata differs: {keys}", file=sys.stderr)
        return 1
    return 0


def whole(paths):
    for path in paths:
        try:
            read_safetensors(path)
        except (ValueError, KeyError, json.JSONDecodeError) as e:
            print(f"{path}: incomplete: {e}", file=sys.stderr)
            return 1
    return 0


class Walk:
    """The files under a folder that users see (hidden names aside: those are a writer's
    temporaries), counting the hidden ones passed over."""

    def __init__(self, folder):
        self.folder = folder
        self.hidden = 0

    def __iter__(self):
        for root, dirs, files in os.walk(self.folder):
            kept = [d for d in dirs if not d.startswith(".")]
            self.hidden += len(dirs) - len(kept)
            dirs[:] = kept
            for name in files:
                if name.startswith("."):
                    self.hidden += 1
                else:
                    yield name, os.path.join(root, name)


def subset(clean, out, ignore):
    if not os.path.exists(out):
        print("0 files, 0 hidden temporaries")
        return 0
    checked = 0
    walk = Walk(out)
    for name, path in walk:
        if name in ignore:
            continue
        twin = os.path.join(clean, os.path.relpath(path, out))
        if not os.path.isfile(twin):
            print(f"{path}: no such file in the clean run", file=sys.stderr)
            return 1
        with open(path, "rb") as f, open(twin, "rb") as g:
            if f.read() != g.read():
                print(f"{path}: differs from the clean run's (partial?)", file=sys.stderr)
                return 1
        checked += 1
    print(f"{checked} files, {walk.hidden} hidden temporaries")
    return 0


WALL_CLOCK = {
    "seconds", "total_seconds", "elapsed_seconds", "generation_seconds", "speech_seconds",
    "frames_per_second", "time_s", "frames_per_s", "elapsed_s", "timings", "command_line",
    # The training log's own length, which counts its resume records.
    "metrics_lines",
}


def without_wall_clock(value):
    if isinstance(value, dict):
        return {k: without_wall_clock(v) for k, v in value.items() if k not in WALL_CLOCK}
    if isinstance(value, list):
        return [without_wall_clock(v) for v in value]
    return value


def comparable_text(path, folder):
    with open(path, encoding="utf-8") as f:
        text = f.read().replace(os.path.abspath(folder), "<run>")
    if path.endswith(".json"):
        return without_wall_clock(json.loads(text))
    if path.endswith(".jsonl"):
        # A training log records each resume; the records of the training itself must agree.
        records = [json.loads(line) for line in text.splitlines() if line.strip()]
        return [without_wall_clock(r) for r in records if r.get("kind") != "resume"]
    return text


def comparable_meta(meta, folder):
    """A checkpoint's metadata with its JSON values parsed, the folder's path and the
    wall-clock fields set aside."""
    parsed = {}
    for key, value in meta.items():
        try:
            parsed[key] = json.loads(value)
        except (TypeError, ValueError):
            parsed[key] = value
    text = json.dumps(parsed).replace(os.path.abspath(folder), "<run>")
    return without_wall_clock(json.loads(text))


def experiment(clean, out):
    checked = 0
    for name, a in Walk(clean):
        b = os.path.join(out, os.path.relpath(a, clean))
        if not os.path.isfile(b):
            print(f"{b}: missing (the clean run has it)", file=sys.stderr)
            return 1
        if name.endswith(".md"):
            same = True
        elif name.endswith(".safetensors"):
            meta_a, tensors_a = read_safetensors(a)
            meta_b, tensors_b = read_safetensors(b)
            same = tensors_a == tensors_b and comparable_meta(meta_a, clean) == comparable_meta(meta_b, out)
        elif name.endswith((".json", ".jsonl", ".csv", ".toml", ".txt")):
            same = comparable_text(a, clean) == comparable_text(b, out)
        else:
            with open(a, "rb") as f, open(b, "rb") as g:
                same = f.read() == g.read()
        if not same:
            print(f"{b}: differs from the clean run's {a}", file=sys.stderr)
            return 1
        checked += 1
    print(f"{checked} files equal")
    return 0


def whole_file(name, path):
    """Raises unless the file is whole as far as its format tells."""
    if name.endswith(".safetensors"):
        read_safetensors(path)
    elif name.endswith(".json"):
        with open(path, encoding="utf-8") as f:
            json.load(f)
    elif name.endswith(".jsonl"):
        with open(path, encoding="utf-8") as f:
            for line in f:
                json.loads(line)
    elif name.endswith(".npy"):
        import numpy as np

        np.load(path)
    elif name.endswith(".png"):
        with open(path, "rb") as f:
            data = f.read()
        if not (data.startswith(b"\x89PNG") and data[-12:-8] == b"\0\0\0\0" and data[-8:-4] == b"IEND"):
            raise ValueError("no IEND chunk at the end")


def complete(folder):
    checked = 0
    walk = Walk(folder)
    for name, path in walk:
        try:
            whole_file(name, path)
        except (ValueError, KeyError, OSError, EOFError) as e:
            print(f"{path}: incomplete: {e}", file=sys.stderr)
            return 1
        checked += 1
    print(f"{checked} files, {walk.hidden} hidden temporaries")
    return 0


def main(argv):
    if len(argv) == 2 and argv[0] == "complete":
        return complete(argv[1])
    if len(argv) == 3 and argv[0] == "experiment":
        return experiment(argv[1], argv[2])
    if len(argv) == 3 and argv[0] == "checkpoints":
        return checkpoints(argv[1], argv[2])
    if argv and argv[0] == "whole":
        return whole(argv[1:])
    if len(argv) >= 3 and argv[0] == "subset":
        ignore = set()
        rest = argv[3:]
        while rest[:1] == ["--ignore"] and len(rest) >= 2:
            ignore.add(rest[1])
            rest = rest[2:]
        return subset(argv[1], argv[2], ignore)
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
