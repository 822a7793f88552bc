#!/usr/bin/env python3
"""Where the SR of a `uniwm eval` run is won and lost, from its trajectories.jsonl.

For each variant: SR by how much the recorded path turns (the heading change from start to
goal), beside the SR of driving straight ahead for the recorded path's length (a blind policy
that knows the distance); then SR and stop rate of the tasks cut short by a trajectory's end
(fewer steps than the longest task), which a rollout can only win by stopping; last, how well the
first move, the one decided on the real start view in both loops, follows the recorded first
move and the bearing of the goal (Pearson correlations of dy and dyaw); then how much of the
rollout's turning adds up, |sum of its heading changes| / sum of their sizes, beside the recorded
path's (1: every step turns the same way, as a planner that never sees its turns take effect
does), and the share of imagined views that repeat the view before them exactly (a frozen
rollout). The success radius is the mean recorded step length, as in `uniwm eval`.

  tools/task_breakdown.py build/eval-v2/MODEL/in-domain/trajectories.jsonl
"""
import argparse
import collections
import math
import sys

import trajectory_records


def heading_change(gt):
    d = gt[-1][2] - gt[0][2]
    return abs(math.atan2(math.sin(d), math.cos(d)))


def straight_reaches(gt, radius):
    length = sum(math.dist(gt[i][:2], gt[i + 1][:2]) for i in range(len(gt) - 1))
    x = gt[0][0] + length * math.cos(gt[0][2])
    y = gt[0][1] + length * math.sin(gt[0][2])
    return math.dist((x, y), gt[-1][:2]) < radius


def first_move(r):
    """The predicted and the recorded first move in the start pose's frame (dy, dyaw), and the
    goal's bearing from the start; None when the rollout stopped at once."""
    gt, pr = r["ground_truth"], r["predicted"]
    if len(gt) < 2 or len(pr) < 2:
        return None
    x0, y0, yaw0 = gt[0]

    def local(p):
        """(sideways offset, heading change, bearing) of pose p seen from the start pose."""
        dx, dy = p[0] - x0, p[1] - y0
        forward = math.cos(yaw0) * dx + math.sin(yaw0) * dy
        side = -math.sin(yaw0) * dx + math.cos(yaw0) * dy
        return side, math.atan2(math.sin(p[2] - yaw0), math.cos(p[2] - yaw0)), math.atan2(side, forward)

    p_dy, p_dyaw, _ = local(pr[1])
    g_dy, g_dyaw, _ = local(gt[1])
    return p_dy, p_dyaw, g_dy, g_dyaw, local(gt[-1])[2]


def turning_that_adds_up(poses):
    """|sum of the heading changes| / sum of their sizes along a path; None if it never turns."""
    turns = [math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2])) for a, b in zip(poses, poses[1:])]
    size = sum(abs(t) for t in turns)
    return abs(sum(turns)) / size if size > 0 else None


def mean_of(values):
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else float("nan")


def frozen_views(r):
    """(imagined views that equal the one before, imagined views after the first)."""
    views = r.get("imagined") or []
    return sum(a == b for a, b in zip(views, views[1:])), max(len(views) - 1, 0)


def correlation(a, b):
    n = len(a)
    ma, mb = sum(a) / n, sum(b) / n
    va, vb = sum((x - ma) ** 2 for x in a), sum((y - mb) ** 2 for y in b)
    if va == 0 or vb == 0:
        return float("nan")
    return sum((x - ma) * (y - mb) for x, y in zip(a, b)) / math.sqrt(va * vb)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trajectories", help="trajectories.jsonl of a uniwm eval run")
    ap.add_argument("--bucket", type=float, default=0.25, help="width of the heading-change buckets (rad)")
    a = ap.parse_args()
    rows = trajectory_records.load(a.trajectories, ("ground_truth", "success", "stopped", "variant"))
    steps = [math.dist(r["ground_truth"][i][:2], r["ground_truth"][i + 1][:2]) for r in rows for i in range(len(r["ground_truth"]) - 1)]
    radius = sum(steps) / len(steps)
    longest = max(len(r["ground_truth"]) - 1 for r in rows)
    print(f"success radius {radius:.3f} m (mean recorded step); longest task {longest} steps")
    for variant in sorted({r["variant"] for r in rows}):
        rs = [r for r in rows if r["variant"] == variant]
        print(f"\n{variant}: {len(rs)} tasks, SR {sum(r['success'] for r in rs) / len(rs):.3f}, "
              f"straight ahead for the recorded length {sum(straight_reaches(r['ground_truth'], radius) for r in rs) / len(rs):.3f}")
        buckets = collections.defaultdict(list)
        for r in rs:
            buckets[min(int(heading_change(r["ground_truth"]) / a.bucket), 4)].append(r)
        print("| heading change (rad) | tasks | SR | straight ahead |\n|---|---|---|---|")
        for b in sorted(buckets):
            g = buckets[b]
            hi = f"{(b + 1) * a.bucket:.2f}" if b < 4 else "up"
            print(f"| {b * a.bucket:.2f}-{hi} | {len(g)} | {sum(r['success'] for r in g) / len(g):.3f} | "
                  f"{sum(straight_reaches(r['ground_truth'], radius) for r in g) / len(g):.3f} |")
        short = [r for r in rs if len(r["ground_truth"]) - 1 < longest]
        if short:
            print(f"cut short by the trajectory's end: {len(short)} tasks, SR {sum(r['success'] for r in short) / len(short):.3f}, "
                  f"stopped {sum(r['stopped'] for r in short) / len(short):.3f}")
        moves = [m for m in map(first_move, rs) if m is not None]
        if len(moves) > 2:
            col = list(zip(*moves))
            print(f"first move ({len(moves)} tasks), correlation with the recorded one: dy {correlation(col[0], col[2]):.3f}, "
                  f"dyaw {correlation(col[1], col[3]):.3f}; its dyaw with the goal's bearing {correlation(col[1], col[4]):.3f}")
        full = [r for r in rs if len(r["ground_truth"]) - 1 == longest]
        print(f"turning that adds up, full-length tasks: rollout {mean_of(turning_that_adds_up(r['predicted']) for r in full):.3f}, "
              f"recorded {mean_of(turning_that_adds_up(r['ground_truth']) for r in full):.3f}")
        frozen = [frozen_views(r) for r in rs]
        if sum(n for _, n in frozen):
            print(f"imagined views equal to the one before: {sum(f for f, _ in frozen) / sum(n for _, n in frozen):.3f} "
                  f"of {sum(n for _, n in frozen)}")


if __name__ == "__main__":
    main()
