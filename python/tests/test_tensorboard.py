"""posa train --tensorboard: the event file read back by tfevents.py, a
reader of its own written from the format's description."""

import csv
import glob
import json
import os
import shutil

import numpy as np
import pytest

import tfevents


def test_crc32c_check_value():
    assert tfevents.crc32c(b"123456789") == 0xE3069283


def test_every_progress_and_evaluation_value_is_in_the_event_file(tmp_path, posa_cli):
    out = tmp_path / "run"
    done = posa_cli("train", "--env", "Quadratic-m4-k2", "--envs", 2, "--steps-per-iteration", 256,
                    "--minibatches", 4, "--epochs", 2, "--steps", 1024, "--eval-every", 2,
                    "--eval-episodes", 2, "--tensorboard", "true", "--quiet", "--out", out)
    assert done.returncode == 0, done.stderr
    (path,) = glob.glob(str(out / "tb" / "events.out.tfevents.*"))
    events = tfevents.events(path)
    assert events[0]["file_version"] == "brain.Event:2"
    text = [e for e in events if "config" in e["values"]]
    assert len(text) == 1 and text[0]["plugins"]["config"] == "text"
    config = json.loads(text[0]["values"]["config"].replace("\n    ", "\n"))
    assert config["env"] == "Quadratic-m4-k2" and config["tensorboard"] is True
    scalars = {}
    for e in events:
        for tag, value in e["values"].items():
            if isinstance(value, float):
                scalars.setdefault(tag, {})[e["step"]] = value
    for table in ("progress.csv", "eval.csv"):
        with open(out / table, newline="") as f:
            rows = list(csv.DictReader(f))
        assert rows
        for row in rows:
            step = int(row["total_steps"])
            for column, text_value in row.items():
                try:
                    value = float(text_value)
                except ValueError:
                    continue  # the partition column
                if not np.isfinite(value):
                    assert step not in scalars.get(column, {})
                    continue
                assert scalars[column][step] == pytest.approx(np.float32(value), rel=1e-6), column


def test_a_truncated_last_record_is_skipped(tmp_path, posa_cli):
    out = tmp_path / "run"
    done = posa_cli("train", "--env", "Quadratic-m4-k2", "--envs", 2, "--steps-per-iteration", 256,
                    "--minibatches", 4, "--epochs", 2, "--steps", 512, "--tensorboard", "true",
                    "--quiet", "--out", out)
    assert done.returncode == 0, done.stderr
    (path,) = glob.glob(str(out / "tb" / "events.out.tfevents.*"))
    whole = tfevents.records(path)
    cut = tmp_path / "cut"
    shutil.copy(path, cut)
    with open(cut, "r+b") as f:
        f.truncate(os.path.getsize(path) - 7)
    assert tfevents.records(cut) == whole[:-1]
    with open(cut, "r+b") as f:  # a flipped byte is not skipped: it is an error
        f.seek(20)
        b = f.read(1)
        f.seek(20)
        f.write(bytes([b[0] ^ 0xFF]))
    with pytest.raises(ValueError, match="CRC"):
        tfevents.records(cut)
