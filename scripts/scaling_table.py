#!/usr/bin/env python3
"""How each asdg phase grows with the action dimension m and the blocks K.

Reads the JSON of posa_bench's BM_Scale* benchmarks (bench/bench_scaling.cpp)
and prints, as Markdown:
  - the time per iteration of 2048 steps of every phase against m (K = m / 5),
    each benchmark's time per call times its calls per iteration;
  - the exponent a of time ~ m^a fitted by least squares on log-log axes over
    m = 100 to 1000, beside the growth the phase should have;
  - the same phases against K at m = 400.
With --svg FILE it also draws the m table as a log-log plot.

  build/bin/posa_bench --benchmark_filter=BM_Scale --benchmark_min_time=0.2 \\
      --benchmark_out=scaling.json --benchmark_out_format=json
  python3 scripts/scaling_table.py scaling.json --svg docs/media/scaling.svg
"""

import argparse
import json
import math
import re
import sys

# name: (label, calls per iteration, the growth it should have, why)
PHASES = {
    "BM_ScaleInference": ("inference (sample, log-probs)", 128, "m",
                          "mean network O(m h); block factor O(sum |B_k|^2)"),
    "BM_ScaleLogProb": ("per-block log-probs (update)", 320, "m",
                        "O(m h + sum |B_k|^2)"),
    "BM_ScalePolicyGradient": ("policy gradient (update)", 320, "m",
                               "log-probs, surrogate, backward: O(m h + sum |B_k|^2)"),
    "BM_ScaleValueGradient": ("value gradient (update)", 320, "m", "O(m h)"),
    "BM_ScaleBaselines": ("Rao-Blackwell baselines", 1, "m",
                          "K blocks, each O(|B_k| (h + n_fm) + h^2) per sample"),
    "BM_ScaleCriticStep": ("critic fit", 160, "m", "O(m (h + n_fm)) per sample"),
    "BM_ScaleHessianStatistic": ("Hessian statistic", 1, "m^2",
                                 "the m x m mean of V(s) V(s)^T"),
    "BM_ScalePartition": ("partition (smooth, split, auto K)", 1, "m^2",
                          "a sparse graph of the statistic, near-linear split"),
}


def read(path):
    with open(path) as f:
        data = json.load(f)
    times = {}  # (phase, m, K) -> ms per call
    for b in data["benchmarks"]:
        if b.get("run_type", "iteration") != "iteration":
            continue
        match = re.fullmatch(r"(BM_\w+)/m:(\d+)/K:(\d+)", b["name"])
        if not match or match.group(1) not in PHASES:
            continue
        unit = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[b["time_unit"]]
        key = (match.group(1), int(match.group(2)), int(match.group(3)))
        times[key] = b["real_time"] * unit
    return times


def per_iteration(times, phase, m, k):
    t = times.get((phase, m, k))
    return None if t is None else t * PHASES[phase][1]


def fit_exponent(points):
    """Least-squares slope of log t on log m."""
    if len(points) < 2:
        return None
    xs = [math.log(m) for m, _ in points]
    ys = [math.log(t) for _, t in points]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx


def fmt(ms):
    if ms is None:
        return "-"
    if ms >= 100:
        return f"{ms:,.0f}"
    if ms >= 10:
        return f"{ms:.1f}"
    return f"{ms:.2f}"


