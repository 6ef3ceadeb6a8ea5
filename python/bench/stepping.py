"""Random-action stepping from Python against the C++ VecEnv, in one run.

    PYTHONPATH=build/python python3 python/bench/stepping.py [--envs 16] [--threads 2]

For each task, three ways of stepping `envs` environments with uniform
random actions, in interleaved windows of `--steps` batch steps (the
median of `--windows` windows is reported, so a busy machine slows all
three alike):
  cpp      posa's C++ VecEnv stepped from C++ (actions drawn in C++);
  make_vec the same VecEnv through posa.make_vec, actions drawn by numpy;
  make     `envs` posa.make environments stepped one by one in a Python loop.
Prints one JSON object per task.
"""

import argparse
import json
import time

import numpy as np

import posa
from posa import _posa


def time_make_vec(env_id, envs, threads, steps):
    vec = posa.make_vec(env_id, envs, seed=0, threads=threads)
    vec.reset()
    rng = np.random.default_rng(0)
    low, high = vec.single_action_space.low, vec.single_action_space.high
    start = time.perf_counter()
    for _ in range(steps):
        vec.step(rng.uniform(low, high, size=(envs, low.shape[0])).astype(np.float32))
    return time.perf_counter() - start


def time_make(env_id, envs, steps):
    many = [posa.make(env_id) for _ in range(envs)]
    for i, e in enumerate(many):
        e.reset(seed=i)
    rng = np.random.default_rng(0)
    low, high = many[0].action_space.low, many[0].action_space.high
    start = time.perf_counter()
    for _ in range(steps):
        actions = rng.uniform(low, high, size=(envs, low.shape[0]))
        for e, a in zip(many, actions):
            _, _, terminated, truncated, _ = e.step(a)
            if terminated or truncated:
                e.reset()
    return time.perf_counter() - start


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", action="append", help="task id (repeatable; default Hopper-v4 and Ant-v4)")
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=200, help="batch steps per window")
    p.add_argument("--windows", type=int, default=9)
    a = p.parse_args()
    for env_id in a.env or ["Hopper-v4", "Ant-v4"]:
        rates = {"cpp": [], "make_vec": [], "make": []}
        for _ in range(a.windows):
            n = a.steps * a.envs
            rates["cpp"].append(n / _posa.time_vec_env(env_id, a.envs, a.threads, a.steps))
            rates["make_vec"].append(n / time_make_vec(env_id, a.envs, a.threads, a.steps))
            rates["make"].append(n / time_make(env_id, a.envs, a.steps))
        med = {k: float(np.median(v)) for k, v in rates.items()}
        ratio = float(np.median(np.array(rates["make_vec"]) / np.array(rates["cpp"])))
        print(json.dumps({"env": env_id, "envs": a.envs, "threads": a.threads,
                          "steps_per_s": {k: round(v) for k, v in med.items()},
                          "make_vec_over_cpp": round(ratio, 3),
                          "make_over_cpp": round(med["make"] / med["cpp"], 3)}))


if __name__ == "__main__":
    main()
