"""Trains posa's ASDG on Hopper-v4 from Python, then evaluates the policy.

    python3 train_from_python.py [--steps 200000] [--out runs/python-hopper]
"""

import argparse

import posa

p = argparse.ArgumentParser()
p.add_argument("--env", default="Hopper-v4")
p.add_argument("--steps", type=int, default=200_000)
p.add_argument("--out", default="runs/python-hopper")
a = p.parse_args()


def report(iteration, steps, mean_return):
    if iteration % 10 == 0:
        print(f"iteration {iteration}: {steps} steps, mean return {mean_return:.1f}")


run = posa.train(a.env, estimator="asdg", steps=a.steps, out=a.out, overwrite=True, progress=report)
print("last iterations' returns:", run.progress["episode_return_mean"][-5:].round(1))
policy = run.load()
result = policy.evaluate(episodes=5, deterministic=True)
print(f"deterministic evaluation: mean {result['mean']:.1f} over {result['episodes']} episodes")
