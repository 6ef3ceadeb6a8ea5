"""What the Python face once did silently wrong: a resume that trained
nothing and dropped its settings, a run of one's own environment that could
not be loaded, a class taken for an environment, an environment that could
not be copied, and errors that blamed the wrong thing."""

import shutil

import numpy as np
import pytest

import posa

SMALL = dict(envs=2, threads=1, steps_per_iteration=256, minibatches=4, epochs=2)


class Bandit:
    """One step per episode from a constant observation; the reward is
    minus the squared distance of the action to (0.5, -0.5)."""

    def __init__(self):
        self.observation_space = posa.Box(-1.0, 1.0, (2,))
        self.action_space = posa.Box(-1.0, 1.0, (2,))

    def reset(self, seed=None, options=None):
        return np.array([0.1, -0.1]), {}

    def step(self, action):
        reward = -float(np.sum((np.asarray(action) - np.array([0.5, -0.5])) ** 2))
        return np.array([0.1, -0.1]), reward, True, False, {}


class Unpicklable(Bandit):
    """Holds an open file: neither copied nor pickled."""

    def __init__(self):
        super().__init__()
        self.log = open(__file__)


def rows(run):
    return list(run.progress["iteration"])


def test_resume_extends_the_run_and_refuses_a_changed_setting(tmp_path, posa_cli):
    out, cli = tmp_path / "run", tmp_path / "cli"
    posa.train("Quadratic-m4-k2", steps=512, out=out, seed=3, **SMALL)
    shutil.copytree(out, cli)
    # steps extends the run, exactly as posa train --resume --steps does.
    run = posa.train(resume=out, steps=1024)
    assert rows(run) == [1.0, 2.0, 3.0, 4.0]
    assert run.config["steps"] == 1024
    done = posa_cli("train", "--resume", cli, "--steps", 1024, "--quiet")
    assert done.returncode == 0, done.stderr
    theirs = posa.Run(cli)
    for column, values in run.progress.items():
        if column not in ("wall_s", "sps"):
            np.testing.assert_array_equal(values, theirs.progress[column], err_msg=column)
    # A setting that may not change names itself; the run is left as it was.
    for settings, name in ((dict(learning_rate=1e-2), "learning_rate 0.01 differs"),
                           (dict(estimator="asdg"), "estimator asdg differs"),
                           (dict(env="Hopper-v4"), "env Hopper-v4 differs")):
        with pytest.raises(ValueError, match=name):
            posa.train(resume=out, steps=2048, **settings)
    with pytest.raises(ValueError, match="out cannot be used with resume"):
        posa.train(resume=out, steps=2048, out=tmp_path / "elsewhere")
    with pytest.raises(ValueError, match="overwrite cannot be used with resume"):
        posa.train(resume=out, steps=2048, overwrite=True)
    assert rows(posa.Run(out)) == [1.0, 2.0, 3.0, 4.0]
    # Settings equal to the run's are accepted.
    assert rows(posa.train(resume=out, steps=1280, estimator="ppo", envs=2)) == [1.0, 2.0, 3.0,
                                                                                 4.0, 5.0]


def test_resume_redoes_an_evaluation_a_crash_cut_off(tmp_path):
    out = tmp_path / "run"
    # 5 iterations, evaluated at 2, 4 and the last, 5.
    posa.train("Quadratic-m4-k2", steps=1280, out=out, seed=3, eval_every=2, eval_episodes=2,
               **SMALL)
    full = (out / "eval.csv").read_text()
    assert "\n5,1280," in full
    for keep in (len(full) - 10, full.rindex("5,1280,")):
        (out / "eval.csv").write_text(full[:keep])
        posa.train(resume=out)
        assert (out / "eval.csv").read_text() == full


