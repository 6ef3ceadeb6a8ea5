"""posa.train on an id and on a Python environment; posa.load."""

import json

import numpy as np
import pytest

import posa

SMALL = dict(envs=2, steps_per_iteration=256, minibatches=4, epochs=2)


class Bandit:
    """A Python port of a small quadratic bandit: the state s ~ N(0, I) is
    drawn afresh every step, r = -|a - W s|^2, 20 steps per episode. The
    best policy a = W s earns 0; a policy ignoring s about -20 per episode
    (|W s|^2 has mean 1 per step)."""

    def __init__(self):
        self.observation_space = posa.Box(-np.inf, np.inf, (2,))
        self.action_space = posa.Box(-3.0, 3.0, (2,))
        self.horizon = 20
        self.W = np.array([[0.6, -0.4], [0.3, 0.5]])
        self.rng = np.random.default_rng(0)
        self.s = np.zeros(2)
        self.t = 0

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.s = self.rng.normal(size=2)
        self.t = 0
        return self.s.copy(), {}

    def step(self, action):
        reward = -float(np.sum((np.asarray(action) - self.W @ self.s) ** 2))
        self.s = self.rng.normal(size=2)
        self.t += 1
        return self.s.copy(), reward, False, self.t >= self.horizon, {}


def test_train_an_id_then_load_and_evaluate_as_posa_eval(tmp_path, posa_cli):
    run = posa.train("Quadratic-m4-k2", estimator="asdg", steps=512, out=tmp_path / "run", seed=3,
                     **SMALL)
    assert list(run.progress["iteration"]) == [1.0, 2.0]
    assert run.config["env"] == "Quadratic-m4-k2" and run.config["seed"] == 3
    assert run.config["envs"] == 2 and run.config["estimator"] == "asdg"
    policy = run.load()
    assert policy.obs_dim == 4 and policy.act_dim == 4
    assert sorted(d for b in policy.partition for d in b) == [0, 1, 2, 3]
    mine = policy.evaluate(episodes=3, deterministic=True, seed=9)
    cli = posa_cli("eval", "--run", tmp_path / "run", "--episodes", 3, "--deterministic",
                   "--seed", 9, "--json")
    assert cli.returncode == 0, cli.stderr
    theirs = json.loads(cli.stdout)
    assert mine["returns"] == theirs["returns"] and mine["lengths"] == theirs["lengths"]
    assert mine["mean"] == theirs["mean"]


def test_act_batches_normalises_and_clips(tmp_path):
    run = posa.train("Hopper-v4", steps=512, out=tmp_path / "hopper", **SMALL)
    policy = run.load()
    obs = np.random.default_rng(1).normal(size=(5, 11))
    batch = policy.act(obs)
    assert batch.shape == (5, 3)
    # The network computes in float32, and a batch's matrix product sums in
    # another order than one observation's.
    for i in range(5):
        np.testing.assert_allclose(policy.act(obs[i]), batch[i], rtol=1e-5, atol=1e-7)
    assert np.all(np.abs(policy.act(obs, deterministic=False)) <= 1.0)
    with pytest.raises(ValueError, match=r"observations have shape \(5, 4\)"):
        policy.act(np.zeros((5, 4)))


def test_a_python_environment_learns(tmp_path):
    run = posa.train(Bandit(), estimator="ppo", steps=40 * 1024, out=tmp_path / "bandit",
                     envs=4, steps_per_iteration=1024, minibatches=8, epochs=4, gamma=0.0,
                     learning_rate=3e-3)
    returns = run.progress["episode_return_mean"]
    assert run.config["env"] == "Bandit"
    first, last = returns[:3].mean(), returns[-3:].mean()
    assert first < -20, first  # unit-variance exploration adds ~2 per step of cost
    assert last > first + 10, (first, last)


def test_a_factory_of_python_environments(tmp_path):
    made = []

    def make():
        made.append(Bandit())
        return made[-1]

    posa.train(make, steps=512, out=tmp_path / "factory", **SMALL)
    assert len(made) == 2  # one per parallel environment


def test_bad_settings_raise_value_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown setting 'learning_rat'"):
        posa.train("Hopper-v4", learning_rat=1e-3, out=tmp_path / "a")
    with pytest.raises(ValueError, match="learning_rate must be positive"):
        posa.train("Hopper-v4", learning_rate=0, out=tmp_path / "b")
    with pytest.raises(ValueError, match="unknown environment"):
        posa.train("NoSuch-v0", out=tmp_path / "c")
    with pytest.raises(ValueError, match="no checkpoint.posa"):
        posa.load(tmp_path / "nothing")


