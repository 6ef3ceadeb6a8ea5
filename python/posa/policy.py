"""Trained policies, read from a run directory without its trainer."""

import json
import os

import numpy as np

from . import _posa


class Policy:
    """The policy of a run's checkpoint.

    ``act(obs, deterministic=True)`` takes one observation (obs_dim,) or a
    batch (B, obs_dim) and returns actions of the same leading shape, with
    the run's frozen observation normaliser applied and the actions clipped
    to the task's bounds; stochastic actions draw from a generator seeded by
    ``seed``; acting needs no environment. ``env`` is the run's
    environment when posa cannot make it from its id (a Python environment:
    the object, its class or a factory), for ``evaluate`` and ``record``.
    ``evaluate(episodes=10, deterministic=False, seed=12345)``
    runs episodes exactly as ``posa eval`` does and returns its JSON as a
    dict. ``record(out, ...)`` writes a video as ``posa record`` does, and
    ``frames(...)`` returns its frames as an array.
    """

    def __init__(self, run_dir, seed=0, best=False, env=None):
        from .run import _factory  # run imports this module

        self.run_dir = os.fspath(run_dir)
        self._policy = _posa.Policy(self.run_dir, seed, best,
                                    None if env is None else _factory(env))
        self.config = json.loads(self._policy.config_json)
        self.partition = self._policy.partition
        self.iteration = self._policy.iteration
        self.total_steps = self._policy.total_steps
        self.obs_dim = self._policy.obs_dim
        self.act_dim = self._policy.act_dim

    def act(self, obs, deterministic=True):
        return self._policy.act(np.asarray(obs), deterministic)

    __call__ = act

    def evaluate(self, episodes=10, deterministic=False, seed=12345):
        result = self._policy.evaluate(episodes, deterministic, seed)
        result["run"] = self.run_dir
        return result

    def record(self, out, episodes=1, deterministic=False, size="640x480", camera="track",
               fps=30.0, max_steps=0, seed=12345):
        """A video of the policy, exactly as ``posa record`` draws it (MP4 or
        GIF by the extension of ``out``); returns a dict with the frame
        count, the video's fps and the episodes' returns and lengths."""
        settings = _posa.RecordSettings(episodes, deterministic, size, camera, fps, max_steps,
                                        seed)
        return self._policy.record(os.fspath(out), settings)

    def frames(self, episodes=1, deterministic=False, size="640x480", camera="track", fps=30.0,
               max_steps=0, seed=12345):
        """The frames ``record`` would encode, as a uint8 array of shape
        (frames, height, width, 3), and the same dict."""
        settings = _posa.RecordSettings(episodes, deterministic, size, camera, fps, max_steps,
                                        seed)
        return self._policy.frames(settings)

    def __repr__(self):
        return f"<posa.Policy {self.config['env']} {self.config['estimator']} of {self.run_dir}>"


def load(run_dir, seed=0, best=False, env=None):
    """The policy of ``run_dir/checkpoint.posa`` (``best=True``: of
    ``best.posa``, the best evaluated during training). ``env``: the run's
    Python environment (object, class or factory), for evaluating a run of
    one; acting needs none."""
    return Policy(run_dir, seed=seed, best=best, env=env)
