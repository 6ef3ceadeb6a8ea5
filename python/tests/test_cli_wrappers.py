"""posa.variance and posa.compare (the command line's JSON as dicts), and
environment plugins loaded into Python."""

import os

import numpy as np
import pytest

import posa


def test_variance_returns_the_cli_json():
    result = posa.variance("Quadratic-m6-k2", estimators=["ppo", "adfb"], repeats=20, batch=16)
    assert result["env"] == "Quadratic-m6-k2" and result["batch"] == 16
    names = [e["name"] for e in result["estimators"]]
    assert names == ["ppo", "adfb"]
    adfb = result["estimators"][1]
    assert adfb["var_ratio_to_ppo"] < 1.0  # per-dimension baselines cut the variance


def test_variance_decomposition_reports_the_ceilings():
    result = posa.variance("Quadratic-m6-k2", estimators=["ppo", "adfb"], decompose=True,
                           states=40, actions=4, threads=1, bootstrap=50, fit_samples=1024,
                           oracle_blocks=2)
    ppo, adfb = result["estimators"]
    # An exact value network's baseline, and each partition's oracle per-block one.
    assert ppo["oracle_v"]["total"]["value"] < ppo["total"]["value"]
    assert adfb["oracle_v"]["total"]["value"] is None  # adfb has baselines of its own
    names = [o["name"] for o in result["oracle_blocks"]]
    assert names == ["K=1", "K=m", "true"]
    assert result["oracle_blocks"][1]["sampled"] == 2 and result["oracle_env_steps"] > 0
    assert adfb["oracle_blocks"] == 1 and "ceiling_reached" in adfb
    none = posa.variance("Quadratic-m6-k2", estimators=["ppo"], decompose=True, states=10,
                         actions=3, threads=1, bootstrap=10, fit_samples=1024, oracle_blocks=0)
    assert none["oracle_blocks"] == [] and none["oracle_env_steps"] == 0


def test_compare_returns_its_summary(tmp_path):
    summary = posa.compare("Quadratic-m4-k2", steps=2048, out=tmp_path / "cmp", estimators=["ppo"],
                           seeds=[1, 2], jobs=2)
    assert summary["env"] == "Quadratic-m4-k2" and summary["steps"] == 2048
    (ppo,) = summary["estimators"]
    assert ppo["name"] == "ppo" and ppo["seeds"] == [1, 2] and len(ppo["final_per_seed"]) == 2
    assert os.path.exists(tmp_path / "cmp" / "ppo" / "seed2" / "progress.csv")


def test_wrapper_errors():
    with pytest.raises(ValueError, match="unknown environment 'NoSuch-v0'"):
        posa.compare("NoSuch-v0", steps=100, out="unused")
    with pytest.raises(ValueError, match="estimators"):
        posa.variance("Quadratic-m6-k2", estimators=["nonsense"])
    with pytest.raises(RuntimeError, match="needs a Quadratic"):
        posa.variance("Hopper-v4")


def test_an_environment_plugin_in_python():
    plugin = os.path.join(os.environ["POSA_TEST_PLUGIN_DIR"], "libposa_test_broken_env.so")
    posa.load_env_plugin(plugin)
    posa.load_env_plugin(plugin)  # once per file
    env = posa.make("Broken-v0", fault="none")
    assert env.true_partition == [[0], [1]]
    obs, _ = env.reset(seed=1)
    assert env.step(np.zeros(2))[0].shape == (4,)
    assert any(e["id"] == "Broken-v0" and e["source"].endswith(".so") for e in posa.list_envs())
    with pytest.raises(ValueError, match="no such file"):
        posa.load_env_plugin("/nonexistent.so")
