#!/usr/bin/env python3
"""Does an open-loop rollout stop early because its imagination copied the goal's view?

For the open-loop episodes of a `uniwm eval` run that had the full task length (no trajectory end
before it), split into those that stopped and a sample of those that did not, this prints how
many of the last imagined view's image codes equal the codes of:
- the goal's real view (the prompt holds it: a copy scores near 1);
- the real view at that step (what the imagination should have been).
The real views are tokenized with `uniwm tokenizer encode` and the tokenizer given.

  tools/imagined_goal_copy.py --uniwm build/cli/uniwm --tokenizer models/default/image_tokenizer.safetensors \\
      --data-root data/v2 build/eval-v2/MODEL/in-domain/trajectories.jsonl
"""
import argparse
import random
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import trajectory_records


def encode(uniwm, tokenizer, image):
    run = subprocess.run([uniwm, "tokenizer", "encode", "--tokenizer", tokenizer, image], capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"{image}: {run.stderr.strip()}")
    return [int(code) for code in run.stdout.strip().split(",")]


def same_fraction(a, b):
    if len(a) != len(b) or not a:
        sys.exit(f"views of {len(a)} and {len(b)} codes cannot be compared")
    return sum(x == y for x, y in zip(a, b)) / len(a)


def full_length_open_loop(path):
    rows = trajectory_records.load(path, ("variant", "dataset", "trajectory", "first_frame", "ground_truth", "stopped", "imagined"))
    longest = max(len(r["ground_truth"]) for r in rows)
    return [r for r in rows if "closed-loop" not in r["variant"] and len(r["ground_truth"]) == longest]


def measure(args, episode):
    imagined = [view for view in episode["imagined"] if view]
    if not imagined:
        return None
    frame = lambda i: f"{args.data_root}/{episode['dataset']}/{episode['trajectory']}/{episode['first_frame'] + i}.png"
    goal = encode(args.uniwm, args.tokenizer, frame(len(episode["ground_truth"]) - 1))
    real = encode(args.uniwm, args.tokenizer, frame(len(imagined)))
    return same_fraction(imagined[-1], goal), same_fraction(imagined[-1], real), len(imagined)


def report(args, label, episodes):
    with ThreadPoolExecutor(args.jobs) as pool:
        results = [r for r in pool.map(lambda e: measure(args, e), episodes) if r]
    if not results:
        print(f"{label}: none")
        return
    mean = lambda k: sum(r[k] for r in results) / len(results)
    print(f"{label}: {len(results)} episodes, last imagined view = goal's codes {mean(0):.3f}, "
          f"= the real view's {mean(1):.3f}, imagined views {mean(2):.1f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trajectories")
    parser.add_argument("--uniwm", required=True)
    parser.add_argument("--tokenizer", required=True)
    parser.add_argument("--data-root", required=True, help="the folder that holds each dataset by its name")
    parser.add_argument("--sample", type=int, default=40, help="episodes that did not stop, drawn with seed 0")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    episodes = full_length_open_loop(args.trajectories)
    stopped = [e for e in episodes if e["stopped"]]
    moving = [e for e in episodes if not e["stopped"]]
    sample = random.Random(0).sample(moving, min(args.sample, len(moving)))
    print(f"{len(episodes)} full-length open-loop episodes")
    report(args, "stopped early", stopped)
    report(args, f"did not stop (sample of {len(sample)})", sample)


if __name__ == "__main__":
    main()
