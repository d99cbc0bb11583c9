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


def subset(clean, out, ignore):
    hidden = 0
    if not os.path.exists(out):
        print("0 files, 0 hidden temporaries")
        return 0
    checked = 0
    for root, dirs, files in os.walk(out):
        kept = [d for d in dirs if not d.startswith(".")]
        hidden += len(dirs) - len(kept)
        dirs[:] = kept
        for name in files:
            if name.startswith("."):
                hidden += 1
                continue
            if name in ignore:
                continue
            path = os.path.join(root, name)
            twin = os.path.join(clean, os.path.relpath(path, out))
            if not os.path.isfile(twin):
                print(f"{path}: no such file in the clean run", file=sys.stderr)
                return 1
            with open(path, "rb") as f, open(twin, "rb") as g:
                if f.read() != g.read():
                    print(f"{path}: differs from the clean run's (partial?)", file=sys.stderr)
                    return 1
            checked += 1
    print(f"{checked} files, {hidden} hidden temporaries")
    return 0


def main(argv):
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
