#!/usr/bin/env python3
"""Where a PointMass-n<N> policy sends its agents: over the states of
deterministic episodes, each active agent's mean action (clipped, as the
task moves it) against the direction to its goal.

    PYTHONPATH=build/python scripts/pointmass_heading.py RUN_DIR [--episodes 20]

Prints the mean speed |v_i| (at most 1), the mean cosine between v_i and
g_i - p_i (1: straight to the goal; 0: no better than a random heading),
the share of agent-steps that move away from the goal (cosine < 0) and
the deterministic return. A policy whose means drift has a large speed
and a cosine near 0.
"""
import argparse

import numpy as np

import posa


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("--episodes", type=int, default=20)
    args = ap.parse_args()
    policy = posa.load(args.run)
    env_id = policy.config["env"]
    env = posa.make(env_id, **dict(a.split("=", 1) for a in policy.config.get("env_arg", [])))
    n = policy.act_dim // 2
    speeds, cosines, returns = [], [], []
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=1000 + episode)
        total, done = 0.0, False
        while not done:
            action = policy.act(obs, deterministic=True)
            per = obs.reshape(n, 5)
            active = per[:, 4] == 0.0
            to_goal = per[:, 2:4]
            c = np.clip(action.reshape(n, 2), -1.0, 1.0)
            v = c / np.maximum(1.0, np.linalg.norm(c, axis=1, keepdims=True))
            speed = np.linalg.norm(v, axis=1)
            dist = np.linalg.norm(to_goal, axis=1)
            ok = active & (speed > 0) & (dist > 0)
            cos = np.sum(v * to_goal, axis=1)[ok] / (speed[ok] * dist[ok])
            speeds.extend(speed[active])
            cosines.extend(cos)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            done = terminated or truncated
        returns.append(total)
    cosines = np.asarray(cosines)
    print(f"{env_id}, {policy.total_steps} steps: speed {np.mean(speeds):.3f}, "
          f"cosine to goal {cosines.mean():.3f}, moving away {np.mean(cosines < 0):.1%}, "
          f"deterministic return {np.mean(returns):.2f} over {args.episodes} episodes")


if __name__ == "__main__":
    main()
