#!/usr/bin/env python3
"""Where do closed-loop episodes fail: steering or stopping?

Reads an evaluation's trajectories.jsonl (uniwm eval --out DIR) and, per variant, splits the
episodes by the goal's bearing from the start pose; for each group it counts the episodes whose
executed path came within the success radius of the goal at some step, and how many of those
stopped there (a success). Written by hand: it only reads the project's own output format.

    /usr/bin/python3 tools/approach_analysis.py EVAL_DIR/trajectories.jsonl [--radius 0.5]
"""
import argparse
import json

import numpy as np


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("trajectories")
    p.add_argument("--radius", type=float, default=0.5, help="success radius, metres")
    p.add_argument("--straight", type=float, default=0.2, help="radians; goal bearing below this counts as straight ahead")
    a = p.parse_args()
    rows = [json.loads(line) for line in open(a.trajectories)]
    for variant in sorted({r["variant"] for r in rows}):
        groups = {"straight ahead": [], "off to a side": []}
        for r in (r for r in rows if r["variant"] == variant):
            gt, executed = np.array(r["ground_truth"]), np.array(r["predicted"])
            to_goal = gt[-1, :2] - gt[0, :2]
            bearing = (np.arctan2(to_goal[1], to_goal[0]) - gt[0, 2] + np.pi) % (2 * np.pi) - np.pi
            closest = np.linalg.norm(executed[:, :2] - gt[-1, :2], axis=1).min()
            groups["straight ahead" if abs(bearing) < a.straight else "off to a side"].append((closest <= a.radius, bool(r["success"])))
        for name, g in groups.items():
            passed = sum(c for c, _ in g)
            print(f"{variant}: goal {name}: {len(g)} episodes, {passed} came within {a.radius} m, {sum(s for _, s in g)} succeeded")


if __name__ == "__main__":
    main()
