"""Replicas of Table 2 and of the switching-fault experiment, end to end through ``reproduce``.

The default suite runs a reduced replica (60 training and 10 held-out runs per class of each tier, networks of
4 x 128, one DAgger epoch, no lab-rollout model) under both protocols (``paper``: trained on the design tier,
scored on the lab tier; ``same``: scored on the design tier); resuming, worker counts and the lab-rollout model
are checked on a tiny one (``test_reproduce_resume.py``). The paper-scale replica is behind the ``paper`` marker:
``python -m pytest -m paper`` (26-29 min on 2 cores: the paper's protocol alone, the paper scale's default).
"""

from __future__ import annotations

import json

import pytest

from qbot_lab import cli
from qbot_lab.diagnosis.baselines import BASELINES
from qbot_lab.diagnosis.training.config import TrainingConfig
from qbot_lab.study.reproduce import ReproductionError, Scale, reproduce, scale

# without the lab-rollout model, which the tiny reproductions of test_reproduce_resume.py train and score
REDUCED = Scale("reduced", train_per_class=60, test_per_class=10, switching_segment=40.0, ladder_per_class=2,
                training=TrainingConfig(hidden=(128,) * 4, d0_epochs=4, dagger_epochs=1, rollouts=6,
                                        retrain_epochs=1, validation_per_class=2, stride=3, search_per_class=40))
METHODS = ("transmissibility", "transmissibility_extended", "novice_d0", "dagger", *BASELINES)


@pytest.fixture(scope="module")
def replica(tmp_path_factory):
    out = tmp_path_factory.mktemp("replica") / "reduced"
    return out, reproduce(out, REDUCED, seed=0, workers=1)


def _assert_shape(methods, per_class):
    assert set(methods) == set(METHODS)
    for key, method in methods.items():
        assert {c: v["total"] for c, v in method["per_class"].items()} == dict.fromkeys(("motor", "fdi", "delay"),
                                                                                        per_class), key


def _assert_table2(methods, per_class, floor):
    _assert_shape(methods, per_class)
    ours = methods["dagger"]["accuracy"]
    assert ours >= floor
    assert methods["transmissibility_extended"]["accuracy"] >= floor
    # the paper's ordering: the online classifier is not behind any baseline (ties at 100 % happen here)
    for key in BASELINES:
        assert ours >= methods[key]["accuracy"], key


