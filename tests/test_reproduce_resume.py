"""An interrupted reproduction resumes at its first unfinished stage, on another number of workers, with the same
tables (a tiny scale: 30 training runs per class, networks of 16 x 16); the robustness suite, whose one seed's
reproduction is the whole one the resumed one is compared with."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from qbot_lab import cli
from qbot_lab.diagnosis.models import load_model
from qbot_lab.diagnosis.scoring import decide
from qbot_lab.diagnosis.training.config import TrainingConfig
from qbot_lab.errors import QbotLabError
from qbot_lab.study.reproduce import Scale, reproduce
from qbot_lab.study.robustness import robustness

pytestmark = pytest.mark.slow  # the fast tier (pytest -m "not slow") leaves these out

TINY = Scale("tiny", train_per_class=30, test_per_class=2, switching_segment=15.0,
             training=TrainingConfig(hidden=(16, 16), d0_epochs=1, dagger_epochs=1, rollouts=3, retrain_epochs=1,
                                     validation_per_class=1, stride=5, search_per_class=10),
             lab_rollouts=True)
#: A small suite: the lab tier (shared by the three axes), one harsher lab tier, weaker faults, a lossier radio.
SUITE = {"lab.scale": (1.0, 2.0), "fault.scale": (1.0, 0.5), "channel.scale": (1.0, 10.0)}


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    out = tmp_path_factory.mktemp("suite")
    return out, robustness(out, [0], TINY, per_class=2, seed=3, workers=1, suite=SUITE)


def test_interrupted_reproduction_resumes_with_the_same_table_on_two_workers(suite, tmp_path, monkeypatch):
    whole = json.loads((suite[0] / "seed_0" / "results.json").read_text())
    out = tmp_path / "again"

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("qbot_lab.study.switching.switching_experiment", interrupted)
    with pytest.raises(KeyboardInterrupt):  # its datasets linked from the whole one's
        reproduce(out, TINY, seed=0, workers=2, datasets_from=suite[0] / "seed_0")
    done = json.loads((out / "stages.json").read_text())["done"]
    assert list(done) == ["train_data", "test_data", "lab_data", "model", "model_lab", "evaluation"]
    kept = {p: p.stat().st_mtime_ns for p in (out / "data/train/manifest.json", out / "model/dagger.pt",
                                              out / "evaluation.json")}
    monkeypatch.undo()
    again = reproduce(out, TINY, seed=0, workers=2)
    assert {p: p.stat().st_mtime_ns for p in kept} == kept  # finished stages were not redone
    assert (out / "table2.md").read_text() == (suite[0] / "seed_0" / "table2.md").read_text()
    assert again["protocols"] == whole["protocols"] and again["switching"] == whole["switching"]


def test_a_reproduction_on_a_local_dask_cluster_gives_the_same_tables(suite, tmp_path):
    pytest.importorskip("distributed")
    whole = json.loads((suite[0] / "seed_0" / "results.json").read_text())
    # the datasets linked (their Dask path is test_dataset's): the training's rollouts and validation runs on it,
    # the design-rollout model alone (the lab-rollout one trains the same way)
    again = reproduce(tmp_path / "dask", replace(TINY, lab_rollouts=False), seed=0, workers=2,
                      datasets_from=suite[0] / "seed_0", executor="dask")
    for name, entry in whole["protocols"].items():
        assert again["protocols"][name]["methods"] == entry["methods"], name
        assert again["protocols"][name]["table2"] == entry["table2"], name
    assert again["switching"] == whole["switching"]


def test_the_lab_rollout_model_is_left_out_and_added_later(suite, tmp_path):
    out = tmp_path / "paper_protocol"
    protocol_alone = replace(TINY, lab_rollouts=False)  # as the paper scale: the lab-rollout model when asked
    alone = reproduce(out, protocol_alone, seed=0, workers=2, datasets_from=suite[0] / "seed_0")
    linked = suite[0] / "seed_0" / "data" / "train" / "manifest.json"
    assert (out / "data" / "train" / "manifest.json").stat().st_ino == linked.stat().st_ino  # not simulated
    assert list(json.loads((out / "stages.json").read_text())["done"]) == [
        "train_data", "test_data", "lab_data", "model", "evaluation", "switching", "report"]
    assert not (out / "model_lab").exists() and "dagger_lab_rollouts" not in alone
    assert all("dagger_lab" not in entry for entry in alone["protocols"].values())
    assert "lab-rollout" not in (out / "table2.md").read_text().lower()
    kept = {p: p.stat().st_mtime_ns for p in (out / "data/train/manifest.json", out / "model/dagger.pt")}
    both = reproduce(out, protocol_alone, seed=0, workers=2, lab_rollouts=True)  # the same folder, now with it
    assert {p: p.stat().st_mtime_ns for p in kept} == kept
    assert (out / "model_lab" / "dagger.pt").is_file() and (out / "figures" / "dagger_lab_rollouts.png").is_file()
    assert json.loads((out / "model_lab" / "log.json").read_text())["settings"]["rollout_tier"] == "lab"
    for name, entry in both["protocols"].items():
        assert entry["methods"] == alone["protocols"][name]["methods"]
        assert set(entry["dagger_lab"]) == {"novice_d0", "dagger"}
    assert both["dagger"] == alone["dagger"] and len(both["dagger_lab_rollouts"]) == len(both["dagger"])


def test_the_robustness_suite_scores_each_seeds_models_on_shared_points(suite, monkeypatch):
    out, result = suite
    assert result["complete"] and result["seeds_done"] == [0]
    where = result["where"]
    assert where["lab.scale"][0] == where["fault.scale"][0] == where["channel.scale"][0]  # the lab tier once
    assert len(result["points"]) == 4 and len({p["dataset_seed"] for p in result["points"]}) == 4
    from qbot_lab.data.dataset import Dataset

    lab = list(Dataset(out / "points" / f"{where['lab.scale'][0]:02d}"))
    model = load_model(out / "seed_0" / "model_lab")
    truth = [r.label for r in lab]
    correct = sum(decide(model["dagger"].run_scores(r), model.classes_) == t for r, t in zip(lab, truth))
    scored = result["scores"]["0"][where["lab.scale"][0]]
    assert scored["dagger_lab"]["accuracy"] == correct / len(lab)
    block = result["summary"]["channel.scale"]
    for k in range(2):
        gap = (result["scores"]["0"][where["channel.scale"][k]]["dagger"]["accuracy"]
               - result["scores"]["0"][where["channel.scale"][k]]["transmissibility_extended"]["accuracy"])
        assert block["gaps"]["dagger_minus_expert"]["mean"][k] == block["gaps"]["dagger_minus_expert"]["worst"][k]
        assert block["gaps"]["dagger_minus_expert"]["mean"][k] == pytest.approx(gap)
    reproduced = json.loads((out / "seed_0" / "results.json").read_text())["protocols"]
    assert result["table2"]["0"]["paper"]["dagger"] == reproduced["paper"]["methods"]["dagger"]["accuracy"]
    assert (out / "robustness.png").stat().st_size > 10_000

    def again(*args, **kwargs):
        raise AssertionError("a finished seed was reproduced again")

    monkeypatch.setattr("qbot_lab.study.reproduce.reproduce", again)
    assert robustness(out, [0], TINY, per_class=2, seed=3, workers=1, suite=SUITE)["scores"] == result["scores"]
    saved = json.loads((out / "robustness.json").read_text())  # a suite begun before training.lr_decay existed:
    del saved["asked"]["scale"]["training"]["lr_decay"]  # it ran at the default, as TINY asks, so it resumes
    (out / "robustness.json").write_text(json.dumps(saved))
    assert robustness(out, [0], TINY, per_class=2, seed=3, workers=1, suite=SUITE)["scores"] == result["scores"]
    with pytest.raises(QbotLabError, match="asked otherwise"):
        robustness(out, [0, 1], TINY, per_class=2, seed=3, workers=1, suite=SUITE)


@pytest.mark.paper  # two more reproductions: out of the default suite's 15 minutes (run with pytest -m paper)
def test_platoons_of_three_and_four_with_positions_sizes_times_and_a_slid_novice(suite, tmp_path):
    from qbot_lab.study.platoons import format_platoons, platoons

    (tmp_path / "earlier" / "N3").mkdir(parents=True)  # the suite's seed 0 is this study's N = 3 reproduction
    (tmp_path / "earlier" / "N3" / "seed_0").symlink_to(suite[0] / "seed_0")
    result = platoons(tmp_path / "sizes", [3, 4], [0], replace(TINY, lab_rollouts=False), workers=1,
                      reuse=tmp_path / "earlier")
    linked = tmp_path / "sizes" / "N3" / "seed_0" / "data" / "train" / "manifest.json"
    assert linked.stat().st_ino == (suite[0] / "seed_0" / "data" / "train" / "manifest.json").stat().st_ino
    assert result["summary"]["members"]["3"]["slid"]["onto"] == 4  # the three-robot novice along four robots
    assert 0.0 <= result["runs"]["3/0"]["slid"]["accuracy"] <= 1.0
    entry = result["summary"]["members"]["4"]
    cells = entry["positions"]["dagger"]
    assert {m for c in cells.values() for m in c} <= {"2", "3", "4"}
    assert {c: sum(m["total"] for m in v.values()) for c, v in cells.items()} == dict.fromkeys(
        ("motor", "fdi", "delay"), 2)
    assert entry["networks"] == 8 * 3  # per follower: three classes' and the detector's speed and yaw networks
    assert entry["novice_parameters"] > 0 and entry["step_ms"] > 0 and entry["train_s"] > 0
    assert "lines against N" in format_platoons(result) and (tmp_path / "sizes" / "platoons.png").is_file()
    stages = json.loads((tmp_path / "sizes" / "N4" / "seed_0" / "stages.json").read_text())
    assert stages["asked"]["experiment"]["platoon"]["robots"] == 4


@pytest.mark.parametrize("argv, message", [
    (["--seeds", ","], "--seeds needs at least one training seed"),
    (["--seeds", "0,x"], "'x' is not a whole number"),
    (["--lab-scales", "1,-1"], "lab.scale must not be negative"),
    (["--fault-scales", "nan"], "fault.scale"),
    (["--channel-scales", ""], "channel.scale needs at least one value"),
])
def test_bad_suite_settings_get_one_line_and_nothing_written(argv, message, tmp_path, capsys):
    assert cli.main(["robustness", *argv, "--out", str(tmp_path / "suite")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "suite").exists()
