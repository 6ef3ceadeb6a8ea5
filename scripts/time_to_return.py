#!/usr/bin/env python3
"""Time to a return: for each run directory (trained with --eval-every), the
first evaluation whose mean deterministic return reaches the threshold, in
environment steps and in training wall time (progress.csv's wall_s at that
iteration: evaluations excluded), and the return of the last evaluation.
Runs given together are also summarised by their mean and a 95% Student t
interval (runs that never reach the threshold are counted apart).

    scripts/time_to_return.py --return 2000 RUN_DIR [RUN_DIR ...]
"""
import argparse
import csv
import math
import os
import statistics

# Two-sided 95% Student t quantiles for 1 to 10 degrees of freedom.
T95 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228]


def read_csv(path):
    if not os.path.exists(path):
        raise SystemExit(f"time_to_return.py: {path} does not exist (train with --eval-every)")
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def time_to_return(run_dir, threshold):
    """(steps, wall seconds) of the first evaluation reaching `threshold`
    (None, None if none did) and the last evaluation's return."""
    evals = read_csv(os.path.join(run_dir, "eval.csv"))
    if not evals:
        raise SystemExit(f"time_to_return.py: {run_dir}/eval.csv has no evaluations")
    wall = {r["iteration"]: float(r["wall_s"]) for r in read_csv(os.path.join(run_dir, "progress.csv"))}
    last = float(evals[-1]["eval_return_mean"])
    for r in evals:
        if float(r["eval_return_mean"]) >= threshold:
            if r["iteration"] not in wall:
                raise SystemExit(f"time_to_return.py: {run_dir}: iteration {r['iteration']} "
                                 "is in eval.csv but not in progress.csv")
            return int(r["total_steps"]), wall[r["iteration"]], last
    return None, None, last


def mean_interval(xs):
    m = statistics.fmean(xs)
    if len(xs) < 2:
        return m, math.nan, math.nan
    half = T95[min(len(xs) - 1, len(T95)) - 1] * statistics.stdev(xs) / math.sqrt(len(xs))
    return m, m - half, m + half


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--return", dest="threshold", type=float, required=True)
    p.add_argument("runs", nargs="+")
    a = p.parse_args()
    print("run | steps to return | wall s to return | last evaluation")
    steps, walls, lasts = [], [], []
    for run in a.runs:
        s, w, last = time_to_return(run, a.threshold)
        lasts.append(last)
        if s is None:
            print(f"{run} | not reached | not reached | {last:.1f}")
        else:
            steps.append(s)
            walls.append(w)
            print(f"{run} | {s} | {w:.1f} | {last:.1f}")
    if len(a.runs) > 1:
        fmt = lambda t, d: f"{t[0]:.{d}f} [{t[1]:.{d}f}, {t[2]:.{d}f}]"
        print(f"last evaluation, mean of {len(lasts)}: {fmt(mean_interval(lasts), 0)}")
        if steps:
            print(f"reached {a.threshold:g} in {len(steps)} of {len(a.runs)}; over those: steps "
                  f"{fmt(mean_interval(steps), 0)}, wall s {fmt(mean_interval(walls), 1)}")
        else:
            print(f"reached {a.threshold:g} in 0 of {len(a.runs)}")


if __name__ == "__main__":
    main()
