"""posa: reinforcement learning in high-dimensional continuous action spaces.

The Python face of posa's C++ library:

- ``posa.make(id, **options)``: one environment with Gymnasium's methods;
- ``posa.make_vec(id, num_envs, ...)``: posa's C++ vector environment;
- ``posa.train(env=..., **settings)``: posa's trainer, on an id or on any
  object with Gymnasium's ``Env`` methods;
- ``posa.load(run_dir)``: a trained policy;
- ``posa.variance(...)``, ``posa.compare(...)``: the command line's
  instruments, returning its JSON as dicts.
"""

import os
import sys

# The models shipped inside the package (where its posa executable finds
# them too), unless the user points elsewhere.
_models = os.path.join(os.path.dirname(os.path.abspath(__file__)), "share", "posa", "models")
if os.path.isdir(_models):
    os.environ.setdefault("POSA_MODEL_DIR", _models)

# posa's symbols global, so that environment plugins loaded into this
# process find them (posa/env/plugin.hpp).
_flags = sys.getdlopenflags()
sys.setdlopenflags(_flags | os.RTLD_GLOBAL)
try:
    from . import _posa
finally:
    sys.setdlopenflags(_flags)

from .cli import compare, variance  # noqa: E402
from .env import Env, VectorEnv, make, make_vec  # noqa: E402
from .policy import Policy, load  # noqa: E402
from .run import Run, train  # noqa: E402
from .spaces import Box  # noqa: E402

__version__ = _posa.__version__


def list_envs():
    """Every registered environment: dicts of id, description, options, source."""
    return _posa.list_envs()


def load_env_plugin(path):
    """Loads a shared library that registers tasks (see docs/library.md)."""
    _posa.load_env_plugin(os.fspath(path))


__all__ = ["Box", "Env", "Policy", "Run", "VectorEnv", "compare", "list_envs", "load",
           "load_env_plugin", "make", "make_vec", "train", "variance"]
