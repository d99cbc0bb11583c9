#!/usr/bin/env python3
"""PyTorch eager twin of one hava stage-1 training step, for `hava bench`.

Usage: python3 scripts/bench/torch_train_step.py DIR

DIR holds what the Rust benchmark wrote for the inference twin (weights.safetensors,
io.safetensors, config.json; see torch_stage1.py, whose network this reuses) plus
train.safetensors: the target vertices `target` (F, N, 3), hava's loss `loss` and hava's
gradient of every weight, `grad.<name>`. The step is forward, the L1 loss
mean(|prediction - target|), and backward (autograd). It checks loss and gradients against
hava's, times the step (best of 3 after a warm-up) with 2 threads and with each thread
count up to the CPU count, and prints one JSON object. PyTorch is a benchmark-only
dependency.
"""
import json
import os
import sys
import time

import torch
from safetensors.torch import load_file

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from torch_stage1 import Stage1  # noqa: E402


def step(model, params, d, target):
    for p in params.values():
        p.grad = None
    loss = (model(d) - target).abs().mean()
    loss.backward()
    return loss


def best_time(model, params, d, target, repeats=3):
    step(model, params, d, target)
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        step(model, params, d, target)
        best = min(best, time.perf_counter() - t)
    return best


def main():
    folder = sys.argv[1]
    w = load_file(os.path.join(folder, "weights.safetensors"))
    io = load_file(os.path.join(folder, "io.safetensors"))
    train = load_file(os.path.join(folder, "train.safetensors"))
    with open(os.path.join(folder, "config.json")) as f:
        cfg = json.load(f)
    params = {k: v.clone().requires_grad_(True) for k, v in w.items()}
    model = Stage1(params, io, cfg)
    d, target = io["features"], train["target"]
    loss = step(model, params, d, target)
    loss_diff = abs(loss.item() - train["loss"].item())
    worst, compared = 0.0, 0
    for name, p in params.items():
        key = "grad." + name
        if key not in train:
            continue
        ours = p.grad if p.grad is not None else torch.zeros_like(p)
        scale = train[key].abs().max().item()
        if scale > 0:
            worst = max(worst, (ours - train[key]).abs().max().item() / scale)
            compared += 1
    times = {}
    for threads in sorted({1, 2, os.cpu_count() or 2}):
        torch.set_num_threads(threads)
        times[threads] = best_time(model, params, d, target)
    best = min(times, key=times.get)
    print(json.dumps({
        "torch_version": torch.__version__,
        "frames": d.shape[0],
        "loss_abs_diff": loss_diff,
        "gradient_max_rel_diff": worst,
        "gradients_compared": compared,
        "seconds_2_threads": times[2],
        "seconds_best": times[best],
        "best_threads": best,
        "seconds_by_threads": {str(k): v for k, v in times.items()},
    }))


if __name__ == "__main__":
    main()
