"""PyTorch on posa's C++ vector environment: a vanilla policy gradient
(REINFORCE with a batch-mean baseline) with a Gaussian MLP policy on a
quadratic bandit, whose actions affect only their own step's reward.

    python3 torch_vpg.py [--env Quadratic-m6-k2] [--iterations 100]
"""

import argparse

import numpy as np
import torch

import posa

p = argparse.ArgumentParser()
p.add_argument("--env", default="Quadratic-m6-k2")
p.add_argument("--iterations", type=int, default=100)
p.add_argument("--envs", type=int, default=64)
a = p.parse_args()

torch.manual_seed(0)
vec = posa.make_vec(a.env, a.envs, seed=0, threads=2)
obs_dim, act_dim = vec.single_observation_space.shape[0], vec.single_action_space.shape[0]
mean = torch.nn.Sequential(torch.nn.Linear(obs_dim, 64), torch.nn.Tanh(), torch.nn.Linear(64, act_dim))
log_std = torch.nn.Parameter(torch.zeros(act_dim))
optimizer = torch.optim.Adam([*mean.parameters(), log_std], lr=1e-2)

obs, _ = vec.reset()
for iteration in range(1, a.iterations + 1):
    o = torch.as_tensor(obs, dtype=torch.float32)
    dist = torch.distributions.Normal(mean(o), log_std.exp())
    actions = dist.sample()
    obs, rewards, terminated, truncated, info = vec.step(actions.numpy())
    r = torch.as_tensor(rewards, dtype=torch.float32)
    advantage = r - r.mean()
    loss = -(dist.log_prob(actions).sum(-1) * advantage).mean()
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    if iteration % 20 == 0 or iteration == 1:
        print(f"iteration {iteration}: mean reward {float(np.mean(rewards)):.3f}")