def test_a_run_of_a_python_environment_loads_without_it(tmp_path):
    out = tmp_path / "bandit"
    posa.train(Bandit(), steps=512, out=out, **SMALL)
    policy = posa.load(out)  # acting needs only the networks and the statistics
    actions = policy.act(np.zeros((3, 2)))
    assert actions.shape == (3, 2) and np.all(np.abs(actions) <= 1.0)
    # Episodes need the environment: the error says how to give it.
    with pytest.raises(ValueError, match=r"posa.load\(DIR, env="):
        policy.evaluate(episodes=2)
    for env in (Bandit, Bandit(), lambda: Bandit()):
        result = posa.load(out, env=env).evaluate(episodes=2, deterministic=True)
        assert result["episodes"] == 2 and result["mean"] <= 0.0
    # Resuming needs it again too, and says so.
    with pytest.raises(ValueError, match=r"posa.train\(resume=DIR, env="):
        posa.train(resume=out, steps=1024)
    assert rows(posa.train(Bandit, resume=out, steps=1024)) == [1.0, 2.0, 3.0, 4.0]


def test_a_class_is_a_factory_of_environments(tmp_path):
    run = posa.train(Bandit, steps=512, out=tmp_path / "class", **SMALL)
    assert run.config["env"] == "Bandit"
    assert rows(run) == [1.0, 2.0]


def test_an_environment_that_cannot_be_copied_trains_from_a_factory(tmp_path):
    # One environment: the object itself, no copy; it trains and cannot resume.
    one = dict(SMALL, envs=1)
    posa.train(Unpicklable(), steps=512, out=tmp_path / "one", **one)
    with pytest.raises(ValueError, match="could not be pickled .* so its run cannot resume"):
        posa.train(Unpicklable, resume=tmp_path / "one", steps=1024)
    # Two: the copy fails, naming the cure.
    with pytest.raises(TypeError, match=r"cannot be copied .* pass a factory instead, such as its "
                                        r"class \(env=Unpicklable\)"):
        posa.train(Unpicklable(), steps=512, out=tmp_path / "two", **SMALL)
    run = posa.train(Unpicklable, steps=512, out=tmp_path / "factory", eval_every=1,
                     eval_episodes=1, **SMALL)
    assert rows(run) == [1.0, 2.0]


def test_errors_of_a_python_environment_blame_what_it_returned(tmp_path):
    class NanObservation(Bandit):
        def step(self, action):
            return np.array([np.nan, 0.0]), 0.0, False, False, {}

    class TextReward(Bandit):
        def step(self, action):
            return np.zeros(2), "1.0", True, False, {}

    class TextFlag(Bandit):
        def step(self, action):
            return np.zeros(2), 0.0, "yes", False, {}

    with pytest.raises(RuntimeError, match=r"NanObservation \(environment 0\) returned a "
                                           r"non-finite observation\[0\] \(nan\) from step\(\)"):
        posa.train(NanObservation(), steps=512, out=tmp_path / "nan", **SMALL)
    with pytest.raises(RuntimeError, match="step\\(\\) returned a reward of type str, expected a "
                                           "number"):
        posa.train(TextReward(), steps=512, out=tmp_path / "reward", **SMALL)
    with pytest.raises(RuntimeError, match="step\\(\\) returned terminated of type str, expected "
                                           "a bool"):
        posa.train(TextFlag(), steps=512, out=tmp_path / "flag", **SMALL)
    # numpy's numbers and flags are taken.
    class NumpyTypes(Bandit):
        def step(self, action):
            return np.zeros(2), np.float32(-1.0), np.bool_(True), np.False_, {}

    run = posa.train(NumpyTypes(), steps=512, out=tmp_path / "numpy", **SMALL)
    assert np.all(run.progress["episode_return_mean"] == -1.0)


def test_limits_hold_in_python_too():
    with pytest.raises(ValueError, match="num_envs must be 1..4096, got 100000"):
        posa.make_vec("Hopper-v4", 100000)
    with pytest.raises(ValueError, match="holds 4096 copies of its task in all"):
        posa.make("64x-64x-Quadratic-m4-k2")
    assert posa.make("8x-8x-Quadratic-m4-k2").action_space.shape == (256,)
