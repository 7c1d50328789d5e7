"""The classifier in the loop: the range sensor, the policies, causality, DAgger with the novice in charge."""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import json
import shutil

import numpy as np
import pytest

from qbot_lab.cli import main
from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import InlineExecutor
from qbot_lab.diagnosis.training.dagger import train
from qbot_lab.diagnosis.novice.causal import Novice
from qbot_lab.diagnosis.novice.online import OnlineClassifier
from qbot_lab.diagnosis.training.config import TrainingConfig
from qbot_lab.loop.engine import loop_scores, run_closed_loop
from qbot_lab.loop.drivers import ClassifierDriver, NoMitigation, Oracle
from qbot_lab.loop.policies import Decision, act
from qbot_lab.runs import load_run, save_run
from qbot_lab.sim.config import ExperimentConfig
from qbot_lab.sim.experiment import Experiment, Observation, simulate
from qbot_lab.sim.faults import register, unregister
from qbot_lab.sim.faults.healthy import NoFault
from qbot_lab.sim.mitigation import Mitigation
from qbot_lab.sim.rangefinder import ORIGIN

SHORT = ExperimentConfig().replace(sim={"duration": 20.0}, range={"enabled": True})
IN_THE_LOOP = TrainingConfig(history=40, hidden=(16, 16), d0_epochs=1, dagger_epochs=1, rollouts=4,
                             retrain_epochs=1, validation_per_class=1, stride=5, in_the_loop=True)


def novice_driver(novice, hold: float = 2.0) -> ClassifierDriver:
    return ClassifierDriver(functools.partial(OnlineClassifier, novice, 3), "dagger", SHORT.sim.sample_time, hold)


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """A tiny model trained with the novice in charge of its DAgger rollouts."""
    root = tmp_path_factory.mktemp("loop")
    config = ExperimentConfig().replace(sim={"duration": 20.0})
    generate(root / "d0", DatasetSpec(config, per_class=6, seed=3), InlineExecutor())
    train(list(Dataset(root / "d0")), config, root / "model", IN_THE_LOOP)
    return root / "model"


def test_the_range_sensor_reads_the_true_gap_within_its_noise():
    run = simulate(SHORT, [4])[0]  # healthy: the robots stay in line
    centre = np.linalg.norm(run.pose[:-1, :, :2] - run.pose[1:, :, :2], axis=-1)
    true_depth = centre - ORIGIN[0] - 0.176  # from the follower's rays to its predecessor's base
    error = run.depth[1:] - true_depth
    sigma = SHORT.range.noise * true_depth**2
    seen = np.isfinite(error)
    assert seen.mean() > 0.95 and np.isnan(run.depth[0]).all()  # the leader has nothing ahead
    assert abs(np.mean(error[seen])) < 3 * np.max(sigma) / np.sqrt(seen.sum()) + 2e-3
    assert 0.7 < np.std(error[seen] / sigma[seen]) < 1.3


def test_the_depth_is_recorded_and_read_back_with_its_gaps(tmp_path):
    run = simulate(SHORT, [2])[0]
    save_run(run, tmp_path / "run.npz")
    back = load_run(tmp_path / "run.npz")
    assert np.array_equal(back.depth, run.depth, equal_nan=True)
    assert simulate(SHORT.replace(range={"enabled": False}), [2])[0].depth is None


def test_a_mitigation_needs_the_range_law():
    experiment = Experiment(ExperimentConfig().replace(sim={"duration": 1.0}))
    experiment.reset([0])
    with pytest.raises(ValueError, match="range.enabled"):
        experiment.step(mitigation=Mitigation.none(1, 3))


def test_the_oracles_policies_hold_the_gap_better_than_no_mitigation_under_fdi_and_delay():
    config = SHORT.replace(sim={"duration": 40.0})
    for fault in ("fdi", "delay"):
        cfg = config.replace(fault={"name": fault})
        seeds = [11, 12, 13]
        none = loop_scores(run_closed_loop(cfg, seeds, NoMitigation()), 100)
        oracle = loop_scores(run_closed_loop(cfg, seeds, Oracle()), 100)
        assert oracle["spacing_rms"] < 0.6 * none["spacing_rms"], (fault, none, oracle)
        assert oracle["correct_decisions"] == 1.0 and none["correct_decisions"] == 0.0


@pytest.mark.slow
def test_a_policy_never_sees_the_true_label(model):
    """A class that is the healthy platoon under another name gets exactly the decisions and orders of a healthy
    run: nothing but the measurements reaches the novice and its policies."""
    Renamed = type("Renamed", (NoFault,), {"name": "renamed"})
    register(Renamed)
    try:
        novice = Novice.load(model)
        seeds = [21, 22]
        results = []
        for name in ("none", "renamed"):
            driver = novice_driver(novice)
            batch = run_closed_loop(SHORT.replace(fault={"name": name}), seeds, driver)
            results.append(batch)
        healthy, renamed = results
        assert healthy.decisions == renamed.decisions
        for a, b in zip(healthy.runs, renamed.runs):
            assert np.array_equal(a.v_des, b.v_des) and np.array_equal(a.pose, b.pose)
    finally:
        unregister("renamed")


