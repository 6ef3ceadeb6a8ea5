"""Policy.record and Policy.frames: the videos and frames posa record draws."""

import numpy as np
import pytest

import posa

SMALL = dict(envs=2, steps_per_iteration=256, minibatches=4, epochs=1)


@pytest.fixture(scope="module")
def hopper(tmp_path_factory):
    return posa.train("Hopper-v4", steps=256, out=tmp_path_factory.mktemp("hop") / "run", **SMALL)


def test_frames_are_the_recorded_video(hopper, tmp_path, posa_cli):
    policy = hopper.load()
    frames, info = policy.frames(size="64x48", max_steps=12, deterministic=True)
    assert frames.dtype == np.uint8 and frames.shape == (info["frames"], 48, 64, 3)
    assert info["frames"] == min(info["lengths"][0], 12) // info["stride"] + 1
    assert frames.reshape(len(frames), -1).std(axis=1).min() > 10  # not blank
    again, _ = policy.frames(size="64x48", max_steps=12, deterministic=True)
    assert np.array_equal(frames, again)
    out = tmp_path / "a.gif"
    recorded = policy.record(out, size="64x48", max_steps=12, deterministic=True)
    assert out.read_bytes()[:6] == b"GIF89a"
    assert recorded["frames"] == info["frames"] and recorded["returns"] == info["returns"]
    cli = posa_cli("record", "--run", hopper.dir, "--out", tmp_path / "b.gif", "--size", "64x48",
                   "--max-steps", 12, "--deterministic")
    assert cli.returncode == 0, cli.stderr
    assert (tmp_path / "b.gif").read_bytes() == out.read_bytes()


def test_bad_record_settings_raise_value_errors(hopper, tmp_path):
    policy = hopper.load()
    with pytest.raises(ValueError, match="size must be WIDTHxHEIGHT"):
        policy.frames(size="big")
    with pytest.raises(ValueError, match="must end in .mp4 or .gif"):
        policy.record(tmp_path / "a.avi")
    with pytest.raises(ValueError, match="no camera 'top'"):
        policy.frames(camera="top")
