"""Training from Python: posa's trainer and run directory."""

import copy
import csv
import json
import os

import numpy as np

from . import _posa
from .policy import Policy


class Run:
    """A run directory: ``config`` (config.json), ``progress`` (each column
    of progress.csv as a numpy array; text columns such as the partition as
    lists), ``evaluations`` (eval.csv the same way, None without
    evaluations during training) and ``load()`` for its policy
    (``load(best=True)``: the best evaluated one)."""

    def __init__(self, run_dir):
        self.dir = os.fspath(run_dir)
        with open(os.path.join(self.dir, "config.json")) as f:
            self.config = json.load(f)
        self.progress = _read_progress(os.path.join(self.dir, "progress.csv"))
        evaluations = os.path.join(self.dir, "eval.csv")
        self.evaluations = _read_progress(evaluations) if os.path.exists(evaluations) else None

    def load(self, seed=0, best=False):
        return Policy(self.dir, seed=seed, best=best)

    def __repr__(self):
        return f"<posa.Run {self.dir}>"


def _read_progress(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    columns = {}
    names = rows[0].keys() if rows else []
    for name in names:
        values = [row[name] for row in rows]
        try:
            columns[name] = np.array([float(v) if v != "" else np.nan for v in values])
        except ValueError:
            columns[name] = values
    return columns


def _is_env(obj):
    return hasattr(obj, "step") and hasattr(obj, "reset")


def _factory(env):
    """A function making one environment per call, for the trainer's workers."""
    if _is_env(env):
        first = [env]

        def make_copy():
            return first.pop() if first else copy.deepcopy(env)

        return make_copy
    if callable(env):
        return env
    raise ValueError(f"env must be an id, an environment or a factory of environments, got {env!r}")


def train(env="Hopper-v4", estimator="ppo", steps=None, out=None, overwrite=False, resume=None,
          progress=None, **settings):
    """Trains a policy into a run directory and returns it as a Run.

    ``env`` is a posa id (``"Hopper-v4"``, ``"Quadratic-m6-k2"``), an object
    with Gymnasium's ``Env`` methods (copied once per parallel environment,
    ``envs``), or a function returning such objects. The other keywords are
    posa train's settings, named as on its command line with ``_`` for
    ``-`` (``learning_rate=1e-3``, ``envs=8``, ``env_arg=["state=zero"]``).
    ``out`` is the run directory (default ``runs/<env>-<estimator>-s<seed>``);
    ``resume`` continues the run in that directory (give the same ``env``
    object or factory for a Python environment). ``progress(iteration,
    total_steps, mean_return)`` is called after every iteration. Ctrl-C
    stops at the next iteration with the run saved, and raises
    KeyboardInterrupt. The warnings of posa train about settings that do
    not suit the task (a policy step far beyond the trust region, a critic
    that never keeps an epoch of its fit) are RuntimeWarnings; a filter
    that makes them errors stops the run there, saved, and raises.
    """
    values = {"estimator": estimator, **settings}
    if steps is not None:
        values["steps"] = steps
    make_env = None
    if isinstance(env, str):
        values["env"] = env
    else:
        make_env = _factory(env)
        probe = getattr(env, "id", None) or type(env).__name__
        values.setdefault("env", str(probe))
    run_dir = _posa.train(values, make_env, os.fspath(out) if out else "", overwrite,
                          os.fspath(resume) if resume else "", progress)
    return Run(run_dir)
