"""Platoons of N: every fault class placeable at any follower or link ("all"), the scene's limit, and the
per-position scores of a run's class and member."""

from __future__ import annotations

import numpy as np
import pytest

from qbot_lab.cli import main
from qbot_lab.diagnosis.scoring import score_positions
from qbot_lab.errors import ConfigError
from qbot_lab.runs import fault_member
from qbot_lab.sim.config import MAX_ROBOTS, ExperimentConfig, experiment_config, with_members
from qbot_lab.sim.experiment import simulate
from qbot_lab.study.table2 import format_positions


def test_all_places_every_fault_class_at_every_follower_and_link():
    five = with_members(ExperimentConfig(), 5)
    assert five.platoon.robots == 5
    assert five.fault.motor.robots == five.fault.torque.robots == (2, 3, 4, 5)
    assert five.fault.fdi.links == five.fault.delay.links == five.fault.replay.links == (1, 2, 3, 4)
    assert with_members(ExperimentConfig(), 3) == ExperimentConfig()  # the paper's platoon: its placements
    toml = experiment_config({"platoon": {"robots": 4}, "fault": {"name": "fdi", "fdi": {"links": "all"}}})
    assert toml.fault.fdi.links == (1, 2, 3) and toml.fault.motor.robots == (2, 3)


def test_a_drawn_member_reaches_beyond_the_papers_three():
    config = with_members(ExperimentConfig(), 6).replace(sim={"duration": 2.0})
    members = {label: {fault_member(run.meta["fault"]) for run in simulate(config.replace(fault={"name": label}),
                                                                           range(12))}
               for label in ("motor", "fdi")}
    assert members["motor"] <= {2, 3, 4, 5, 6} and max(members["motor"]) >= 5
    assert members["fdi"] <= {2, 3, 4, 5, 6} and max(members["fdi"]) >= 5  # a link's receiver


@pytest.mark.parametrize("robots", [1, 11, True])
def test_a_platoon_outside_the_scenes_limit_is_refused(robots):
    with pytest.raises(ConfigError, match="members"):
        with_members(ExperimentConfig(), robots)


def test_bad_placements_are_refused_in_one_line(tmp_path, capsys):
    with pytest.raises(ConfigError, match="above the scene's limit"):
        ExperimentConfig().replace(platoon={"robots": MAX_ROBOTS + 1})
    with pytest.raises(ConfigError, match="names 6, but a platoon of 5"):
        with_members(ExperimentConfig(), 5).replace(fault={"name": "motor", "motor": {"robots": [6]}})
    assert main(["dataset", "--per-class", "1", "--members", "11", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "2 to 10 members" in err[0] and not (tmp_path / "d").exists()


def test_positions_count_each_run_at_its_member():
    truth, members = ["motor", "motor", "fdi", "fdi", "none"], [2, 4, 3, 3, None]
    predicted, located = ["motor", "fdi", "fdi", "fdi", "motor"], [2, 4, 3, 2, 3]
    cells = score_positions(truth, members, predicted, located, ["motor", "fdi"])["cells"]
    assert cells["motor"] == {"2": {"total": 1, "class_correct": 1, "located": 1, "site_correct": 1},
                              "4": {"total": 1, "class_correct": 0, "located": 1, "site_correct": 0}}
    assert cells["fdi"] == {"3": {"total": 2, "class_correct": 2, "located": 1, "site_correct": 1}}
    table = format_positions({"dagger": {"positions": {"cells": cells}}})
    assert "motor@4" in table and "2/1/2" in table


def test_a_cost_that_grows_linearly_fits_its_line():
    from qbot_lab.study.platoons import linear_fit

    fit = linear_fit([3, 5, 10], [2.0 * n + 1 for n in (3, 5, 10)])
    assert abs(fit["slope"] - 2.0) < 1e-9 and fit["max_relative_residual"] < 1e-9
    assert linear_fit([3, 5, 10], [1.0, 1.0, 9.0])["max_relative_residual"] > 0.1  # not a line


def test_the_platoons_study_refuses_bad_sizes_in_one_line(tmp_path, capsys):
    for members, message in (("2,5", "3-10"), ("5,11", "3-10"), ("x", "not a whole number"), (",", "at least one")):
        assert main(["platoons", "--members", members, "--seeds", "0", "--out", str(tmp_path / "p")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0] and not (tmp_path / "p").exists(), (members, err)


def _three_robot_novice(hidden: tuple[int, ...]):
    """An untrained novice of a motor and a healthy network at followers 2 and 3, each reading its predecessor's
    speed and its own yaw rate."""
    from qbot_lab.diagnosis.novice.causal import Novice, NoviceParams, OperatorSpec

    specs = [OperatorSpec(f"{label}@{t}", label, t, f"v{t}", (f"v{t - 1}", f"w{t}"), 1.0)
             for label in ("motor", "healthy") for t in (2, 3)]
    novice = Novice(specs, ["motor"], NoviceParams(history=4, hidden=hidden))
    novice.detector_levels_ = [0.5, 0.7]
    return novice


def test_a_slid_novice_gives_each_new_follower_the_last_trained_members_networks():
    import torch

    from qbot_lab.diagnosis.novice.sliding import slide

    novice = _three_robot_novice(hidden=(8,))
    slid = slide(novice, 5)
    assert [(s.label, s.target, s.output, s.inputs) for s in slid.specs if s.label == "motor"] == [
        ("motor", 2, "v2", ("v1", "w2")), ("motor", 3, "v3", ("v2", "w3")), ("motor", 4, "v4", ("v3", "w4")),
        ("motor", 5, "v5", ("v4", "w5"))]
    assert slid.detector_targets == [2, 3, 4, 5] and slid.detector_levels_ == [0.5, 0.7, 0.7, 0.7]
    source, copy = novice.net.weights[0].data, slid.net.weights[0].data
    assert torch.equal(copy[3], source[1]) and torch.equal(copy[0], source[0])  # motor@5 is motor@3's network
    assert slide(novice, 3).specs == novice.specs  # its own size: the novice itself


def test_the_viewer_labels_every_robot_of_a_long_platoon():
    import umsgpack

    from qbot_lab.viz.viewer import scene_commands

    run = simulate(with_members(ExperimentConfig(), 7).replace(sim={"duration": 1.0}), [0])[0]
    labelled = {umsgpack.unpackb(c)["path"] for c in scene_commands(run)
                if umsgpack.unpackb(c).get("type") == "set_object" and "label" in umsgpack.unpackb(c)["path"]}
    assert labelled == {f"/meshcat/platoon/qbot{i}/label" for i in range(1, 8)}


def test_a_slid_novice_steps_online_reading_each_shared_network_once():
    from qbot_lab.diagnosis.novice.online import OnlineClassifier
    from qbot_lab.diagnosis.novice.sliding import slide

    novice = _three_robot_novice(hidden=(8, 8))
    slid = slide(novice, 5)
    online = OnlineClassifier(slid, 5)
    assert sorted((b.copies, b.distinct) for b in online._blocks) == [(1, 2), (3, 2)]  # @3's networks: 3 copies
    assert sum(w.nbytes for w in online._weights) == sum(w.numel() * 4 for w in novice.net.weights)
    run = simulate(with_members(ExperimentConfig(), 5).replace(sim={"duration": 3.0}), [1])[0]
    streamed = [online.step(run.v[:, k], run.yaw_rate[:, k], run.gyro[:, k]).index for k in range(run.samples)]
    assert np.array_equal(streamed, slid.decisions(run))
