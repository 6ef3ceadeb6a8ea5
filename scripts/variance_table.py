#!/usr/bin/env python3
"""A markdown table of `posa variance --decompose --json` outputs, one row
per file: the task, the policy's steps, ppo's per-sample total trace and
its split into state, action and trajectory shares, and each other
preset's total (and action term) as a ratio to ppo's, with the 95%
bootstrap intervals the command reports.

    scripts/variance_table.py FILE.json [FILE.json ...]
"""
import json
import sys


def interval(x, digits=2, percent=False):
    if x is None or x.get("value") is None:
        return "-"
    scale = 100.0 if percent else 1.0
    fmt = "{:.%df}" % digits
    v, lo, hi = (fmt.format(scale * x[k]) for k in ("value", "lo", "hi"))
    return f"{v} [{lo}, {hi}]"


def main():
    if len(sys.argv) < 2:
        sys.exit("usage: variance_table.py FILE.json [FILE.json ...]")
    rows = []
    others = []
    for path in sys.argv[1:]:
        with open(path) as f:
            report = json.load(f)
        by_name = {e["name"]: e for e in report["estimators"]}
        if "ppo" not in by_name:
            sys.exit(f"{path}: no ppo estimator to compare with")
        for name in by_name:
            if name != "ppo" and name not in others:
                others.append(name)
        rows.append((report, by_name))
    head = ["task", "steps", "S x A x T", "ppo total", "state %", "action %", "trajectory %"]
    head += [f"{n} total / ppo" for n in others]
    head += [f"{n} action / ppo" for n in others]
    print("| " + " | ".join(head) + " |")
    print("|" + " --- |" * len(head))
    for report, by_name in rows:
        ppo = by_name["ppo"]
        cells = [
            report["env"],
            f"{report['total_steps']:,}",
            f"{report['states']} x {report['actions']} x {report['continuations']}",
            interval(ppo["total"], 3 if ppo["total"]["value"] < 10 else 1),
            interval(ppo["state_share"], 0, True),
            interval(ppo["action_share"], 0, True),
            interval(ppo["trajectory_share"], 0, True),
        ]
        for key in ("total_ratio_to_ppo", "action_ratio_to_ppo"):
            for n in others:
                cells.append(interval(by_name[n][key], 3) if n in by_name else "-")
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
