"""What stepping a Python environment costs inside posa's trainer.

    PYTHONPATH=build/python python3 python/bench/python_env.py [--steps 65536]

The environment is examples/python/python_env.py's PointToTarget (pure
Python and numpy). Three figures, each the median of --repeats runs:
  loop        steps/s of a plain Python loop stepping it with random actions;
  train       steps/s of posa.train (ppo, 4 environments, threads 1) on it;
  quadratic   steps/s of the same posa.train on Quadratic-m2-k1, a C++ task
              of about the same sizes (2 actions; 2 observations): the
              trainer's own cost per step, so that 1/train - 1/quadratic is
              what a Python environment's step costs inside the trainer.
Prints one JSON object.
"""

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np

import posa

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "examples", "python"))
from python_env import PointToTarget  # noqa: E402


def loop_rate(steps):
    env = PointToTarget()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def train_rate(env, steps, out):
    start = time.perf_counter()
    posa.train(env, estimator="ppo", steps=steps, out=out, overwrite=True, envs=4, threads=1,
               steps_per_iteration=2048)
    return steps / (time.perf_counter() - start)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=65536)
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        loop = [loop_rate(a.steps) for _ in range(a.repeats)]
        py = [train_rate(PointToTarget(), a.steps, os.path.join(tmp, "py")) for _ in range(a.repeats)]
        cpp = [train_rate("Quadratic-m2-k1", a.steps, os.path.join(tmp, "cpp")) for _ in range(a.repeats)]
    loop_s, py_s, cpp_s = (float(np.median(x)) for x in (loop, py, cpp))
    print(json.dumps({"steps": a.steps, "loop_steps_per_s": round(loop_s),
                      "train_python_env_steps_per_s": round(py_s),
                      "train_quadratic_steps_per_s": round(cpp_s),
                      "python_step_in_a_loop_us": round(1e6 / loop_s, 2),
                      "python_step_in_the_trainer_us": round(1e6 / py_s - 1e6 / cpp_s, 2)}))


if __name__ == "__main__":
    main()
