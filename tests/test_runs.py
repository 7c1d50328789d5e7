"""Run files: round trip, bit-identical bytes for one seed, and clear errors for bad files."""

from __future__ import annotations

import json
import os
import zipfile

import numpy as np
import pytest

from qbot_lab.errors import RunFileError
from qbot_lab.runs import load_run, save_run
from qbot_lab.sim.experiment import simulate


@pytest.fixture(scope="module")
def short_run(config):
    return simulate(config.replace(sim={"duration": 5.0}), [11])[0]


def test_round_trip(short_run, tmp_path):
    save_run(short_run, tmp_path / "r.npz")
    back = load_run(tmp_path / "r.npz")
    for name in ("t", "v", "yaw_rate", "v_ref", "v_des", "pose"):
        assert np.array_equal(getattr(back, name), getattr(short_run, name))
    assert back.label == short_run.label
    assert back.meta["seed"] == 11 and back.meta["schema_version"] == 1
    assert {"qbot_lab", "mujoco", "numpy"} <= set(back.meta["versions"])
    assert back.meta["config"]["sim"]["duration"] == 5.0


def test_same_seed_gives_identical_bytes(config, tmp_path):
    cfg = config.replace(sim={"duration": 5.0})
    for name in ("a", "b"):
        save_run(simulate(cfg, [11])[0], tmp_path / f"{name}.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()


def test_truncated_file_is_refused(short_run, tmp_path):
    path = tmp_path / "r.npz"
    save_run(short_run, path)
    path.write_bytes(path.read_bytes()[:500])
    with pytest.raises(RunFileError, match="corrupt or truncated"):
        load_run(path)


def test_missing_file_and_foreign_schema_are_refused(short_run, tmp_path):
    with pytest.raises(RunFileError, match="not found"):
        load_run(tmp_path / "none.npz")
    path = tmp_path / "old.npz"
    save_run(short_run, path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    meta["schema_version"] = 99
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    with pytest.raises(RunFileError, match="schema version 99"):
        load_run(path)


def test_object_arrays_are_never_unpickled(tmp_path):
    path = tmp_path / "evil.npz"
    np.savez(path, meta=np.array([{"a": 1}], dtype=object))
    with pytest.raises(RunFileError):
        load_run(path)


def test_a_failed_write_leaves_the_old_file(short_run, tmp_path, monkeypatch):
    path = tmp_path / "r.npz"
    save_run(short_run, path)
    before = path.read_bytes()

    def explode(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", explode)
    with pytest.raises(RunFileError, match="cannot write .*disk full"):
        save_run(short_run, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["r.npz"], "no temporary file left behind"
    assert zipfile.is_zipfile(path)
