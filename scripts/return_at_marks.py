#!/usr/bin/env python3
"""The return of posa runs at marks of their steps: for each mark, the mean
of episode_return_mean over the 10 iterations up to the first iteration
whose total_steps reaches it (fewer at the start of a run), beside the
median approx KL over the whole run and, for runs with a critic, the mean
number of epochs its fit kept. One Markdown table row per run, in the
format of docs/RESULTS.md's tables "The mean return over the 10 iterations
up to each mark".

    scripts/return_at_marks.py [--marks 100k,300k,500k,700k,900k,1M] [--window 10] RUN [RUN ...]

RUN is a run directory (its progress.csv is read) or a progress.csv file of
the same columns (the trimmed files under docs/results/).
"""
import argparse
import csv
import os
import statistics


def parse_mark(text):
    scale = {"k": 1_000, "M": 1_000_000}.get(text[-1:], 1)
    number = text[:-1] if scale > 1 else text
    try:
        value = int(float(number) * scale)
    except ValueError:
        raise SystemExit(f"return_at_marks.py: '{text}' is not a step count (e.g. 300k, 1M)")
    if value <= 0:
        raise SystemExit(f"return_at_marks.py: mark '{text}' must be positive")
    return value


def read_rows(path):
    csv_path = os.path.join(path, "progress.csv") if os.path.isdir(path) else path
    if not os.path.exists(csv_path):
        raise SystemExit(f"return_at_marks.py: {csv_path} does not exist")
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"return_at_marks.py: {csv_path} has no rows")
    for column in ("total_steps", "episode_return_mean", "approx_kl"):
        if column not in rows[0]:
            raise SystemExit(f"return_at_marks.py: {csv_path} has no column '{column}'")
    return rows


def window_mean(rows, end, window):
    """Mean episode return of rows[end - window + 1 .. end], skipping empty cells."""
    values = [float(r["episode_return_mean"]) for r in rows[max(0, end - window + 1):end + 1]
              if r["episode_return_mean"] != ""]
    return statistics.fmean(values) if values else float("nan")


def returns_at_marks(rows, marks, window):
    """Each mark's windowed return, or None when the run never reached it."""
    steps = [int(r["total_steps"]) for r in rows]
    out = []
    for mark in marks:
        end = next((i for i, s in enumerate(steps) if s >= mark), None)
        out.append(None if end is None else window_mean(rows, end, window))
    return out


def critic_epochs(rows):
    cells = [r.get("critic_epochs", "") for r in rows]
    kept = [float(c) for c in cells if c != ""]
    return statistics.fmean(kept) if kept else None


def table_row(name, rows, marks, window):
    cells = [name]
    for value in returns_at_marks(rows, marks, window):
        cells.append("" if value is None else f"{value:.2f}")
    kls = [float(r["approx_kl"]) for r in rows if r["approx_kl"] != ""]
    cells.append(f"{statistics.median(kls):.3g}" if kls else "")
    epochs = critic_epochs(rows)
    cells.append("" if epochs is None else f"{epochs:.2f}")
    return "| " + " | ".join(cells) + " |"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--marks", default="100k,300k,500k,700k,900k,1M")
    parser.add_argument("--window", type=int, default=10)
    parser.add_argument("runs", nargs="+")
    args = parser.parse_args()
    if args.window < 1:
        raise SystemExit("return_at_marks.py: --window must be at least 1")
    marks = [parse_mark(m) for m in args.marks.split(",")]
    print("| run | " + " | ".join(args.marks.split(",")) +
          " | median approx KL | critic's epochs kept |")
    print("| --- |" + " ---: |" * (len(marks) + 2))
    for run in args.runs:
        print(table_row(run, read_rows(run), marks, args.window))


if __name__ == "__main__":
    main()
