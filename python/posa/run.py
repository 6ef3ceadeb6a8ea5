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

    def load(self, seed=0, best=False, env=None):
        return Policy(self.dir, seed=seed, best=best, env=env)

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
    """An environment object (not its class, which is a factory)."""
    return not isinstance(obj, type) and hasattr(obj, "step") and hasattr(obj, "reset")


def _factory(env):
    """A function making one environment per call, for the trainer's
    workers: the object itself first, then copies of it; a class or any
    other callable is called."""
    if _is_env(env):
        first = [env]

        def make_copy():
            if first:
                return first.pop()
            try:
                return copy.deepcopy(env)
            except Exception as e:
                raise TypeError(
                    f"env {type(env).__name__}: the object cannot be copied for a second "
                    f"environment ({type(e).__name__}: {e}); pass a factory instead, such as its "
                    f"class (env={type(env).__name__}) or a function returning a new one") from e

        return make_copy
    if callable(env):
        return env
    raise ValueError(f"env must be an id, an environment or a factory of environments, got {env!r}")


def _env_name(env):
    """The id a run of a Python environment records (config.json's env)."""
    name = getattr(env, "id", None) if not isinstance(env, type) else None
    if not name:
        name = env.__name__ if isinstance(env, type) else getattr(env, "__name__", None)
    if not name or name.startswith("<"):  # a lambda
        name = type(env).__name__ if _is_env(env) else "PythonEnv"
    return str(name)


def train(env=None, estimator=None, steps=None, out=None, overwrite=False, resume=None,
          progress=None, **settings):
    """Trains a policy into a run directory and returns it as a Run.

    ``env`` is a posa id (``"Hopper-v4"``, the default; ``"Quadratic-m6-k2"``),
    an object with Gymnasium's ``Env`` methods (copied once per parallel
    environment, ``envs``; an object that cannot be copied needs a
    factory), or a factory of such objects: its class, or a function
    returning one. The other keywords are posa train's settings, named as
    on its command line with ``_`` for ``-`` (``learning_rate=1e-3``,
    ``envs=8``, ``env_arg=["state=zero"]``; ``estimator`` defaults to
    ``"ppo"``). ``out`` is the run directory (default
    ``runs/<env>-<estimator>-s<seed>``).

    ``resume=DIR`` continues the run in DIR exactly as ``posa train
    --resume`` does: with its own settings, ``steps`` (to extend it or end
    it sooner), ``threads``, ``checkpoint_every``, ``checkpoint_seconds``
    and ``snapshot_every`` may change; any other setting given must be the
    run's (a ValueError names it), and ``out`` and ``overwrite`` cannot be
    given. A run of a Python environment needs its ``env`` again (the
    object, class or factory). An evaluation a crash cut off is done again.

    ``progress(iteration, total_steps, mean_return)`` is called after every
    iteration. Ctrl-C stops at the next iteration with the run saved, and
    raises KeyboardInterrupt. The warnings of posa train about settings
    that do not suit the task (a policy step far beyond the trust region, a
    critic that never keeps an epoch of its fit) are RuntimeWarnings; a
    filter that makes them errors stops the run there, saved, and raises.
    """
    values = dict(settings)
    if estimator is not None:
        values["estimator"] = estimator
    if steps is not None:
        values["steps"] = steps
    make_env = None
    if isinstance(env, str):
        values["env"] = env
    elif env is not None:
        make_env = _factory(env)
        if not resume:
            values.setdefault("env", _env_name(env))
    try:
        run_dir = _posa.train(values, make_env, os.fspath(out) if out else "", overwrite,
                              os.fspath(resume) if resume else "", progress)
    except ValueError as e:
        if resume and make_env is None and str(e).startswith("unknown environment"):
            raise ValueError(f"{e}; a run of a Python environment resumes with it given again: "
                             "posa.train(resume=DIR, env=<the object, its class or a factory>)"
                             ) from None
        raise
    return Run(run_dir)
