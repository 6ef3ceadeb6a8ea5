"""Random actions on posa's tasks from numpy: one environment, then 16 in
posa's C++ vector environment.

    python3 random_stepping.py [--env Hopper-v4] [--steps 2000]
"""

import argparse
import time

import numpy as np

import posa

p = argparse.ArgumentParser()
p.add_argument("--env", default="Hopper-v4")
p.add_argument("--steps", type=int, default=2000)
a = p.parse_args()

env = posa.make(a.env)
obs, info = env.reset(seed=0)
episodes, total = 0, 0.0
for _ in range(a.steps):
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    total += reward
    if terminated or truncated:
        episodes += 1
        obs, info = env.reset()
print(f"{a.env}: {a.steps} random steps, {episodes} episodes ended, mean reward {total / a.steps:.3f}")

vec = posa.make_vec(a.env, 16, seed=0, threads=2)
obs, info = vec.reset()
rng = np.random.default_rng(0)
low, high = vec.single_action_space.low, vec.single_action_space.high
start = time.perf_counter()
finished = 0
for _ in range(a.steps // 16 + 1):
    obs, rewards, terminated, truncated, info = vec.step(rng.uniform(low, high, size=(16, low.size)))
    finished += int(info["_final_obs"].sum())  # info["final_obs"] holds their last observations
rate = 16 * (a.steps // 16 + 1) / (time.perf_counter() - start)
print(f"make_vec: 16 environments, {finished} episodes ended, {rate:.0f} steps/s")
