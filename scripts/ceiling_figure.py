#!/usr/bin/env python3
"""The ceiling figure of docs/RESULTS.md ("The ceiling"): one stacked bar
per `posa variance --decompose --json` file, splitting ppo's per-sample
gradient variance into what an exact value network removes (the oracle
state baseline), what action dependence removes beyond it (the oracle
per-block baseline of the finest partition measured, K = m where it is),
and what no baseline removes; a point marks the share asdg's fitted
baselines remove. A share estimated below 0 is drawn as 0. Drawn by
gnuplot, as PNG and SVG.

    scripts/ceiling_figure.py OUT_STEM FILE.json [FILE.json ...]
"""
import json
import os
import subprocess
import sys
import tempfile


def finest(report):
    """The oracle per-block baseline with the most blocks."""
    oracles = report.get("oracle_blocks") or []
    return max(oracles, key=lambda o: o["blocks"]) if oracles else None


def shares(report):
    by_name = {e["name"]: e for e in report["estimators"]}
    ppo = by_name["ppo"]
    value = ppo["oracle_v"]["removed_share"]["value"]
    oracle = finest(report)
    beyond = oracle["beyond_v_share"]["value"] if oracle else 0.0
    asdg = by_name.get("asdg")
    removed = 1.0 - asdg["total_ratio_to_ppo"]["value"] if asdg else float("nan")
    steps = report["total_steps"]
    env = report["env"].replace("-v4", "").replace(":independent=true", " ind.")
    label = f"{env} {steps / 1e6:.0f}M" if steps >= 999_000 else f"{env} {steps / 1000:.0f}k"
    # The estimates are unbiased, so a share near 0 can come out below it:
    # drawn as 0 (the table gives the values).
    value, beyond = max(value, 0.0), max(beyond, 0.0)
    left = max(1.0 - value - beyond, 0.0)
    return label, value, beyond, left, removed


def main():
    if len(sys.argv) < 3:
        sys.exit("usage: ceiling_figure.py OUT_STEM FILE.json [FILE.json ...]")
    stem = sys.argv[1]
    rows = []
    for path in sys.argv[2:]:
        with open(path) as f:
            rows.append(shares(json.load(f)))
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "ceiling.dat")
        with open(data, "w") as f:
            for label, value, beyond, left, removed in rows:
                f.write(f'"{label}" {100 * value:.3f} {100 * beyond:.3f} {100 * left:.3f} '
                        f"{100 * removed:.3f}\n")
        for terminal, ext in (("pngcairo size 1000,560 font ',11'", "png"),
                              ("svg size 1000,560 font 'sans,11'", "svg")):
            script = f"""
set terminal {terminal}
set output '{stem}.{ext}'
set style data histograms
set style histogram rowstacked
set style fill solid 0.85 border -1
set boxwidth 0.7
set yrange [0:100]
set ylabel "share of ppo's gradient variance (%)"
set xtics rotate by -35 nomirror
set rmargin 8
set key below maxrows 2
set grid ytics
plot '{data}' using 2:xtic(1) title 'removed by an exact value network' lc rgb '#4c78a8', \\
     '' using 3 title 'removed beyond it by the oracle per-block baseline' lc rgb '#f58518', \\
     '' using 4 title 'left by every baseline' lc rgb '#bab0ac', \\
     '' using 0:5 with points pt 7 ps 1.4 lc rgb '#e45756' title "removed by asdg's fitted critic"
"""
            try:
                subprocess.run(["gnuplot"], input=script, text=True, check=True)
            except FileNotFoundError:
                sys.exit("ceiling_figure.py: gnuplot is not installed (Debian: gnuplot-nox)")


if __name__ == "__main__":
    main()