@pytest.mark.slow
def test_reduced_table2_replica(replica):
    out, results = replica
    protocols = results["protocols"]
    assert set(protocols) == {"paper", "same"} and results["protocol"] == "paper"
    # trained and scored on the design tier, the method and most baselines classify every run
    _assert_table2(protocols["same"]["methods"], per_class=10, floor=0.9)
    # the paper's protocol: the same classifiers on lab-tier runs; the top-level keys are its table
    _assert_shape(protocols["paper"]["methods"], per_class=10)
    assert results["methods"] == protocols["paper"]["methods"] and results["table2"] == protocols["paper"]["table2"]
    for entry in protocols.values():
        assert "dagger_lab" not in entry
    # the paper's single operator is near chance on this testbed (diagnosis/expert.py explains why)
    assert protocols["same"]["methods"]["transmissibility"]["accuracy"] < 0.8
    for name in ("results.json", "table2.md", "evaluation.json", "switching/switching_run.npz"):
        assert (out / name).is_file(), name
    # per position: the faults' members (2 and 3) with every run counted once, for the methods that locate
    positions = protocols["paper"]["methods"]["dagger"]["positions"]["cells"]
    assert {c: sum(m["total"] for m in v.values()) for c, v in positions.items()} == dict.fromkeys(
        ("motor", "fdi", "delay"), 10) and {m for v in positions.values() for m in v} == {"2", "3"}
    assert "positions" not in protocols["paper"]["methods"]["transmissibility"]  # the paper's operator: no member
    assert "### Per position" in (out / "table2.md").read_text()
    for name in ("fig8_estimates_d0", "fig9_estimates_dagger", "fig10_switching", "fig11_mean_norms",
                 "fig12_per_class", "confusions", "dagger", "transfer", "positions"):
        assert (out / "figures" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert len({results["seeds"][k] for k in ("train", "test", "lab")}) == 3
    assert set(results["versions"]) >= {"qbot_lab", "mujoco", "torch", "scikit-learn"}
    assert "115/120" in results["table2"]  # the paper's column is printed beside ours
    table = (out / "table2.md").read_text()
    assert table.index("Protocol `paper`") < table.index("Protocol `same`")


@pytest.mark.slow
def test_the_paper_protocol_scores_on_lab_tier_runs_and_trains_on_design_ones(replica):
    from qbot_lab.data.dataset import Dataset

    out, results = replica
    tiers = {name: Dataset(out / "data" / name).run(0).meta for name in ("train", "test", "lab")}
    assert "lab" in tiers["lab"] and "lab" not in tiers["train"] and "lab" not in tiers["test"]
    assert tiers["lab"]["config"]["channel"]["reference_link"] is True
    seeds = {name: {r.meta["seed"] for r in Dataset(out / "data" / name)} for name in ("train", "test", "lab")}
    assert not (seeds["train"] & seeds["lab"]) and not (seeds["test"] & seeds["lab"])
    # DAgger's rollouts: from the design tier
    assert json.loads((out / "model" / "log.json").read_text())["settings"]["rollout_tier"] == "design"


@pytest.mark.slow
def test_reduced_switching_replica(replica):
    _, results = replica
    segments = results["switching"]
    assert [s["class"] for s in segments] == ["motor", "fdi", "delay"]
    for segment in segments:
        assert segment["time_to_correct_s"] is not None, segment
        assert segment["correct_fraction"] >= 0.6, segment


@pytest.mark.slow
def test_a_ladder_is_added_to_a_finished_reproduction(replica, monkeypatch):
    out, results = replica
    monkeypatch.setattr("qbot_lab.study.sweep.LADDER", {"channel.loss": (0.0, 0.3)})
    kept = (out / "evaluation.json").stat().st_mtime_ns
    again = reproduce(out, REDUCED, seed=0, workers=1, ladder=True)
    assert (out / "evaluation.json").stat().st_mtime_ns == kept  # only the ladder and the report ran
    assert again["protocols"] == results["protocols"]
    sweep = again["ladder"]["axes"]["channel.loss"]
    assert sweep["values"] == [0.0, 0.3] and sweep["complete"] and sweep["question"] == "fixed"
    assert all(len(m["accuracy"]) == 2 for m in sweep["methods"].values())
    assert (out / "figures" / "ladder_channel.loss.png").is_file()
    assert again["ladder"]["wall_s"] > 0


@pytest.mark.slow
def test_detection_is_added_to_a_finished_reproduction(replica, monkeypatch):
    out, results = replica
    monkeypatch.setattr("qbot_lab.study.reproduce.DETECTION_HEALTHY", 2)  # 20 healthy held-out runs, not 50
    kept = (out / "evaluation.json").stat().st_mtime_ns
    again = reproduce(out, REDUCED, seed=0, workers=1, detection=True)
    assert (out / "evaluation.json").stat().st_mtime_ns == kept  # only the detection stage and the report ran
    assert again["protocols"]["paper"]["methods"] == results["protocols"]["paper"]["methods"]
    for name in ("paper", "same"):
        block = again["protocols"][name]["detection"]["dagger"]
        assert block["healthy_runs"] == 20 and block["fault_runs"] == 30
        assert block["four_class"]["classes"] == ["none", "motor", "fdi", "delay"]
        assert 0.0 <= block["roc"]["fdi"]["auc"] <= 1.0
        four = again["protocols"][name]["baselines_four_class"]  # the baselines learnt none from healthy runs
        assert set(four) == set(BASELINES) and all(b["total"] == 50 for b in four.values())
        assert all(b["per_class"]["none"]["total"] == 20 for b in four.values())
        adapted = again["protocols"][name]["detection_adapted"]  # on unlabelled runs of the scoring tier
        assert set(adapted) == set(again["protocols"][name]["detection"])
        assert adapted["dagger"]["healthy_runs"] == 20 and adapted["dagger"]["fault_runs"] == 30
    # the lab's healthy residuals are several times the design tier's (the expert's about ten times): adapted
    # there, every threshold rises
    paper = again["protocols"]["paper"]
    assert all(paper["detection_adapted"][m]["threshold"] > paper["detection"][m]["threshold"]
               for m in paper["detection"])
    expert = "transmissibility_extended"
    assert paper["detection_adapted"][expert]["threshold"] > 5 * paper["detection"][expert]["threshold"]
    table = (out / "table2.md").read_text()
    assert "### Detection" in table and "| Q-SVM |" in table.split("### Detection")[1]
    assert table.count("adapted to the scoring tier on unlabelled runs") == 2
    assert (out / "figures" / "detection_roc.png").is_file() and (out / "model" / "detection.json").is_file()


@pytest.mark.slow
def test_the_open_set_is_added_to_a_finished_reproduction(replica, monkeypatch):
    from qbot_lab.study import open_set, reproduce as stages

    out, results = replica
    # a reduced open set: one zoo class, 5 calibration and 5 commissioning runs per class (alpha 0.2 needs 4)
    monkeypatch.setattr(stages, "OPEN_SET_ALPHA", 0.2)
    monkeypatch.setattr(stages, "OPEN_SET_CALIBRATION", 20)
    monkeypatch.setattr(stages, "OPEN_SET_COMMISSION", 20)
    monkeypatch.setattr(open_set, "ZOO", ("random_speed",))
    again = reproduce(out, REDUCED, seed=0, workers=1, open_set=True)  # inline: no process pool to start
    assert again["protocols"]["paper"]["methods"] == results["protocols"]["paper"]["methods"]
    assert set(again["protocols"]["paper"]["open_set"]["rows"]) == {"training", "commissioned"}
    assert set(again["protocols"]["same"]["open_set"]["rows"]) == {"training"}
    same = again["protocols"]["same"]["open_set"]["rows"]["training"]
    assert set(same) == {"transmissibility_extended", "novice_d0", "dagger", *BASELINES}
    assert set(same["dagger"]["zoo"]) == {"random_speed"}
    # on the training tier a random speed on a link is answered unknown by the expert
    assert same["transmissibility_extended"]["zoo"]["random_speed"]["unknown"] >= 0.9
    assert "### Faults nobody trained for" in (out / "table2.md").read_text()
    assert (out / "figures" / "open_set_paper.png").is_file()


@pytest.mark.slow
def test_a_folder_of_another_reproduction_is_refused(replica, tmp_path):
    out, _ = replica
    with pytest.raises(ReproductionError, match="other settings"):
        reproduce(out, REDUCED, seed=1)
    (tmp_path / "stray.txt").write_text("mine")
    with pytest.raises(ReproductionError, match="not empty"):
        reproduce(tmp_path, REDUCED)
    with pytest.raises(ReproductionError, match="unknown scale"):
        scale("huge")


def test_cli_rejects_bad_input_in_one_line(tmp_path, capsys):
    assert cli.main(["reproduce", "--workers", "0", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--workers" in err[0]
    assert not (tmp_path / "r").exists()
    with pytest.raises(SystemExit) as exit_:
        cli.main(["reproduce", "--scale", "huge"])
    assert exit_.value.code == 2
    capsys.readouterr()
    (tmp_path / "file").write_text("not a folder")
    assert cli.main(["reproduce", "--out", str(tmp_path / "file" / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot create" in err[0]
    for members in ("2", "11"):
        assert cli.main(["reproduce", "--members", members, "--out", str(tmp_path / "m")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "3 to 10 members" in err[0] and not (tmp_path / "m").exists()
    assert cli.main(["reproduce", "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "s")]) == 2
    assert "--scheduler goes with --executor dask" in capsys.readouterr().err and not (tmp_path / "s").exists()


def test_presets_are_the_training_files():
    assert scale("quick").training.dagger_epochs == 4
    paper = scale("paper")
    assert (paper.train_per_class, paper.test_per_class) == (2000, 40)
    assert (paper.training.dagger_epochs, paper.training.rollouts) == (40, 100)
    assert not scale("quick").lab_rollouts and not paper.lab_rollouts, "the main model alone unless asked"


def test_cli_asks_for_the_lab_rollout_model_or_leaves_it_to_the_scale(tmp_path, monkeypatch):
    asked = []

    def recorded(*args, **kwargs):
        asked.append((args[1].name, kwargs["lab_rollouts"]))
        raise ReproductionError("recorded")

    monkeypatch.setattr("qbot_lab.study.reproduce.reproduce", recorded)
    for flags in ([], ["--lab-rollouts"], ["--no-lab-rollouts"]):
        assert cli.main(["reproduce", "--scale", "paper", "--out", str(tmp_path / "r"), *flags]) == 2
    assert asked == [("paper", None), ("paper", True), ("paper", False)]


@pytest.mark.slow
@pytest.mark.paper
def test_paper_scale_table2_replica(tmp_path_factory):
    results = reproduce(tmp_path_factory.mktemp("paper"), scale("paper"), seed=0, workers=2)
    _assert_table2(results["protocols"]["same"]["methods"], per_class=40, floor=0.958)
    _assert_shape(results["methods"], per_class=40)
    for segment in results["switching"]:
        assert segment["time_to_correct_s"] is not None, segment