def _observations(run, k: int, poison: bool) -> list[Observation]:
    obs = []
    for i in range(run.samples):
        v, w = run.v[:, i], run.yaw_rate[:, i]
        if poison and i > k:
            v, w = v + 0.3, -w
        obs.append(Observation(time=float(run.t[i]), v=v[None], yaw_rate=w[None], v_ref=run.v_ref[None, i],
                               received=run.v_des[None, :, i], pose=run.pose[None, :, i]))
    return obs


@pytest.mark.slow
def test_the_loop_is_causal(model):
    """Decisions and orders up to sample k do not change when the inputs after k do."""
    novice = Novice.load(model)
    run = simulate(SHORT.replace(fault={"name": "fdi"}), [7])[0]
    k = 150
    streams = []
    for poison in (False, True):
        driver = novice_driver(novice, hold=0.5)
        driver.reset(1)
        decisions = [driver.decide(o) for o in _observations(run, k, poison)]
        orders = [dataclasses.asdict(act(d, 3)) for d in decisions]
        streams.append((decisions, orders))
    (d0, o0), (d1, o1) = streams
    assert d0[: k + 1] == d1[: k + 1]
    assert all(np.array_equal(a[key], b[key]) for a, b in zip(o0[: k + 1], o1[: k + 1]) for key in a)
    online = [OnlineClassifier(novice, 3) for _ in range(2)]
    norms = [[c.step(o.v[0], o.yaw_rate[0]).norms for o in _observations(run, k, p)] for c, p in
             zip(online, (False, True))]
    assert not np.allclose(norms[0][-1], norms[1][-1])  # the poison did reach the classifier after k


class _Scripted:
    """A stand-in classifier of one run: returns the classes of ``script`` in turn, located at robot 2."""

    classes, window = ("motor", "fdi", "delay"), 5

    def __init__(self, script, runs=1):
        self.script = iter(script)

    def step_runs(self, v, yaw_rate, gyro=None, seq=None):
        return np.array([next(self.script)]), np.array([2]), None


@pytest.mark.parametrize("latch", [True, False])
def test_a_latched_decision_is_kept_once_held_and_an_unlatched_one_follows_the_classifier(latch):
    script = [0] * 20 + [1] * 20  # motor, then FDI (as a policy's own effect reads) for longer than the hold
    driver = ClassifierDriver(functools.partial(_Scripted, script), "scripted", 0.1, hold=0.5, latch=latch)
    driver.reset(1)
    observation = Observation(time=0.0, v=np.zeros((1, 3)), yaw_rate=np.zeros((1, 3)), v_ref=np.zeros(1),
                              received=np.zeros((1, 3)), pose=np.zeros((1, 3, 3)))
    held = [driver.decide(observation)[0] for _ in script]
    assert held[3] == Decision("none") and held[4] == Decision("motor", 2)  # acts once the window is full
    assert held[-1] == (Decision("motor", 2) if latch else Decision("fdi", 2))


class _Judged(_Scripted):
    """A scripted classifier whose residual pattern, judged by an unknown answer, is in after 8 samples."""

    def __init__(self, script, pattern, rejector, runs=1):
        super().__init__(script, runs)
        self.pattern, self.rejector, self.k = pattern, rejector, 0

    def step_runs(self, v, yaw_rate, gyro=None, seq=None):
        self.k += 1
        return super().step_runs(v, yaw_rate, gyro, seq)

    @property
    def evidence_ready(self):
        return np.array([self.k >= 8])

    @property
    def unknown(self):
        return self.evidence_ready & (self.rejector.answers(["motor"], np.array([self.pattern])) == ["unknown"])


@pytest.mark.parametrize("pattern, answer", [([0.0, 2.0], "motor"), ([3.0, -1.0], "unknown")])
def test_a_driver_with_an_unknown_answer_waits_for_its_evidence_then_judges_it(pattern, answer):
    from qbot_lab.diagnosis.open_set import fit_rejector

    rng = np.random.default_rng(2)
    rejector = fit_rejector(["motor"] * 200, np.array([0.0, 2.0]) + rng.normal(0, 0.2, (200, 2)), alpha=0.05)
    driver = ClassifierDriver(functools.partial(_Judged, [0] * 20, pattern, rejector), "judged", 0.1, hold=0.5)
    driver.reset(1)
    observation = Observation(time=0.0, v=np.zeros((1, 3)), yaw_rate=np.zeros((1, 3)), v_ref=np.zeros(1),
                              received=np.zeros((1, 3)), pose=np.zeros((1, 3, 3)))
    held = [driver.decide(observation)[0] for _ in range(20)]
    assert held[6] == Decision("none") and held[7] == Decision(answer, 2)  # the window full, the evidence too
    assert held[-1] == Decision(answer, 2)


