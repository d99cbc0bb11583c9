#!/usr/bin/env python3
"""PyTorch eager twin of hava's stage 1, for `hava bench`.

Usage: python3 scripts/bench/torch_stage1.py DIR

DIR holds what the Rust benchmark wrote: weights.safetensors (hava-model names),
io.safetensors (features (F, W, D), template (N, 3), CSR offsets/indices, and the fast
path's output `reference` (F, N, 3)), config.json (widths). The network is built here
independently from the paper's description as hava-model documents it: ALM (valid
Conv1d + ReLU, channel-major flatten, Linear + ReLU, last Linear -> N * c_local), AGM
(padded strided Conv1d + ReLU, Linear + tanh, Linear), MLM (Fourier embedding of the
normalised vertex index, in float64), FsM (pytorch3d GraphConv w0(x_i) + sum_j w1(x_j)
with a CSR sparse matrix product for the neighbour sum, residual from layer 1, LeakyReLU,
Linear -> 3), plus the template. It checks its output against `reference`, times one
forward pass over all frames with 2 threads and with each thread count up to the CPU
count, and prints one JSON object. PyTorch is a benchmark-only dependency.
"""
import json
import math
import os
import sys
import time

import torch
import torch.nn.functional as F
from safetensors.torch import load_file


def mlm_embedding(n, freqs):
    rows = []
    for i in range(n):
        x = 2.0 * i / (n - 1) - 1.0 if n > 1 else 0.0
        angles = [2.0 ** k * math.pi * x for k in range(freqs)]
        rows.append([x] + [math.sin(a) for a in angles] + [math.cos(a) for a in angles])
    return torch.tensor(rows, dtype=torch.float64).to(torch.float32)


class Stage1(torch.nn.Module):
    def __init__(self, w, io, cfg):
        super().__init__()
        self.w, self.cfg = w, cfg
        n = io["template"].shape[0]
        self.n = n
        offsets, indices = io["offsets"], io["indices"]
        values = torch.ones(indices.shape[0], dtype=torch.float32)
        self.adj = torch.sparse_csr_tensor(offsets, indices, values, size=(n, n))
        self.mlm = mlm_embedding(n, cfg["mlm_frequencies"])
        self.template = io["template"]
        v = cfg["variant"]
        self.has_alm, self.has_agm, self.has_edges = v != "g-gcn", v != "l-gcn", v != "lg-mlp"

    def lin(self, x, name):
        return F.linear(x, self.w[name + ".weight"], self.w[name + ".bias"])

    def alm(self, d):
        x = d.transpose(1, 2)
        for k in range(self.cfg["alm_conv_layers"]):
            x = F.relu(F.conv1d(x, self.w[f"alm.conv{k}.weight"], self.w[f"alm.conv{k}.bias"]))
        x = x.flatten(1)
        last = self.cfg["alm_linear_layers"] - 1
        for k in range(last + 1):
            x = self.lin(x, f"alm.fc{k}")
            if k != last:
                x = F.relu(x)
        return x.reshape(d.shape[0], self.n, self.cfg["alm_c_local"])

    def agm(self, d):
        x = d.transpose(1, 2)
        for k in range(self.cfg["agm_convs"]):
            x = F.relu(F.conv1d(x, self.w[f"agm.conv{k}.weight"], self.w[f"agm.conv{k}.bias"],
                                stride=self.cfg["agm_stride"], padding=self.cfg["agm_padding"]))
        x = torch.tanh(self.lin(x.flatten(1), "agm.fc0"))
        return self.lin(x, "agm.fc1")

    def neighbour_sum(self, y):
        b, n, c = y.shape
        flat = y.permute(1, 0, 2).reshape(n, b * c)
        return torch.sparse.mm(self.adj, flat).reshape(n, b, c).permute(1, 0, 2)

    def forward(self, d):
        b = d.shape[0]
        parts = []
        if self.has_alm:
            parts.append(self.alm(d))
        if self.has_agm:
            g = self.agm(d)
            parts.append(g[:, None, :].expand(b, self.n, g.shape[1]))
        parts.append(self.mlm[None].expand(b, self.n, self.mlm.shape[1]))
        x = torch.cat(parts, 2)
        for k in range(self.cfg["fsm_layers"]):
            y = self.lin(x, f"fsm.gcn{k}.w0")
            if self.has_edges:
                y = y + self.neighbour_sum(self.lin(x, f"fsm.gcn{k}.w1"))
            if k > 0:
                y = y + x
            x = F.leaky_relu(y, self.cfg["leaky_slope"])
        return self.lin(x, "fsm.out") * self.cfg.get("output_scale", 1.0) + self.template


def best_time(model, d, repeats=3):
    with torch.inference_mode():
        model(d)
        best = float("inf")
        for _ in range(repeats):
            t = time.perf_counter()
            model(d)
            best = min(best, time.perf_counter() - t)
    return best


def main():
    folder = sys.argv[1]
    w = load_file(os.path.join(folder, "weights.safetensors"))
    io = load_file(os.path.join(folder, "io.safetensors"))
    with open(os.path.join(folder, "config.json")) as f:
        cfg = json.load(f)
    model = Stage1(w, io, cfg)
    d = io["features"]
    with torch.inference_mode():
        out = model(d)
    diff = (out - io["reference"]).abs().max().item()
    times = {}
    for threads in sorted({1, 2, os.cpu_count() or 2}):
        torch.set_num_threads(threads)
        times[threads] = best_time(model, d)
    best = min(times, key=times.get)
    print(json.dumps({
        "torch_version": torch.__version__,
        "frames": d.shape[0],
        "max_abs_diff": diff,
        "seconds_2_threads": times[2],
        "seconds_best": times[best],
        "best_threads": best,
        "seconds_by_threads": {str(k): v for k, v in times.items()},
    }))


if __name__ == "__main__":
    main()
