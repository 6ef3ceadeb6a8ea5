#!/usr/bin/env python3
"""A markdown table of `posa variance --decompose --json` outputs, one row
per file: the task, the policy's steps, ppo's per-sample total trace and
its split into state, action and trajectory shares, the share of it an
oracle state baseline (an exact value network) removes, the share the
oracle per-block baseline of each partition removes beyond it, each
preset's share of its partition's ceiling, and each other
preset's total (and action term) as a ratio to ppo's, with the 95%
bootstrap intervals the command reports.

    scripts/variance_table.py FILE.json [FILE.json ...]
    scripts/variance_table.py --ceiling FILE.json [FILE.json ...]

With --ceiling, one row per file of the ceilings alone: ppo's total, the
share an exact value network removes, the share each oracle per-block
baseline removes beyond it, what each preset's fitted critic removes and
the share of its partition's ceiling that is, and the seconds taken.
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


def ceiling_table(paths):
    reports = []
    for path in paths:
        with open(path) as f:
            reports.append(json.load(f))
    oracles, presets = [], []
    for r in reports:
        for o in r.get("oracle_blocks", []):
            if o["name"] not in oracles:
                oracles.append(o["name"])
        for e in r["estimators"]:
            if e["name"] != "ppo" and e["name"] not in presets:
                presets.append(e["name"])
    head = ["task", "steps", "ppo total", "exact V removes %"]
    head += [f"oracle {n} removes beyond V %" for n in oracles]
    for n in presets:
        head += [f"{n} removes %", f"{n}: % of its ceiling"]
    head += ["seconds (oracle steps %)"]
    print("| " + " | ".join(head) + " |")
    print("|" + " --- |" * len(head))
    for r in reports:
        by_name = {e["name"]: e for e in r["estimators"]}
        ppo = by_name["ppo"]
        by_oracle = {o["name"]: o for o in r.get("oracle_blocks", [])}
        cells = [r["env"], f"{r['total_steps']:,}",
                 interval(ppo["total"], 3 if ppo["total"]["value"] < 10 else 1),
                 interval(ppo["oracle_v"]["removed_share"], 0, True)]
        for n in oracles:
            cells.append(interval(by_oracle[n]["beyond_v_share"], 0, True) if n in by_oracle
                         else "-")
        for n in presets:
            e = by_name.get(n)
            if e is None:
                cells += ["-", "-"]
                continue
            ratio = e["total_ratio_to_ppo"]
            removed = {k: 1.0 - ratio[k] for k in ("value", "hi", "lo")}
            removed = {"value": removed["value"], "lo": removed["hi"], "hi": removed["lo"]}
            cells += [interval(removed, 0, True), interval(e.get("ceiling_reached"), 0, True)]
        share = 100.0 * r.get("oracle_env_steps", 0) / max(1, r["env_steps"])
        cells.append(f"{r['seconds']:.0f} ({share:.0f}%)")
        print("| " + " | ".join(cells) + " |")


def main():
    if len(sys.argv) >= 2 and sys.argv[1] == "--ceiling":
        ceiling_table(sys.argv[2:])
        return
    if len(sys.argv) < 2:
        sys.exit("usage: variance_table.py [--ceiling] FILE.json [FILE.json ...]")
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
    oracles = []
    for report, _ in rows:
        for o in report.get("oracle_blocks", []):
            if o["name"] not in oracles:
                oracles.append(o["name"])
    head = ["task", "steps", "S x A x T", "ppo total", "state %", "action %", "trajectory %",
            "exact V removes %"]
    head += [f"oracle {n} beyond V %" for n in oracles]
    head += [f"{n} reaches % of its ceiling" for n in others]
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
            interval(ppo.get("oracle_v", {}).get("removed_share"), 0, True),
        ]
        by_oracle = {o["name"]: o for o in report.get("oracle_blocks", [])}
        for n in oracles:
            cells.append(interval(by_oracle[n]["beyond_v_share"], 0, True) if n in by_oracle
                         else "-")
        for n in others:
            reached = by_name.get(n, {}).get("ceiling_reached")
            cells.append(interval(reached, 0, True) if reached else "-")
        for key in ("total_ratio_to_ppo", "action_ratio_to_ppo"):
            for n in others:
                cells.append(interval(by_name[n][key], 3) if n in by_name else "-")
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