@pytest.mark.slow
def test_closed_loop_runs_are_bit_identical_across_workers(model):
    novice = Novice.load(model)
    cfg = SHORT.replace(fault={"name": "delay"})
    batches = [run_closed_loop(cfg, [5, 6, 7], novice_driver(novice), threads=t) for t in (1, 2)]
    assert batches[0].decisions == batches[1].decisions
    for a, b in zip(batches[0].runs, batches[1].runs):
        for name in ("v", "v_des", "pose", "depth"):
            assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


@pytest.mark.slow
def test_runs_stepped_together_decide_as_runs_stepped_alone(model):
    novice = Novice.load(model)
    runs = simulate(ExperimentConfig().replace(sim={"duration": 15.0}, fault={"name": "motor"}), [1, 2, 3])
    together = OnlineClassifier(novice, 3, runs=3)
    alone = [OnlineClassifier(novice, 3) for _ in runs]
    for k in range(runs[0].samples):
        index, robot, _ = together.step_runs(np.stack([r.v[:, k] for r in runs]),
                                             np.stack([r.yaw_rate[:, k] for r in runs]))
        singles = [c.step(r.v[:, k], r.yaw_rate[:, k]) for c, r in zip(alone, runs)]
        assert index.tolist() == [s.index for s in singles] and robot.tolist() == [s.robot for s in singles]


@pytest.mark.slow
def test_in_the_loop_training_drove_its_rollouts_with_the_novice(model):
    log = json.loads((model / "log.json").read_text())
    assert log["settings"]["in_the_loop"] is True and [e["epoch"] for e in log["epochs"]] == [0, 1]
    assert (model / "aggregate-001.json").is_file()


