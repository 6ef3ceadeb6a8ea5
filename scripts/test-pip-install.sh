#!/usr/bin/env bash
# pip install --no-build-isolation . into a fresh virtual environment (with
# Debian's numpy and setuptools), reusing a build directory, then imports
# posa from outside the source tree and steps a MuJoCo task (its models
# come from inside the installed package).
#   scripts/test-pip-install.sh BUILD_DIR [PYTHON]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$(cd "${1:?usage: test-pip-install.sh BUILD_DIR [PYTHON]}" && pwd)"
python="${2:-/usr/bin/python3}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$python" -m venv --system-site-packages "$work/venv"
# A copy of the sources: pip writes its build files beside setup.py.
mkdir -p "$work/src"
(cd "$root" && git ls-files -z | xargs -0 cp --parents -t "$work/src")
POSA_BUILD_DIR="$build" "$work/venv/bin/pip" install --no-build-isolation --no-index --no-deps -q "$work/src"
cd "$work"
unset POSA_MODEL_DIR PYTHONPATH
"$work/venv/bin/python" - << 'PY'
import posa, numpy as np
assert posa.__file__.startswith(__import__("sys").prefix), posa.__file__
env = posa.make("Hopper-v4")
obs, _ = env.reset(seed=0)
obs, reward, terminated, truncated, _ = env.step(np.zeros(3))
print("pip-installed posa", posa.__version__, "from", posa.__file__, "steps Hopper-v4:", round(reward, 3))
PY
