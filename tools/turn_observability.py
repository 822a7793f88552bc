#!/usr/bin/env python3
"""How far can the turn direction be read from the views at all?

A reference check outside the product, written by hand (no packaged tool does it): a small CNN
(Debian's python3-torch) is trained on raw frames (current view and goal view stacked) of the
turning steps of generated datasets, |dyaw| > --turn, to predict left or right; one trajectory
in ten (index % 10 == 0) is held out. UniWM's planner sees the same two views (plus the start
view) through 16 image tokens each; a CNN on the pixels bounds what that planner could read
from this much data.

    /usr/bin/python3 tools/turn_observability.py data/bench/corridor data/bench/office ...

With --regress the same CNN regresses every step's move in the robot's frame (dx, dy, dyaw) from
the two views and reports, on held-out trajectories, the Pearson correlation of its dy and dyaw
with the recorded ones: over all steps, and over the first step of each task (the move a rollout
decides on the real start view, which tools/task_breakdown.py reads for a model). With --codes
(and --tokenizer) the regressor reads code ids instead of pixels, as the backbone does: each code
an embedding, the (current, goal) pair of each of the 4 x 4 patches a column of a small
convolution; "free" embeddings are learnt per id, "pixels" adds to each a linear map of the
code's patch pixels shared by all codes (planner/image_pixel_map.h trains the backbone so).
With --context N the regressor also sees the N - 1 recorded views before the current one (the
trajectory's first view where there are fewer): the paper's "context size", which shows the
robot's last moves.
"""
import argparse
import glob
import json
import os
import pickle

import numpy as np
import torch
import torch.nn as nn
from skimage import io


def read_codebook(path):
    """The patch-VQ tokenizer's codebook [K, patch*patch*3] (RGB in 0..1) and its geometry, read
    from the safetensors file (an 8-byte header length, a JSON header, the raw tensors)."""
    with open(path, "rb") as f:
        n = int.from_bytes(f.read(8), "little")
        header = json.loads(f.read(n))
        blob = f.read()
    meta = header.get("__metadata__", {})
    if meta.get("uniwm.tokenizer") != "patch_vq":
        raise SystemExit(f"{path}: not a patch_vq tokenizer (uniwm.tokenizer = {meta.get('uniwm.tokenizer')})")
    t = header["codebook"]
    if t["dtype"] != "F32":
        raise SystemExit(f"{path}: tensor codebook is {t['dtype']}, expected F32")
    begin, end = t["data_offsets"]
    codebook = np.frombuffer(blob[begin:end], dtype=np.float32).reshape(t["shape"])
    return codebook, int(meta["image_size"]), int(meta["patch_size"])


def code_ids(frame, codebook, size, patch):
    """The frame's code ids: area-resized to size (square frames whose side is a multiple of
    size), each patch's nearest code vector."""
    h, w, _ = frame.shape
    if h != w or h % size:
        raise SystemExit(f"frame of {w} x {h}: --tokenizer needs square frames with a side that is a multiple of {size}")
    k = h // size
    small = np.rint(frame.reshape(size, k, size, k, 3).astype(np.float64).mean(axis=(1, 3))) / 255.0
    g = size // patch
    patches = small.reshape(g, patch, g, patch, 3).transpose(0, 2, 1, 3, 4).reshape(g * g, -1).astype(np.float32)
    return ((codebook ** 2).sum(1)[None, :] - 2.0 * patches @ codebook.T).argmin(1)


def reconstruct(frame, codebook, size, patch):
    """The frame as the tokenizer gives it back: every patch replaced by its code's vector."""
    g = size // patch
    rebuilt = codebook[code_ids(frame, codebook, size, patch)].reshape(g, g, patch, patch, 3).transpose(0, 2, 1, 3, 4).reshape(size, size, 3)
    return np.clip(np.rint(rebuilt * 255.0), 0, 255).astype(np.uint8)


def task_steps_of(folder):
    """Benchmark v2 datasets are evaluated as tasks of task_steps steps (the goal is the frame that
    many steps on); v1 trajectories are one task each (the goal is the last frame)."""
    meta = os.path.join(folder, "dataset.json")
    if not os.path.exists(meta):
        return 0
    with open(meta) as f:
        j = json.load(f)
    return int(j.get("task_steps", 0)) if j.get("benchmark") == "v2" else 0


