"""posa environments with Gymnasium's methods and semantics."""

import numpy as np

from . import _posa
from .spaces import Box

_SEED_BOUND = 2**63


def _seed_generator(seed):
    return np.random.default_rng(seed)


class Env:
    """One posa environment, with Gymnasium's ``Env`` methods.

    ``reset(seed=None, options=None) -> (obs, info)``; ``step(action) ->
    (obs, reward, terminated, truncated, info)``. Observations are float64
    (physics runs in double); ``action_space`` is float32, as Gymnasium's
    MuJoCo tasks; any real dtype is accepted. An episode's every random
    draw comes from one seed, as in posa's C++ environments:
    ``reset(seed=s)`` starts the episode of seed s (the C++ ``reset(s)``),
    and a ``reset()`` without a seed takes the next seed of a generator
    that s started (or the operating system, before any seed).
    """

    metadata = {"render_modes": []}
    render_mode = None

    def __init__(self, env_id, **options):
        self._env = _posa.Env(env_id, options)
        self.id = self._env.id
        self.options = dict(options)
        self.observation_space = Box(-np.inf, np.inf, (self._env.obs_dim,), np.float64)
        self.action_space = Box(self._env.action_low, self._env.action_high,
                                (self._env.act_dim,), np.float32)
        self.horizon = self._env.horizon
        self._seeds = _seed_generator(None)

    @property
    def true_partition(self):
        """The action blocks that truly interact (list of lists), or None."""
        return self._env.true_partition

    @property
    def unwrapped(self):
        return self

    def reset(self, *, seed=None, options=None):
        if options:
            raise ValueError(f"{self.id}: reset takes no options (task options go to posa.make)")
        if seed is not None:
            if not 0 <= int(seed) < 2**64:
                raise ValueError(f"seed must be in [0, 2**64), got {seed}")
            self._seeds = _seed_generator(seed)
            episode_seed = int(seed)
        else:
            episode_seed = int(self._seeds.integers(0, _SEED_BOUND))
        obs = self._env.reset(episode_seed)
        return obs, {"episode_seed": episode_seed}

    def step(self, action):
        obs, reward, terminated, truncated = self._env.step(action)
        return obs, reward, terminated, truncated, {"elapsed_steps": self._env.elapsed_steps}

    def close(self):
        self._env.close()

    @property
    def closed(self):
        return self._env.closed

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return f"<posa.Env {self.id}>"


def make(env_id, **options):
    """One environment: ``posa.make("Hopper-v4", frame_skip=2)``."""
    return Env(env_id, **options)


class VectorEnv:
    """posa's C++ VecEnv with Gymnasium's vector API, batched in numpy.

    ``reset(seed=None) -> (obs, info)`` with obs (num_envs, obs_dim);
    ``step(actions) -> (obs, rewards, terminated, truncated, info)``.
    Autoreset is same-step (Gymnasium's ``AutoresetMode.SAME_STEP``, as
    Stable-Baselines3's vector environments): an environment whose
    episode ends in a step starts its next episode in the same step, obs
    holds the new first observation, and ``info["final_obs"]`` the last
    observation of the episode that ended (rows where ``info["_final_obs"]``
    is True; NaN elsewhere), so it is never lost. Gymnasium's default,
    next-step, is not offered: it would step every other environment while
    one waits. The environments step on ``threads`` C++ threads with the
    GIL released. Results depend on the seed only, not on the thread count.
    """

    metadata = {"autoreset_mode": "same-step"}

    def __init__(self, env_id, num_envs, seed=0, threads=1, autoreset_mode="same-step", **options):
        if autoreset_mode != "same-step":
            raise ValueError(f"autoreset_mode {autoreset_mode!r} is not offered; "
                             "posa's vector environments reset in the same step ('same-step')")
        self._vec = _posa.VecEnv(env_id, options, num_envs, seed, threads)
        self.id = self._vec.id
        self.num_envs = num_envs
        single_obs = Box(-np.inf, np.inf, (self._vec.obs_dim,), np.float64)
        single_act = Box(self._vec.action_low, self._vec.action_high, (self._vec.act_dim,),
                         np.float32)
        self.single_observation_space = single_obs
        self.single_action_space = single_act
        self.observation_space = Box(-np.inf, np.inf, (num_envs, self._vec.obs_dim), np.float64)
        self.action_space = Box(np.broadcast_to(single_act.low, (num_envs, single_act.shape[0])),
                                np.broadcast_to(single_act.high, (num_envs, single_act.shape[0])),
                                None, np.float32)

    def reset(self, *, seed=None, options=None):
        if options:
            raise ValueError(f"{self.id}: reset takes no options (task options go to posa.make_vec)")
        return self._vec.reset(seed), {}

    def step(self, actions):
        obs, rewards, terminated, truncated, final_obs = self._vec.step(actions)
        done = terminated | truncated
        return obs, rewards, terminated, truncated, {"final_obs": final_obs, "_final_obs": done}

    def close(self):
        self._vec.close()

    @property
    def closed(self):
        return self._vec.closed

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return f"<posa.VectorEnv {self.id} x {self.num_envs}>"


def make_vec(env_id, num_envs, seed=0, threads=1, autoreset_mode="same-step", **options):
    """``num_envs`` environments stepped together in C++ (see VectorEnv)."""
    return VectorEnv(env_id, num_envs, seed=seed, threads=threads, autoreset_mode=autoreset_mode,
                     **options)
