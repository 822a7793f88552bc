#!/usr/bin/env python3
"""Where do closed-loop episodes fail: steering or stopping?

Reads an evaluation's trajectories.jsonl (uniwm eval --out DIR) and, per variant, splits the
episodes by the goal's bearing from the start pose; for each group it counts the episodes whose
executed path came within the success radius of the goal at some step, how many of those
stopped there (a success), how many stopped one step after their closest approach (too late) or
never stopped, and the median heading error at the closest approach (a view a few degrees off
the goal's heading differs from the goal view as much as one a step away:
`uniwm diagnose tokens`). Written by hand: it only reads the project's own output format.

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
            distance = np.linalg.norm(executed[:, :2] - gt[-1, :2], axis=1)
            i = int(distance.argmin())
            heading_error = abs((executed[i, 2] - gt[-1, 2] + np.pi) % (2 * np.pi) - np.pi)
            late = bool(r["stopped"]) and i == len(executed) - 2
            groups["straight ahead" if abs(bearing) < a.straight else "off to a side"].append(
                (distance[i] <= a.radius, bool(r["success"]), late, not r["stopped"], heading_error))
        for name, g in groups.items():
            near = [e for e in g if e[0]]
            line = f"{variant}: goal {name}: {len(g)} episodes, {len(near)} came within {a.radius} m, {sum(e[1] for e in g)} succeeded"
            if near:
                line += (f"; of those within: {sum(e[2] for e in near)} stopped one step late, {sum(e[3] for e in near)} never stopped,"
                         f" median heading error at the closest approach {np.median([e[4] for e in near]):.3f} rad")
            print(line)


if __name__ == "__main__":
    main()
