"""Reading the trajectories.jsonl of a `uniwm eval` run, shared by the analysis tools here.

A line that is not a record with the fields a tool needs stops it with the file and line.
"""
import json
import sys


def load(path, fields):
    rows = []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            try:
                r = json.loads(line)
                for field in fields:
                    _ = r[field]
            except (ValueError, KeyError, TypeError) as e:
                sys.exit(f"{path}:{n}: not a trajectory record ({e})")
            rows.append(r)
    if not rows:
        sys.exit(f"{path}: no trajectory records")
    return rows
