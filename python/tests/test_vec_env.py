"""posa.make_vec: the C++ VecEnv in numpy batches, same-step autoreset."""

import numpy as np
import pytest

import posa


def random_actions(vec, steps, seed=0):
    rng = np.random.default_rng(seed)
    low, high = vec.single_action_space.low, vec.single_action_space.high
    return rng.uniform(low, high, size=(steps, vec.num_envs, low.shape[0]))


def play(vec, actions):
    out = [vec.reset(seed=3)[0]]
    for a in actions:
        obs, rewards, terminated, truncated, info = vec.step(a)
        out += [obs, rewards, terminated, truncated, info["final_obs"]]
    return out


def test_shapes_and_dtypes():
    vec = posa.make_vec("Hopper-v4", 4, seed=1)
    obs, info = vec.reset()
    assert obs.shape == (4, 11) and obs.dtype == np.float64 and info == {}
    obs, rewards, terminated, truncated, info = vec.step(np.zeros((4, 3), dtype=np.float32))
    assert obs.shape == (4, 11) and rewards.shape == (4,) and rewards.dtype == np.float64
    assert terminated.dtype == np.bool_ and truncated.shape == (4,)
    assert info["final_obs"].shape == (4, 11) and info["_final_obs"].dtype == np.bool_
    assert vec.single_action_space.shape == (3,) and vec.action_space.shape == (4, 3)
    assert vec.metadata["autoreset_mode"] == "same-step"


def test_same_seed_same_batches_whatever_the_thread_count():
    actions = random_actions(posa.make_vec("Hopper-v4", 4), 60)
    a = play(posa.make_vec("Hopper-v4", 4, threads=1), actions)
    b = play(posa.make_vec("Hopper-v4", 4, threads=2), actions)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_same_step_autoreset_keeps_the_final_observation():
    vec = posa.make_vec("Hopper-v4", 4, seed=2)
    vec.reset()
    seen_done = False
    for a in random_actions(vec, 200):
        obs, _, terminated, truncated, info = vec.step(a)
        done = terminated | truncated
        np.testing.assert_array_equal(info["_final_obs"], done)
        assert np.all(np.isnan(info["final_obs"][~done]))
        assert np.all(np.isfinite(info["final_obs"][done]))
        # obs already holds the next episode's first observation.
        if done.any():
            seen_done = True
            assert not np.array_equal(obs[done], info["final_obs"][done])
    assert seen_done


def test_errors():
    vec = posa.make_vec("Hopper-v4", 2)
    with pytest.raises(ValueError, match=r"actions have shape \(3, 3\), expected \(2, 3\)"):
        vec.step(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="non-finite value at flat index 4"):
        vec.step(np.array([[0, 0, 0], [0, np.nan, 0]]))
    with pytest.raises(ValueError, match="'next-step' is not offered"):
        posa.make_vec("Hopper-v4", 2, autoreset_mode="next-step")
    with pytest.raises(ValueError, match=r"num_envs must be 1\.\.4096, got 0"):
        posa.make_vec("Hopper-v4", 0)
    vec.close()
    with pytest.raises(ValueError, match="closed"):
        vec.step(np.zeros((2, 3)))
