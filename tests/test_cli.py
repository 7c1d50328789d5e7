"""The command line: a headless run prints its summary; bad input is one line, exit 2, nothing written."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from qbot_lab.cli import main
from qbot_lab.runs import load_run


def test_simulate_writes_a_run_and_prints_a_summary(tmp_path, capsys):
    out = tmp_path / "run.npz"
    assert main(["simulate", "--seed", "3", "--duration", "50", "--out", str(out)]) == 0
    run = load_run(out)
    assert run.t.shape == (501,) and run.v.shape == (3, 501) and run.label == "none"
    text = capsys.readouterr().out
    assert "qbot3" in text and "closest approach" in text and len(text.splitlines()) < 25


@pytest.mark.parametrize(
    "args, message",
    [
        (["--duration", "-1"], "--duration"),
        (["--seed", "x"], "--seed"),
        (["--fault", "gremlins"], "--fault"),
        (["--robot", "MISSING"], "missing MJCF file"),
        (["--robot", "BROKEN"], "cannot parse MJCF"),
        (["--config", "BADKEY"], "unknown configuration key"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, message):
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody>")
    badkey = tmp_path / "bad.toml"
    badkey.write_text("[sim]\nlength = 3\n")
    args = [{"MISSING": str(tmp_path / "none.xml"), "BROKEN": str(broken), "BADKEY": str(badkey)}.get(a, a)
            for a in args]
    out = tmp_path / "run.npz"
    result = subprocess.run([sys.executable, "-m", "qbot_lab", "simulate", *args, "--out", str(out)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert "Traceback" not in result.stderr
    assert not out.exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write into read-only folders")
def test_unwritable_output_folder(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    assert main(["simulate", "--duration", "1", "--out", str(folder / "r.npz")]) == 2


def test_write_failure_is_one_line_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    import tempfile

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    assert main(["simulate", "--duration", "1", "--out", str(tmp_path / "r.npz")]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_missing_output_folder_is_refused_before_simulating(tmp_path, capsys):
    assert main(["simulate", "--duration", "1", "--out", str(tmp_path / "no" / "r.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_output_that_is_a_folder_is_refused(tmp_path, capsys):
    assert main(["simulate", "--duration", "1", "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_failed_run_keeps_an_existing_output(tmp_path):
    out = tmp_path / "run.npz"
    assert main(["simulate", "--duration", "1", "--out", str(out)]) == 0
    before = out.read_bytes()
    assert main(["simulate", "--duration", "1", "--robot", str(tmp_path / "none.xml"), "--out", str(out)]) == 2
    assert out.read_bytes() == before
    assert np.array_equal(load_run(out).t, np.arange(11) * 0.1)


def test_cav_dataset_takes_a_run_length(tmp_path, capsys):
    from qbot_lab.data.dataset import Dataset

    assert main(["cav", "dataset", "--per-class", "1", "--classes", "fdi", "--duration", "20",
                 "--out", str(tmp_path / "d")]) == 0
    (run,) = list(Dataset(tmp_path / "d"))
    assert run.samples == 201 and run.meta["config"]["sim"]["duration"] == 20.0
    with pytest.raises(SystemExit):
        main(["cav", "dataset", "--per-class", "1", "--duration", "-5", "--out", str(tmp_path / "e")])
    assert "--duration: must be a positive number of seconds" in capsys.readouterr().err
    assert not (tmp_path / "e").exists()
