"""Datasets: reproducible whatever the workers or engine, resumable after a kill, checksummed, refused early."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from qbot_lab.cli import main
from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import DaskExecutor, InlineExecutor
from qbot_lab.errors import RunFileError

ARGS = ["--per-class", "3", "--seed", "7", "--duration", "5"]


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "ds"
    assert main(["dataset", *ARGS, "--workers", "1", "--out", str(out)]) == 0
    return out


def test_manifest_lists_every_run_with_label_seed_fault_and_checksum(reference):
    manifest = json.loads((reference / "manifest.json").read_text())
    assert manifest["schema_version"] == 1 and manifest["classes"] == ["motor", "fdi", "delay"]
    assert manifest["config"]["sim"]["duration"] == 5.0
    runs = manifest["runs"]
    assert [r["label"] for r in runs] == ["motor"] * 3 + ["fdi"] * 3 + ["delay"] * 3
    assert len({r["seed"] for r in runs}) == 9
    assert all(len(r["sha256"]) == 64 and r["fault"]["name"] == r["label"] for r in runs)
    assert all("location" in r["fault"] for r in runs)
    dataset = Dataset(reference)
    dataset.verify()
    run = dataset.run(4)
    assert run.label == "fdi" and run.meta["seed"] == runs[4]["seed"]


@pytest.mark.slow
def test_two_workers_give_the_same_bits(reference, tmp_path):
    out = tmp_path / "ds"
    assert main(["dataset", *ARGS, "--workers", "2", "--chunk-size", "2", "--out", str(out)]) == 0
    assert _files(out) == _files(reference)


@pytest.mark.slow
def test_dask_cluster_gives_the_same_bits(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        out = tmp_path / "ds"
        code = main(["dataset", *ARGS, "--executor", "dask", "--scheduler", cluster.scheduler_address,
                     "--chunk-size", "2", "--out", str(out)])
        assert code == 0
    assert _files(out) == _files(reference)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_generation_resumes_to_the_same_dataset(reference, tmp_path, sig):
    out = tmp_path / "ds"
    command = [sys.executable, "-m", "qbot_lab", "dataset", *ARGS, "--workers", "1", "--chunk-size", "1",
               "--out", str(out)]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    progress = out / ".progress.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if progress.exists() and len(progress.read_text().splitlines()) >= 2:
            break
        time.sleep(0.01)
    proc.send_signal(sig)
    proc.wait(timeout=60)
    assert proc.returncode != 0, "killed midway"
    assert not (out / "manifest.json").exists()
    finished = len(progress.read_text().splitlines())
    assert 2 <= finished < 9
    assert subprocess.run(command, capture_output=True, timeout=120).returncode == 0
    assert _files(out) == _files(reference), "every run present once, the same bits, no leftovers"


def test_an_edited_or_truncated_run_is_named(reference, tmp_path):
    import shutil

    out = tmp_path / "ds"
    shutil.copytree(reference, out)
    victim = out / "runs" / "fdi-00001.npz"
    victim.write_bytes(victim.read_bytes()[:-10])
    with pytest.raises(RunFileError, match="fdi-00001.npz"):
        Dataset(out).run(4)
    assert main(["verify", str(out)]) == 2


def test_resuming_with_other_settings_is_refused(reference, capsys):
    assert main(["dataset", "--per-class", "4", "--seed", "7", "--duration", "5", "--out", str(reference)]) == 2
    assert "different dataset" in capsys.readouterr().err


def test_a_complete_dataset_is_left_as_it_is(reference):
    before = _files(reference)
    assert main(["dataset", *ARGS, "--out", str(reference)]) == 0
    assert _files(reference) == before


def test_a_finished_dataset_of_the_same_spec_is_reused_not_simulated(reference, tmp_path):
    spec = DatasetSpec(Dataset(reference).config, per_class=3, seed=7)  # the reference's (ARGS)

    class Refusing(InlineExecutor):
        def map_unordered(self, *args, **kwargs):
            raise AssertionError("a reused dataset was simulated")

    generate(tmp_path / "again", spec, Refusing(), reuse=reference)
    assert _files(tmp_path / "again") == _files(reference)
    other = DatasetSpec(spec.config, classes=spec.classes, per_class=1, seed=spec.seed)
    generate(tmp_path / "smaller", other, reuse=reference)  # another spec: simulated, not linked
    assert len(Dataset(tmp_path / "smaller")) == len(spec.classes)


@pytest.mark.parametrize(
    "toml, extra, message",
    [
        ("", ["--classes", "motor,gremlins"], "unknown fault 'gremlins'"),
        ("[fault.motor]\namplitude = -0.1\n", [], "fault.motor.amplitude must not be negative"),
        ("[fault.fdi]\namplitude = nan\n", [], "fault.fdi.amplitude must be finite"),
        ("[fault.delay]\ndelay = [1.0, 60.0]\n", [], "not shorter than the"),
        ("[fault]\nfrequency = [1.0, 0.02]\n", [], "fault.frequency is reversed"),
        ("[channel]\nlatencyy = 0.1\n", [], "unknown configuration key channel.'latencyy'"),
        ("", ["--per-class", "0"], "--per-class must be at least 1"),
        ("", ["--workers", "0"], "--workers must be at least 1"),
    ],
)
def test_bad_configuration_is_refused_before_any_work(tmp_path, toml, extra, message):
    config = tmp_path / "c.toml"
    config.write_text(toml)
    out = tmp_path / "ds"
    args = ["--per-class", "2", "--duration", "5", *extra]
    result = subprocess.run([sys.executable, "-m", "qbot_lab", "dataset", *args, "--config", str(config),
                             "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert not out.exists()


def test_the_api_takes_any_executor(tmp_path):
    from qbot_lab.sim.config import ExperimentConfig

    spec = DatasetSpec(ExperimentConfig().replace(sim={"duration": 2.0}), classes=("none",), per_class=2, seed=1)
    generate(tmp_path / "ds", spec, InlineExecutor())
    assert Dataset(tmp_path / "ds").labels == ["none", "none"]
    assert DaskExecutor(None, 2).address is None
