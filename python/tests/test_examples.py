"""examples/python run, with small budgets."""

import importlib.util
import os
import subprocess
import sys

import pytest

EXAMPLES = os.path.join(os.path.dirname(__file__), "..", "..", "examples", "python")


def run(script, *args):
    done = subprocess.run([sys.executable, os.path.join(EXAMPLES, script), *map(str, args)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_random_stepping():
    out = run("random_stepping.py", "--steps", 500)
    assert "make_vec: 16 environments" in out


def test_train_from_python(tmp_path):
    out = run("train_from_python.py", "--steps", 4096, "--out", tmp_path / "run")
    assert "deterministic evaluation" in out


def test_python_env(tmp_path):
    out = run("python_env.py", "--steps", 8192, "--out", tmp_path / "run")
    assert "mean episode return" in out


@pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason="PyTorch is not installed")
def test_torch_on_make_vec():
    out = run("torch_vpg.py", "--iterations", 60)
    first = float(out.splitlines()[0].split()[-1])
    last = float(out.splitlines()[-1].split()[-1])
    assert last > first + 0.2, out  # learns: mean reward -0.81 -> about -0.3 by iteration 60
