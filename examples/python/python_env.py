"""A task written in Python, with Gymnasium's Env methods, trained by
posa's trainer: a point that must be steered to a target on the plane.

    python3 python_env.py [--steps 100000] [--out runs/python-env]
"""

import argparse

import numpy as np

import posa


class PointToTarget:
    """State: position p and target g in [-1, 1]^2; action: a velocity in
    [-1, 1]^2; p += 0.1 a; reward -|p - g|; 50 steps per episode."""

    def __init__(self):
        self.observation_space = posa.Box(-np.inf, np.inf, (4,))
        self.action_space = posa.Box(-1.0, 1.0, (2,))
        self.horizon = 50
        self.rng = np.random.default_rng()

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.p = self.rng.uniform(-1, 1, 2)
        self.g = self.rng.uniform(-1, 1, 2)
        self.t = 0
        return np.concatenate([self.p, self.g]), {}

    def step(self, action):
        self.p = self.p + 0.1 * np.asarray(action)
        self.t += 1
        reward = -float(np.linalg.norm(self.p - self.g))
        return np.concatenate([self.p, self.g]), reward, False, self.t >= self.horizon, {}


if __name__ == "__main__":
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--out", default="runs/python-env")
    a = p.parse_args()
    run = posa.train(PointToTarget(), estimator="ppo", steps=a.steps, out=a.out, overwrite=True,
                     envs=4, steps_per_iteration=2048)
    returns = run.progress["episode_return_mean"]
    print(f"mean episode return: first iteration {returns[0]:.1f}, last {returns[-1]:.1f}")