def turning_steps(folders, turn, tokenizer=None):
    views, labels, held_out = [], [], []
    for folder in folders:
        task = task_steps_of(folder)
        for d in sorted(glob.glob(os.path.join(folder, "*", "traj_data.pkl"))):
            d = os.path.dirname(d)
            yaw = np.asarray(pickle.load(open(os.path.join(d, "traj_data.pkl"), "rb"))["yaw"], dtype=float).reshape(-1)
            frames = [io.imread(os.path.join(d, f"{k}.png"))[:, :, :3] for k in range(len(yaw))]
            if tokenizer is not None:
                frames = [reconstruct(f, *tokenizer) for f in frames]
            index = int(d.rsplit("_", 1)[-1])
            for k in range(len(yaw) - 1):
                dyaw = (yaw[k + 1] - yaw[k] + np.pi) % (2 * np.pi) - np.pi
                if abs(dyaw) > turn:
                    goal = min(len(yaw) - 1, (k // task + 1) * task) if task else len(yaw) - 1
                    views.append(np.concatenate([frames[k], frames[goal]], axis=2))
                    labels.append(int(dyaw > 0))
                    held_out.append(index % 10 == 0)
    x = torch.tensor(np.stack(views)).permute(0, 3, 1, 2).float() / 255
    return x, torch.tensor(labels), torch.tensor(held_out)


def all_steps(folders, tokenizer=None, limit=None, ids_of=None, context=1):
    """Every step's (context views ending at the current one, goal) views (their code ids when ids_of, a tokenizer, is given),
    its move in the current pose's frame (dx, dy, dyaw), whether its trajectory is held out and
    whether it is a task's first step."""
    views, moves, held_out, first = [], [], [], []
    for folder in folders:
        task = task_steps_of(folder)
        for d in sorted(glob.glob(os.path.join(folder, "*", "traj_data.pkl")))[:limit]:
            d = os.path.dirname(d)
            data = pickle.load(open(os.path.join(d, "traj_data.pkl"), "rb"))
            yaw = np.asarray(data["yaw"], dtype=float).reshape(-1)
            xy = np.asarray(data["position"], dtype=float).reshape(-1, 2)
            frames = [io.imread(os.path.join(d, f"{k}.png"))[:, :, :3] for k in range(len(yaw))]
            if tokenizer is not None:
                frames = [reconstruct(f, *tokenizer) for f in frames]
            if ids_of is not None:
                frames = [code_ids(f, *ids_of) for f in frames]
            index = int(d.rsplit("_", 1)[-1])
            for k in range(len(yaw) - 1):
                goal = min(len(yaw) - 1, (k // task + 1) * task) if task else len(yaw) - 1
                c, s = np.cos(yaw[k]), np.sin(yaw[k])
                step = xy[k + 1] - xy[k]
                dyaw = (yaw[k + 1] - yaw[k] + np.pi) % (2 * np.pi) - np.pi
                seen = [frames[max(0, j)] for j in range(k - context + 1, k + 1)] + [frames[goal]]
                views.append(np.stack(seen) if ids_of is not None else np.concatenate(seen, axis=2))
                moves.append([c * step[0] + s * step[1], -s * step[0] + c * step[1], dyaw])
                held_out.append(index % 10 == 0)
                first.append(k % task == 0 if task else k == 0)
    x = torch.tensor(np.stack(views)).long() if ids_of is not None else torch.tensor(np.stack(views)).permute(0, 3, 1, 2).float() / 255
    return x, torch.tensor(moves).float(), torch.tensor(held_out), torch.tensor(first)


class CodeReader(nn.Module):
    """A convolution over the grid of (context views, goal) code embeddings."""

    def __init__(self, codebook, grid, pixels, views=2, width=64):
        super().__init__()
        self.grid, self.pixels, self.views = grid, pixels, views
        self.register_buffer("patches", torch.tensor(codebook))
        self.embed = nn.Embedding(len(codebook), width)
        self.map = nn.Linear(codebook.shape[1], width)
        self.body = nn.Sequential(nn.Conv2d(views * width, 128, 3, 1, 1), nn.ReLU(), nn.Conv2d(128, 128, 3, 1, 1), nn.ReLU(), nn.Flatten(),
                                  nn.Linear(128 * grid * grid, 128), nn.ReLU(), nn.Linear(128, 3))

    def forward(self, ids):
        e = self.embed(ids)
        if self.pixels:
            e = e + self.map(self.patches[ids])
        n = ids.shape[0]
        return self.body(e.reshape(n, self.views, self.grid, self.grid, -1).permute(0, 1, 4, 2, 3).reshape(n, -1, self.grid, self.grid))


def cnn(size, outputs, views=2):
    side = size // 8
    return nn.Sequential(nn.Conv2d(3 * views, 32, 5, 2, 2), nn.ReLU(), nn.Conv2d(32, 64, 3, 2, 1), nn.ReLU(), nn.Conv2d(64, 64, 3, 2, 1),
                         nn.ReLU(), nn.Flatten(), nn.Linear(64 * side * side, 128), nn.ReLU(), nn.Linear(128, outputs))


def correlation(a, b):
    return float(np.corrcoef(a.numpy(), b.numpy())[0, 1])


def regress(a, tokenizer):
    x, y, test, first = all_steps(a.data, None if a.codes else tokenizer, a.max_trajectories, tokenizer if a.codes else None,
                              a.context)
    if not a.codes and x.shape[-1] != a.size:
        x = nn.functional.adaptive_avg_pool2d(x, a.size)
    train = ~test
    print(f"steps {len(y)}: train {int(train.sum())}, held out {int(test.sum())} ({int((test & first).sum())} first steps of tasks)")
    xt, yt, xh, yh, fh = x[train], y[train], x[test], y[test], first[test]
    mean, scale = yt.mean(0), yt.std(0)
    net = CodeReader(tokenizer[0], tokenizer[1] // tokenizer[2], a.codes == "pixels", a.context + 1) if a.codes else cnn(a.size, 3, a.context + 1)
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    for epoch in range(a.epochs):
        order = torch.randperm(len(yt))
        for i in range(0, len(order), 64):
            b = order[i:i + 64]
            loss = nn.functional.smooth_l1_loss(net(xt[b]), (yt[b] - mean) / scale)
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            p = net(xh) * scale + mean
        print(f"epoch {epoch + 1}: held-out correlation dy {correlation(p[:, 1], yh[:, 1]):.3f}, dyaw {correlation(p[:, 2], yh[:, 2]):.3f}; "
              f"first steps of tasks dy {correlation(p[fh, 1], yh[fh, 1]):.3f}, dyaw {correlation(p[fh, 2], yh[fh, 2]):.3f}", flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", nargs="+")
    p.add_argument("--turn", type=float, default=0.15, help="radians; steps turning more than this")
    p.add_argument("--size", type=int, default=64, help="input side in pixels (frames are area-averaged down to it)")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tokenizer", help="a patch_vq image_tokenizer.safetensors: read the frames through its codes")
    p.add_argument("--regress", action="store_true", help="regress every step's move instead of classifying the turn's side")
    p.add_argument("--max-trajectories", type=int, help="read at most this many trajectories of each dataset")
    p.add_argument("--codes", choices=["free", "pixels"], help="with --regress and --tokenizer: read code ids, not pixels")
    p.add_argument("--context", type=int, default=1, help="with --regress: views up to the current one (1: the current alone)")
    a = p.parse_args()
    if a.codes and not (a.regress and a.tokenizer):
        p.error("--codes needs --regress and --tokenizer")
    if a.context < 1 or (a.context > 1 and not a.regress):
        p.error("--context takes 1 or more, and more than 1 needs --regress")
    torch.manual_seed(a.seed)
    tokenizer = read_codebook(a.tokenizer) if a.tokenizer else None
    if a.regress:
        regress(a, tokenizer)
        return
    x, y, test = turning_steps(a.data, a.turn, tokenizer)
    if x.shape[-1] != a.size:
        x = nn.functional.adaptive_avg_pool2d(x, a.size)
    train = ~test
    print(f"turning steps {len(y)}: train {int(train.sum())}, held out {int(test.sum())}, left share {float(y.float().mean()):.3f}")
    net = cnn(a.size, 2)
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    xt, yt, xh, yh = x[train], y[train], x[test], y[test]
    for epoch in range(a.epochs):
        order = torch.randperm(len(yt))
        for i in range(0, len(order), 64):
            b = order[i:i + 64]
            loss = nn.functional.cross_entropy(net(xt[b]), yt[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
        if epoch % 5 == 4:
            with torch.no_grad():
                acc_t = (net(xt).argmax(1) == yt).float().mean().item()
                acc_h = (net(xh).argmax(1) == yh).float().mean().item()
            print(f"epoch {epoch + 1}: train accuracy {acc_t:.3f}, held-out accuracy {acc_h:.3f}", flush=True)


if __name__ == "__main__":
    main()
