#!/usr/bin/env python3
"""How a run's learned partition evolves against the task's true partition:
the adjusted Rand index (Hubert & Arabie 1985) of every iteration's
`partition` column in progress.csv, with the number of blocks.

    scripts/partition_ari.py RUN_DIR [--every N] [--posa PATH]

The true partition comes from `posa envs --json --env ID` for the run's
task, so any member of a family works (PointMass-n500, Quadratic-m30-k5).
"""
import argparse
import collections
import csv
import json
import math
import subprocess
import sys


def labels(text, m):
    lab = [None] * m
    for k, block in enumerate(text.split("|")):
        for d in block.split(","):
            lab[int(d)] = k
    return lab


def ari(a, b):
    n = len(a)
    pairs = collections.Counter(zip(a, b))
    sa = sum(math.comb(v, 2) for v in collections.Counter(a).values())
    sb = sum(math.comb(v, 2) for v in collections.Counter(b).values())
    s = sum(math.comb(v, 2) for v in pairs.values())
    expected = sa * sb / math.comb(n, 2)
    top = (sa + sb) / 2
    return 1.0 if top == expected else (s - expected) / (top - expected)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--posa", default="build/bin/posa")
    opt = ap.parse_args()
    with open(f"{opt.run}/config.json") as f:
        env = json.load(f)["env"]
    # Any member of a family (PointMass-n500, Quadratic-m30-k5), with options.
    task = json.loads(subprocess.check_output([opt.posa, "envs", "--json", "--env", env]))
    if not task.get("true_partition"):
        sys.exit(f"{env}: no known true partition")
    m = task["act_dim"]
    truth = [None] * m
    for k, block in enumerate(task["true_partition"]):
        for d in block:
            truth[d] = k
    with open(f"{opt.run}/progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    print("iteration total_steps K ARI")
    for i, r in enumerate(rows):
        if i % opt.every == 0 or i == len(rows) - 1:
            a = ari(truth, labels(r["partition"], m))
            print(f"{r['iteration']} {r['total_steps']} {r['subspaces']} {a:.3f}")


if __name__ == "__main__":
    main()
