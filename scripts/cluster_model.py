#!/usr/bin/env python3
"""The modelled efficiency of data-parallel ppo on a cluster of M machines.

Per iteration every rank makes R sequential all-reduces of S bytes (one per
minibatch: the policy and value gradients in one message; R = epochs x
minibatches, 320 with posa's defaults). Each Adam step needs the previous
one, so they cannot overlap each other, and the iteration costs

    compute + R c(M),  compute = steps per machine / steps per second,

with c(M) the time of one all-reduce of S bytes among M machines, alpha the
latency of one message and beta the bandwidth (Thakur, Rabenseifner & Gropp,
"Optimization of Collective Communication Operations in MPICH", 2005):

    ring                 2 (M - 1) (alpha + S / (M beta))
    recursive doubling   ceil(log2 M) (alpha + S / beta)
    Rabenseifner         2 ceil(log2 M) alpha + 2 (M - 1) / M  S / beta

(reduce-scatter by recursive halving, then all-gather by recursive
doubling). An MPI library picks among them by message size and M; the
model reports each and the fastest. Efficiency is compute / (compute +
communication).

    scripts/cluster_model.py [--alpha-us 30] [--beta-gbs 1.1] [--bytes 40500]
        [--reductions 320] [--rate 18800] [--target 0.6]
"""
import argparse
import math


def ring(m, s, alpha, beta):
    return 2 * (m - 1) * (alpha + s / (m * beta))


def recursive_doubling(m, s, alpha, beta):
    return math.ceil(math.log2(m)) * (alpha + s / beta)


def rabenseifner(m, s, alpha, beta):
    return 2 * math.ceil(math.log2(m)) * alpha + 2 * (m - 1) / m * s / beta


ALGORITHMS = {"ring": ring, "recursive doubling": recursive_doubling, "Rabenseifner": rabenseifner}


def efficiency(compute_s, reductions, c_s):
    return compute_s / (compute_s + reductions * c_s)


def steps_for(target, rate, reductions, c_s):
    """Steps per machine per iteration at which the efficiency is `target`."""
    return rate * reductions * c_s * target / (1 - target)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--alpha-us", type=float, default=30.0, help="latency of one message (us)")
    p.add_argument("--beta-gbs", type=float, default=1.1, help="bandwidth (GB/s)")
    p.add_argument("--bytes", type=float, default=40500, help="bytes of one all-reduce")
    p.add_argument("--reductions", type=int, default=320, help="all-reduces per iteration")
    p.add_argument("--rate", type=float, default=18800, help="one machine's steps/s")
    p.add_argument("--target", type=float, default=0.6, help="efficiency to solve for")
    p.add_argument("--machines", default="2,4,8,16")
    p.add_argument("--steps", default="2048,8192", help="steps per machine per iteration")
    a = p.parse_args()
    if a.alpha_us <= 0 or a.beta_gbs <= 0 or a.bytes <= 0 or a.rate <= 0 or a.reductions < 1:
        raise SystemExit("cluster_model.py: alpha, beta, bytes, rate and reductions must be positive")
    if not 0 < a.target < 1:
        raise SystemExit("cluster_model.py: --target must be between 0 and 1")
    alpha, beta = a.alpha_us * 1e-6, a.beta_gbs * 1e9
    machines = [int(x) for x in a.machines.split(",")]
    steps = [int(x) for x in a.steps.split(",")]
    head = ["M", "algorithm", "c(M) us", "comm ms"]
    head += [f"{s} steps" for s in steps] + [f"steps for {a.target:.0%}"]
    print("| " + " | ".join(head) + " |")
    print("| " + " | ".join("---:" if i != 1 else "---" for i in range(len(head))) + " |")
    for m in machines:
        costs = {name: f(m, a.bytes, alpha, beta) for name, f in ALGORITHMS.items()}
        best = min(costs, key=costs.get)
        for name, c in costs.items():
            cells = [str(m), name + (" (fastest)" if name == best else ""), f"{c * 1e6:.0f}",
                     f"{a.reductions * c * 1e3:.0f}"]
            for s in steps:
                e = efficiency(s / a.rate, a.reductions, c)
                cells.append(f"{e:.0%}, {e * m * a.rate / 1000:.0f}k steps/s")
            cells.append(f"{steps_for(a.target, a.rate, a.reductions, c):,.0f}")
            print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