def test_a_broken_python_environment_raises(tmp_path):
    class Wrong(Bandit):
        def step(self, action):
            return np.zeros(3), 0.0, False, False, {}

    with pytest.raises(RuntimeError, match="returned an observation of 3 values"):
        posa.train(Wrong(), steps=512, out=tmp_path / "wrong", **SMALL)


def test_ctrl_c_saves_and_raises_keyboard_interrupt(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "interrupted"
    script = (f"import posa\nposa.train('Quadratic-m4-k2', steps=10**7, out={str(out)!r}, envs=2, "
              "steps_per_iteration=256, minibatches=4, epochs=1)\n")
    child = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE, text=True,
                             env=dict(os.environ))
    progress = out / "progress.csv"
    deadline = time.time() + 120
    while time.time() < deadline and (not progress.exists() or len(progress.read_text().splitlines()) < 3):
        time.sleep(0.05)
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=120)
    assert child.returncode != 0
    assert "KeyboardInterrupt: interrupted: saved iteration" in err, err
    run = posa.Run(out)
    saved = posa.load(out).iteration
    assert saved >= 2 and saved == len(run.progress["iteration"])


def test_act_takes_the_actions_posa_eval_takes(tmp_path, posa_cli):
    """Episodes replayed in Python with posa.make and Policy.act, from the
    reset seeds posa eval uses, earn exactly the returns posa eval reports."""
    from posa import _posa

    run = posa.train("Hopper-v4", steps=1024, out=tmp_path / "hopper", **SMALL)
    cli = posa_cli("eval", "--run", tmp_path / "hopper", "--episodes", 3, "--deterministic",
                   "--seed", 5, "--json")
    assert cli.returncode == 0, cli.stderr
    expected = json.loads(cli.stdout)["returns"]
    policy, env = run.load(), posa.make("Hopper-v4")
    for seed, want in zip(_posa.evaluation_seeds(5, 3), expected):
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
            total += reward
            done = terminated or truncated
        assert total == want


def test_evaluation_during_training(tmp_path):
    run = posa.train("Quadratic-m4-k2", steps=1024, out=tmp_path / "ev", eval_every=2,
                     eval_episodes=3, **SMALL)
    assert list(run.evaluations["iteration"]) == [2.0, 4.0]
    best = run.load(best=True)
    assert best.iteration in (2, 4)
    means = run.evaluations["eval_return_mean"]
    assert best.iteration == int(run.evaluations["iteration"][int(np.argmax(means))])
    with pytest.raises(ValueError, match="no best.posa"):
        posa.load(tmp_path / "ev-none", best=True)


ALARMING = dict(estimator="asdg", envs=2, steps_per_iteration=128, minibatches=4, epochs=2,
                critic_lr=10, learning_rate=0.05)


def test_settings_that_do_not_suit_the_task_are_runtime_warnings(tmp_path):
    with pytest.warns(RuntimeWarning) as caught:
        posa.train("Quadratic-m4-k2", steps=3200, out=tmp_path / "warned", **ALARMING)
    messages = [str(w.message) for w in caught]
    assert any("the policy's updates have an approx KL" in m for m in messages), messages
    assert any("the critic's fit kept none of its epochs" in m for m in messages), messages


def test_a_critic_too_narrow_for_the_blocks_is_warned_before_training(tmp_path):
    narrow = dict(estimator="asdg", envs=2, steps_per_iteration=128, minibatches=4, epochs=2,
                  critic_fm=1)
    with pytest.warns(RuntimeWarning, match="critic_fm = 1, whose action Hessian can show at "
                                            "most 1 interacting blocks"):
        posa.train("Quadratic-m4-k2", steps=256, out=tmp_path / "narrow", **narrow)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(RuntimeWarning, match="try --critic-fm 2"):
            posa.train("Quadratic-m4-k2", steps=256, out=tmp_path / "refused", **narrow)


def test_a_warning_made_an_error_stops_the_run_saved(tmp_path):
    import warnings

    out = tmp_path / "stopped"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(RuntimeWarning, match="approx KL"):
            posa.train("Quadratic-m4-k2", steps=3200, out=out, **ALARMING)
    # Stopped at the iteration that raised it (the KL alarm's third), saved.
    saved = posa.load(out).iteration
    assert 3 <= saved < 25
    assert saved == len(posa.Run(out).progress["iteration"])