def m_table(times):
    ms = sorted({m for (p, m, k) in times if k == max(1, m // 5)})
    rows = []
    head = "| phase | calls per iteration | " + " | ".join(f"m = {m}" for m in ms)
    head += " | fitted exponent, m = 100 to 1000 | should grow as |"
    rows.append(head)
    rows.append("| --- | ---: | " + " | ".join("---:" for _ in ms) + " | ---: | --- |")
    series = {}
    for phase, (label, calls, should, why) in PHASES.items():
        values = [per_iteration(times, phase, m, max(1, m // 5)) for m in ms]
        pts = [(m, v) for m, v in zip(ms, values) if v is not None and 100 <= m <= 1000]
        a = fit_exponent(pts)
        series[label] = [(m, v) for m, v in zip(ms, values) if v is not None]
        rows.append(f"| {label} | {calls} | " + " | ".join(fmt(v) for v in values) +
                    f" | {'-' if a is None else f'{a:.2f}'} | {should} ({why}) |")
    total = []
    for m in ms:
        vs = [per_iteration(times, p, m, max(1, m // 5)) for p in PHASES]
        total.append(None if any(v is None for v in vs) else sum(vs))
    pts = [(m, v) for m, v in zip(ms, total) if v is not None and 100 <= m <= 1000]
    a = fit_exponent(pts)
    rows.append("| **all phases** | | " + " | ".join(fmt(v) for v in total) +
                f" | {'-' if a is None else f'{a:.2f}'} | |")
    return rows, series


def k_table(times, m=400):
    ks = sorted({k for (p, mm, k) in times if mm == m})
    rows = ["| phase (m = 400) | " + " | ".join(f"K = {k}" for k in ks) + " |",
            "| --- | " + " | ".join("---:" for _ in ks) + " |"]
    for phase, (label, *_rest) in PHASES.items():
        values = [per_iteration(times, phase, m, k) for k in ks]
        if any(v is None for v in values):
            continue  # a phase that does not read the partition
        rows.append(f"| {label} | " + " | ".join(fmt(v) for v in values) + " |")
    return rows


def svg(series, path):
    """A log-log plot of ms per iteration against m, one line per phase."""
    w, h, left, right, top, bottom = 720, 460, 70, 250, 20, 50
    all_pts = [p for pts in series.values() for p in pts]
    mlo, mhi = min(m for m, _ in all_pts), max(m for m, _ in all_pts)
    tlo = 10 ** math.floor(math.log10(min(t for _, t in all_pts)))
    thi = 10 ** math.ceil(math.log10(max(t for _, t in all_pts)))

    def x(m):
        return left + (w - left - right) * math.log(m / mlo) / math.log(mhi / mlo)

    def y(t):
        return top + (h - top - bottom) * (1 - math.log(t / tlo) / math.log(thi / tlo))

    colours = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
               "#7f7f7f"]
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
           f'font-family="sans-serif" font-size="11">',
           f'<rect width="{w}" height="{h}" fill="white"/>']
    decade = tlo
    while decade <= thi * 1.0001:
        out.append(f'<line x1="{left}" x2="{w - right}" y1="{y(decade):.1f}" '
                   f'y2="{y(decade):.1f}" stroke="#ddd"/>')
        out.append(f'<text x="{left - 6}" y="{y(decade) + 4:.1f}" text-anchor="end">'
                   f'{decade:g}</text>')
        decade *= 10
    for m in sorted({m for m, _ in all_pts}):
        out.append(f'<line x1="{x(m):.1f}" x2="{x(m):.1f}" y1="{top}" y2="{h - bottom}" '
                   f'stroke="#eee"/>')
        out.append(f'<text x="{x(m):.1f}" y="{h - bottom + 16}" text-anchor="middle">{m}</text>')
    out.append(f'<text x="{(left + w - right) / 2}" y="{h - 12}" text-anchor="middle">'
               'action dimension m (K = m / 5)</text>')
    out.append(f'<text x="16" y="{(top + h - bottom) / 2}" text-anchor="middle" '
               f'transform="rotate(-90 16 {(top + h - bottom) / 2})">ms per iteration of 2048 '
               'steps</text>')
    for i, (label, pts) in enumerate(series.items()):
        c = colours[i % len(colours)]
        path_d = " ".join(f"{'M' if j == 0 else 'L'}{x(m):.1f},{y(t):.1f}"
                          for j, (m, t) in enumerate(pts))
        out.append(f'<path d="{path_d}" fill="none" stroke="{c}" stroke-width="2"/>')
        for m, t in pts:
            out.append(f'<circle cx="{x(m):.1f}" cy="{y(t):.1f}" r="2.5" fill="{c}"/>')
        ly = top + 14 + 18 * i
        out.append(f'<line x1="{w - right + 12}" x2="{w - right + 32}" y1="{ly - 4}" '
                   f'y2="{ly - 4}" stroke="{c}" stroke-width="2"/>')
        out.append(f'<text x="{w - right + 38}" y="{ly}">{label}</text>')
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("json", help="posa_bench --benchmark_out file of the BM_Scale benchmarks")
    ap.add_argument("--svg", help="also write a log-log plot here")
    args = ap.parse_args()
    times = read(args.json)
    if not times:
        sys.exit(f"{args.json}: no BM_Scale benchmarks in it")
    rows, series = m_table(times)
    print("\n".join(rows))
    print()
    print("\n".join(k_table(times)))
    if args.svg:
        svg(series, args.svg)


if __name__ == "__main__":
    main()
