#!/usr/bin/env python3
"""How far each iteration's update moved the policy, per arm of a compare:
the means over the last N iterations (default 10) of the approximate KL of
the update, the share of clipped block ratios and the policy's entropy,
with their mean over the arm's seeds.

    scripts/update_size.py COMPARE_DIR [--last N]

COMPARE_DIR is a `posa compare --out` directory (ARM/seedS/progress.csv).
The per-block surrogate clips each block's ratio on its own, so with K
blocks the joint ratio can move by up to (1 + eps)^K before every block is
clipped; these columns show how much larger the updates of many-block arms
are than ppo's.
"""
import argparse
import csv
import os
import statistics
import sys

COLUMNS = ["approx_kl", "clip_frac", "entropy"]


def run_means(path, last):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        sys.exit(f"update_size: {path} has no rows")
    tail = rows[-last:]
    return {c: statistics.fmean(float(r[c]) for r in tail) for c in COLUMNS}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("compare_dir")
    p.add_argument("--last", type=int, default=10)
    a = p.parse_args()
    if not os.path.isdir(a.compare_dir):
        sys.exit(f"update_size: no directory {a.compare_dir}")
    print("| arm | seeds | " + " | ".join(COLUMNS) + " |")
    print("| --- | ---: |" + " ---: |" * len(COLUMNS))
    for arm in sorted(os.listdir(a.compare_dir)):
        arm_dir = os.path.join(a.compare_dir, arm)
        if not os.path.isdir(arm_dir):
            continue
        runs = [os.path.join(arm_dir, s, "progress.csv") for s in sorted(os.listdir(arm_dir))]
        runs = [r for r in runs if os.path.isfile(r)]
        if not runs:
            continue
        means = [run_means(r, a.last) for r in runs]
        cells = [f"{statistics.fmean(m[c] for m in means):.4g}" for c in COLUMNS]
        print(f"| {arm} | {len(runs)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
