"""posa.make: Gymnasium's Env methods and semantics on posa's tasks."""

import numpy as np
import pytest

import posa
from posa import _posa


def test_spaces_shapes_and_dtypes():
    env = posa.make("Hopper-v4")
    assert env.observation_space.shape == (11,)
    assert env.observation_space.dtype == np.float64
    assert env.action_space.shape == (3,)
    assert env.action_space.dtype == np.float32
    np.testing.assert_array_equal(env.action_space.low, -1.0)
    np.testing.assert_array_equal(env.action_space.high, 1.0)
    obs, info = env.reset(seed=1)
    assert obs.shape == (11,) and obs.dtype == np.float64
    assert info == {"episode_seed": 1}
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert obs.shape == (11,) and isinstance(reward, float)
    assert isinstance(terminated, bool) and isinstance(truncated, bool)
    assert info == {"elapsed_steps": 1}
    assert env.id == "Hopper-v4" and env.horizon == 1000


def test_action_space_samples_within_bounds_and_seeds():
    space = posa.make("Ant-v4").action_space
    space.seed(7)
    a = np.array([space.sample() for _ in range(100)])
    assert np.all(a >= space.low) and np.all(a <= space.high) and a.dtype == np.float32
    space.seed(7)
    np.testing.assert_array_equal(a[0], space.sample())
    assert space.contains(a[0]) and not space.contains(a[0] + 3)


def rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        out.append(np.append(obs, reward))
        if terminated or truncated:
            break
    return out


def test_same_seed_same_trajectory_as_the_cpp_environment():
    actions = np.random.default_rng(0).uniform(-1, 1, size=(50, 3))
    a = rollout(posa.make("Hopper-v4"), 11, actions)
    b = rollout(posa.make("Hopper-v4"), 11, actions)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    # The episode of seed 11 is the C++ environment's reset(11).
    cpp = _posa.Env("Hopper-v4", {})
    np.testing.assert_array_equal(cpp.reset(11), a[0])
    obs, reward, _, _ = cpp.step(actions[0])
    np.testing.assert_array_equal(np.append(obs, reward), a[1])
    # Another seed, another start.
    assert not np.array_equal(rollout(posa.make("Hopper-v4"), 12, actions)[0], a[0])


def test_reset_without_seed_continues_the_seeded_sequence():
    e1, e2 = posa.make("Quadratic-m4-k2"), posa.make("Quadratic-m4-k2")
    e1.reset(seed=5)
    e2.reset(seed=5)
    np.testing.assert_array_equal(e1.reset()[0], e2.reset()[0])


def test_truncation_at_the_horizon_and_step_after_the_end():
    env = posa.make("Quadratic-m4-k2", horizon=20)
    env.reset(seed=0)
    for t in range(1, 21):
        _, _, terminated, truncated, info = env.step(np.zeros(4))
        assert not terminated
        assert truncated == (t == 20)
        assert info["elapsed_steps"] == t
    with pytest.raises(ValueError, match="call reset"):
        env.step(np.zeros(4))


def test_true_partition():
    env = posa.make("Quadratic-m6-k2")
    blocks = env.true_partition
    assert sorted(d for b in blocks for d in b) == list(range(6)) and len(blocks) == 2
    assert posa.make("Hopper-v4").true_partition is None


def test_task_options_are_keywords():
    env = posa.make("Hopper-v4", frame_skip=2, terminate_when_unhealthy=False)
    assert env.options == {"frame_skip": 2, "terminate_when_unhealthy": False}
    env.reset(seed=0)
    for _ in range(200):  # never terminates
        assert not env.step(env.action_space.sample())[2]


@pytest.mark.parametrize("action, message", [
    (np.zeros(4), r"action has shape \(4,\), expected \(3,\)"),
    (np.zeros((1, 3)), r"action has shape \(1, 3\), expected \(3,\)"),
    (np.array([0.0, np.nan, 0.0]), "non-finite value at flat index 1"),
    (np.array([0.0, 0.0, np.inf]), "non-finite value at flat index 2"),
    (np.array(["a", "b", "c"]), "has dtype <U1, not a real number type"),
    (np.array([1j, 0, 0]), "has dtype complex128, not a real number type"),
])
def test_bad_actions_raise_with_their_message(action, message):
    env = posa.make("Hopper-v4")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_float32_and_integer_actions_are_accepted():
    env = posa.make("Hopper-v4")
    env.reset(seed=0)
    env.step(np.zeros(3, dtype=np.float32))
    env.step([0, 0, 0])


def test_errors_of_ids_options_and_closed_environments():
    with pytest.raises(ValueError, match="unknown environment 'NoSuch-v0'"):
        posa.make("NoSuch-v0")
    with pytest.raises(ValueError, match="frame_skip must be a positive integer, got '0'"):
        posa.make("Hopper-v4", frame_skip=0)
    env = posa.make("Hopper-v4")
    env.close()
    assert env.closed
    with pytest.raises(ValueError, match="closed"):
        env.reset(seed=0)
    with pytest.raises(ValueError, match="reset takes no options"):
        posa.make("Hopper-v4").reset(options={"x": 1})
    with pytest.raises(ValueError, match="before reset"):
        posa.make("Hopper-v4").step(np.zeros(3))


def test_list_envs():
    ids = [e["id"] for e in posa.list_envs()]
    assert "Hopper-v4" in ids and "Quadratic-m6-k2" in ids
    assert all(e["source"] == "posa" for e in posa.list_envs() if e["id"] == "Hopper-v4")