@pytest.mark.slow
def test_the_closed_loop_command_writes_its_results(model, tmp_path, capsys):
    shutil.copytree(model, tmp_path / "model")
    model, out = tmp_path / "model", tmp_path / "closed"
    # detectors and the online unknown answer: bad settings write nothing
    assert main(["detect", "--model", str(model), "--runs", "10", "--unknown", "1.5"]) == 2
    assert main(["detect", "--model", str(model), "--runs", "10", "--unknown", "0.2", "--unknown-per-class",
                 "3"]) == 2
    assert "at least 4" in capsys.readouterr().err and not (model / "detection.json").exists()
    # a tiny model's calibrated alarm misses its faults: a threshold below it, and the unknown answer judged on
    # the 2 s after each alarm of runs of the known classes
    from qbot_lab.diagnosis.detection import Detector, calibration_runs
    from qbot_lab.diagnosis.models import load_model, write_detection
    from qbot_lab.diagnosis.novice.online import calibrate_online_rejector
    from qbot_lab.diagnosis.open_set import read_rejectors, write_rejectors

    loaded = load_model(model)
    known = [run for label in loaded.classes_ for run in calibration_runs(loaded.config, label, 5)]
    detectors = {key: Detector(1.5, 5, 0.1, 10, 20.0, 1.5, 1.0, 0.1) for key in ("novice_d0", "dagger")}
    rejectors = {key: calibrate_online_rejector(loaded[key], known, detectors[key], 20, 0.2) for key in detectors}
    write_detection(model, detectors, {"tier": "training"})
    write_rejectors(model, rejectors, {"alpha": 0.2, "evidence": 20})
    assert read_rejectors(model) == (rejectors, {"alpha": 0.2, "evidence": 20})
    for zoo, message in (("gremlins", "unknown zoo class 'gremlins'"), ("fdi", "one of the model's classes")):
        assert main(["closed-loop", "--model", str(model), "--zoo", zoo, "--no-video", "--out", str(out)]) == 2
        assert message in capsys.readouterr().err and not out.exists()
    argv = ["closed-loop", "--model", str(model), "--per-class", "2", "--zoo", "random_speed", "--no-video"]
    assert main([*argv, "--out", str(out)]) == 0
    result = json.loads((out / "closed_loop.json").read_text())
    assert set(result["drivers"]) == {"none", "oracle", "novice_d0", "dagger"}
    assert result["classes"] == ["motor", "fdi", "delay", "random_speed", "none"]  # healthy platoons last: every
    # mitigation there is a false one; for a fault the model does not know, only unknown is right
    for name, driver in result["drivers"].items():
        assert set(driver) == set(result["classes"])
        for scores in driver.values():
            assert set(scores) == {"spacing_rms", "closest", "collisions", "correct_decisions", "mitigated"}
            assert 0.0 <= scores["correct_decisions"] <= 1.0 and scores["spacing_rms"] > 0
            assert 0 <= scores["mitigated"] <= 2
        if name in ("none", "oracle"):
            assert driver["none"]["mitigated"] == 0 and driver["none"]["correct_decisions"] == 1.0
    assert (out / "spacing.png").stat().st_size > 0
    if importlib.util.find_spec("distributed"):  # the same batches as tasks of a local Dask cluster: the same scores
        assert main([*argv, "--workers", "2", "--executor", "dask", "--out", str(tmp_path / "dask")]) == 0
        assert json.loads((tmp_path / "dask" / "closed_loop.json").read_text()) == result
    # on the lab tier with a lab's own thresholds (here set so high that nothing alarms): no novice acts, and the
    # loop runs the lab tier's physics; a set the model lacks, or a bad tier, is refused with nothing written
    write_detection(model, detectors, {"tier": "training"},
                    adapted={key: dataclasses.replace(d, threshold=1e9) for key, d in detectors.items()})
    lab_argv = [*argv[:5], "--lab-scale", "1", "--no-video"]
    for bad, message in ((["--detectors", "commissioned"], "no commissioned detectors"),
                         (["--detectors", "adapted", "--lab-scale", "-1"], "--lab-scale must not be negative")):
        assert main([*lab_argv, *bad, "--out", str(tmp_path / "bad")]) == 2
        assert message in capsys.readouterr().err and not (tmp_path / "bad").exists()
    assert main([*lab_argv, "--detectors", "adapted", "--out", str(tmp_path / "lab")]) == 0
    lab = json.loads((tmp_path / "lab" / "closed_loop.json").read_text())
    assert lab["lab_scale"] == 1.0 and lab["detectors"] == "adapted"
    assert all(lab["drivers"][name][label]["mitigated"] == 0 for name in ("novice_d0", "dagger")
               for label in lab["classes"])
    assert sum(result["drivers"][name][label]["mitigated"] for name in ("novice_d0", "dagger")  # the low
               for label in ("motor", "fdi", "delay")) > 0  # threshold acts on the design tier
    assert lab["drivers"]["none"]["none"]["spacing_rms"] != result["drivers"]["none"]["none"]["spacing_rms"]
    # the same folder asked otherwise is refused before anything runs, as is a corrupt calibration
    assert main(["closed-loop", "--model", str(model), "--per-class", "3", "--no-video", "--out", str(out)]) == 2
    (model / "unknown.json").write_text('{"kind": "qbot_lab.unknown", "methods": {}}')
    assert main([*argv, "--out", str(tmp_path / "corrupt")]) == 2
    assert "unknown.json is not an unknown-answer file" in capsys.readouterr().err
    assert not (tmp_path / "corrupt").exists()


@pytest.mark.slow
def test_a_dask_cluster_trains_in_the_loop_with_the_same_bits(model, tmp_path):
    pytest.importorskip("distributed")
    from qbot_lab.data.executors import DaskExecutor

    config = ExperimentConfig().replace(sim={"duration": 20.0})
    d0 = list(Dataset(model.parent / "d0"))
    train(d0, config, tmp_path / "model", IN_THE_LOOP, executor=DaskExecutor(workers=2))  # rollouts on the cluster
    for name in ("novice_d0.pt", "dagger.pt", "aggregate-001.json"):
        assert (tmp_path / "model" / name).read_bytes() == (model / name).read_bytes(), name


@pytest.mark.slow
def test_closed_loop_refuses_bad_input(model, tmp_path, capsys):
    with pytest.raises(SystemExit) as exited:
        main(["closed-loop", "--model", str(model), "--per-class", "0", "--out", str(tmp_path)])
    assert exited.value.code == 2
    assert main(["closed-loop", "--model", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == 2
    assert "not a trained model folder" in capsys.readouterr().err
    unreachable = ["--executor", "dask", "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "u")]
    assert main(["closed-loop", "--model", str(model), "--no-video", *unreachable]) == 2
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err and not (tmp_path / "u").exists()


def test_every_fault_class_in_the_loop_has_a_policy():
    from qbot_lab.loop.policies import policy_names
    from qbot_lab.sim.faults import fault_names

    assert set(fault_names()) - {"switching"} <= set(policy_names())
    plan = act([Decision("fdi", 3), Decision("delay", 2), Decision("motor", 2), Decision("none")], 3)
    assert plan.follow_range[0].tolist() == [False, False, True] and np.isfinite(plan.max_age[1, 1])
    assert plan.gap_scale[2] > 1 and plan.speed_scale[2] < 1 and plan.flagged[2, 1]
    assert plan.active.tolist() == [True, True, True, False]
