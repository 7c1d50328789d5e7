"""The linear CAV platoon: vehicle models against their transfer functions, the composed platoon's poles, the
model-based transmissibility against the identified FIR operator, faults, data in the testbed's formats."""

from __future__ import annotations

import numpy as np
import pytest

from qbot_lab.cav.config import CAVConfig
from qbot_lab.config import to_mapping
from qbot_lab.cav.platoon import Platoon
from qbot_lab.cav.simulate import simulate
from qbot_lab.cav.vehicles import paper_coefficients, transfer_function, vehicle
from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import InlineExecutor
from qbot_lab.diagnosis.expert.classifier import extended_expert, fault_targets
from qbot_lab.diagnosis.expert.fitting import reversed_detectors
from qbot_lab.errors import ConfigError, QbotLabError
from qbot_lab.runs import load_run, save_run
from qbot_lab.study.cav_example import classify_windows, operator_check, switching_example


@pytest.mark.parametrize("model", [1, 2, 3])
def test_each_vehicle_step_response_matches_its_transfer_function(model):
    import control

    t = np.linspace(0.0, 300.0, 3001)
    physical = control.step_response(vehicle(model).system("car"), t).outputs
    written = control.step_response(transfer_function(model), t).outputs
    assert np.max(np.abs(physical - written)) < 1e-9
    assert abs(physical[-1] - 1.0) < 0.01  # the PI loop's integral action: no steady-state error
    poles = np.sort_complex(np.linalg.eigvals(vehicle(model).A))
    paper = np.sort_complex(np.roots([1.0, *paper_coefficients(model)[:3]]))
    assert np.allclose(poles, paper)  # the paper's alpha, beta, gamma (as read) give the same poles


def test_the_platoon_poles_are_its_blocks_and_a_is_lower_bidiagonal():
    platoon = Platoon()
    blocks = np.concatenate([np.linalg.eigvals(vehicle(m).A) for m in (1, 2, 1, 3, 2)])
    composed = platoon.poles()
    # each pole of a block is a pole of the platoon and back (identical vehicles repeat poles: matched to 1e-6)
    assert len(composed) == len(blocks)
    assert all(np.min(np.abs(composed - p)) < 1e-6 * max(1.0, abs(p)) for p in blocks)
    assert all(np.min(np.abs(blocks - p)) < 1e-6 * max(1.0, abs(p)) for p in composed)
    A = np.asarray(platoon.system.A)
    for i, rows in enumerate(platoon.blocks):
        for j, cols in enumerate(platoon.blocks):
            if j not in (i, i - 1):
                assert not A[rows, cols].any()
        if i > 0:
            car, before = platoon.vehicles[i], platoon.vehicles[i - 1]
            assert np.allclose(A[rows, platoon.blocks[i - 1]], np.outer(car.B, before.C))  # B_i C_{i-1}


def test_a_fault_changes_exactly_the_operator_at_its_vehicle():
    platoon = Platoon()
    omega = np.array([0.2, 0.7, 2.0])
    for k in (2, 3, 4):
        at = platoon.transmissibility(k, f"d{k}", omega)  # fault at k: v_k = (0, 1/G_{k+1}) y
        assert np.allclose(at[0], 0, atol=1e-9)
        assert np.allclose(at[1], 1 / platoon.follower_response(k + 1, omega))
        upstream = platoon.transmissibility(k, f"d{k + 1}", omega)  # fault at k+1: v_k = (G_k, 0) y, healthy
        assert np.allclose(upstream[0], platoon.follower_response(k, omega)) and np.allclose(upstream[1], 0)
    motor = platoon.transmissibility(2, "m2", omega)  # a motor fault inside vehicle 2: the same operator
    assert np.allclose(motor, platoon.transmissibility(2, "d2", omega))
    with pytest.raises(ValueError, match="not unique"):
        platoon.transmissibility(2, "d4", omega)


def test_identified_fir_operator_matches_the_model_based_transmissibility():
    check = operator_check(CAVConfig(), list(range(120)))
    assert check["max_relative_error_v3"] < 0.05  # within 5 % over 0.2-3 rad/s
    assert check["max_abs_v1"] < 0.02  # and the channel the model says is zero stays near zero


@pytest.fixture(scope="module")
def runs():
    cfg = CAVConfig().replace(fault={"delay": [2.0, 2.0001]})  # a delay of whole samples, to compare samples
    return {name: simulate(cfg.replace(fault={"name": name}), list(range(6))) for name in
            ("none", "motor", "fdi", "delay")}


def test_faults_act_where_they_should(runs):
    healthy = runs["none"]
    for name in ("fdi", "delay"):
        for run, base in zip(runs[name], healthy):
            k = int(run.meta["fault"]["location"].split("->vehicle")[1])
            assert np.array_equal(run.v[: k - 1], base.v[: k - 1])  # upstream of the link: untouched
            assert np.abs(run.v[k - 1] - base.v[k - 1]).max() > 0.1  # the receiver moves
    for run in runs["delay"]:
        k, tau = int(run.meta["fault"]["location"].split("->vehicle")[1]), run.meta["fault"]["delay"]
        lag = int(round(tau / 0.1))
        assert np.allclose(run.v_des[k - 1, lag + 1 :], run.v[k - 2, 1 : -lag], atol=1e-9)  # a true delay
    for run, base in zip(runs["motor"], healthy):
        assert np.array_equal(run.v[0], base.v[0]) and np.abs(run.v[1] - base.v[1]).max() > 0.1


def test_runs_use_the_testbed_format_and_repeat(runs, tmp_path):
    run = runs["fdi"][0]
    save_run(run, tmp_path / "cav.npz")
    again = load_run(tmp_path / "cav.npz")
    assert again.v.shape == (5, 501) and again.label == "fdi" and again.meta["platform"] == "cav"
    (same,) = simulate(CAVConfig().replace(fault={"name": "fdi"}), [0])
    assert np.array_equal(same.v, run.v)


@pytest.mark.slow
def test_cav_dataset_expert_and_the_section_7_example(tmp_path):
    generate(tmp_path / "d", DatasetSpec(CAVConfig(), per_class=30, seed=0), InlineExecutor(), chunk_size=30)
    dataset = Dataset(tmp_path / "d")
    assert dataset.platform == "cav" and len(dataset) == 90
    train = list(dataset)
    targets = fault_targets(train)
    assert targets["motor"] == [2] and set(targets["fdi"]) <= {3, 4, 5}
    # cars with slow modes (model 2: 17 s, vehicles 2 and 5; model 3: 4.4 s, vehicle 4) are identified better
    # backwards; model 1 (vehicle 3, 1 s modes, a zero at 75 s) forwards
    reverse = reversed_detectors(train[::2], train[1::2], [2, 3, 4, 5])
    assert reverse == [2, 4, 5]
    expert = extended_expert(["motor", "fdi", "delay"], robots=5, d=0, r=100, yaw=False, targets=targets,
                             reverse_detectors=reverse).fit(train)
    run = switching_example(CAVConfig(), seed=3)
    result = classify_windows(expert, run, expert.window)
    assert [s["class"] for s in result["segments"]] == ["motor", "fdi", "delay"]
    assert result["window_accuracy"] >= 0.9, result["segments"]  # the target, on a fresh seed


@pytest.mark.parametrize("change, message", [({"fault": {"name": "gremlin"}}, "unknown fault"),
                                             ({"fault": {"motor_vehicle": 3}}, "model-2"),
                                             ({"fault": {"motor_vehicle": [2, 4]}}, "model-2"),
                                             ({"fault": {"motor_vehicle": "any"}}, "list of vehicles"),
                                             ({"platoon": {"models": [1, 1, 1]}, "fault": {"motor_vehicle": "all"}},
                                              "no such vehicle"),
                                             ({"platoon": {"models": [1] * 101}}, "3 to 100"),
                                             ({"fault": {"fdi_senders": [5]}}, "no follower"),
                                             ({"reference": {"amplitude": float("nan")}}, "finite")])
def test_bad_cav_configuration_is_refused(change, message):
    with pytest.raises(ConfigError, match=message):
        CAVConfig().replace(**change)


def test_rational_operator_holds_the_slow_mode_and_finds_the_delay():
    from qbot_lab.diagnosis.operators.rational import RationalTransmissibility

    cfg = CAVConfig().replace(fault={"delay": [2.0, 2.0001], "delay_senders": [4]})  # 2 s into vehicle 5
    healthy = simulate(cfg.replace(fault={"name": "none"}), list(range(8)))
    delayed = simulate(cfg.replace(fault={"name": "delay"}), list(range(8, 14)))
    operator = RationalTransmissibility("v5", ("v4",), na=6, nb=6).fit(healthy[:6])
    for run in healthy[6:]:  # vehicle 5 (model 2, a 17 s mode) from vehicle 4, on runs it was not fitted on
        estimate, _ = operator.predict(run)
        assert np.sqrt(np.mean((estimate - run.v[4]) ** 2)) < 0.01 * np.sqrt(np.mean(run.v[4] ** 2))
    lagged = RationalTransmissibility("v5", ("v4",), na=6, nb=6, lag_input="v4").fit(healthy[:6])
    lagged.learn_lags(delayed[:3])
    assert lagged.lag_range_ == (20, 20)  # the 2 s delay, in samples
    with pytest.raises(QbotLabError, match="healthy_relation needs rational"):
        extended_expert(["fdi", "delay"], robots=5, yaw=False, healthy_relation=["fdi", "delay"])
    again = RationalTransmissibility.from_json(lagged.to_json())
    for run in delayed[3:]:
        aligned, _ = again.predict(run)
        unaligned, _ = operator.predict(run)
        error = np.sqrt(np.mean((aligned - run.v[4]) ** 2))
        assert error < 0.1 * np.sqrt(np.mean((unaligned - run.v[4]) ** 2))
        assert np.array_equal(aligned, lagged.predict(run)[0])


@pytest.fixture(scope="module")
def rational(tmp_path_factory):
    """A CAV D0 of 90 runs, 45 held-out runs of another seed, and the experts fitted on the D0."""
    from qbot_lab.diagnosis.expert.fitting import fit_experts

    root = tmp_path_factory.mktemp("cav")
    generate(root / "d", DatasetSpec(CAVConfig(), per_class=30, seed=0), InlineExecutor(), chunk_size=30)
    generate(root / "t", DatasetSpec(CAVConfig(), per_class=15, seed=1), InlineExecutor(), chunk_size=45)
    train, held = list(Dataset(root / "d")), list(Dataset(root / "t"))
    return train, held, fit_experts(train, ["motor", "fdi", "delay"], rng=np.random.default_rng(0))


@pytest.mark.slow
def test_rational_expert_tells_fdi_from_delay_on_held_out_runs(rational):
    _, held, fitted = rational
    expert, orders = fitted["experts"]["transmissibility_extended"], fitted["orders"]["transmissibility_extended"]
    assert orders["rational"] in (2, 4, 6, 8) and orders["healthy_relation"] == ["fdi", "delay"]
    assert expert.lag_weight == orders["lag_weight"]
    priced = [h.name for h in expert.hypotheses_ if h.priced]
    assert priced and all(name.startswith("delay@") for name in priced)
    correct = sum(decided == run.label for decided, run in zip(expert.predict(held), held))
    assert correct >= 43, (correct, orders)  # of 45; the FIR bank of the previous release lost FDI runs to delay


@pytest.mark.slow
def test_a_novice_sets_its_own_lag_price_and_streams_it_online(rational, tmp_path):
    from qbot_lab.diagnosis.novice.causal import Novice, NoviceParams, causal_windows, expert_targets, operator_specs
    from qbot_lab.diagnosis.expert.classifier import LAG_WEIGHTS
    from qbot_lab.diagnosis.novice.online import OnlineClassifier

    train, held, fitted = rational
    expert = fitted["experts"]["transmissibility_extended"]
    params = NoviceParams(history=20, hidden=(8,), linear=True, older=6, older_step=10)
    novice = Novice(operator_specs(expert), expert.classes_, params)
    for spec, hypothesis in zip(novice.specs, expert.hypotheses_):  # the expert's price is left out of the specs
        assert spec.priced == hypothesis.priced
        assert spec.weight * (expert.lag_weight if spec.priced else 1.0) == hypothesis.weights[0]
        # the delay networks imitate the relation at lag 0 and search the expert's lags on their own estimates
        assert spec.lags == (hypothesis.operators[0].lag_range_ if spec.label == "delay" else None)
    delay = next(i for i, spec in enumerate(novice.specs) if spec.lags is not None)
    operator = expert.hypotheses_[delay].operators[0]
    assert np.array_equal(expert_targets(expert, held[0])[delay], operator.estimate(held[0]))
    x = np.concatenate([causal_windows(run, novice.specs, novice.params.ages) for run in train[::10]], axis=1)
    novice.net.set_scaling(x, np.concatenate([expert_targets(expert, run) for run in train[::10]], axis=1))
    novice.calibrate(train)
    assert novice.lag_weight_ in LAG_WEIGHTS
    novice.lag_weight_ = 4.0
    novice.save(tmp_path, "novice")
    back = Novice.load(tmp_path, "novice")
    meta = back.checkpoint_
    assert meta["lag_weight"] == back.lag_weight_ == 4.0
    assert back.specs == novice.specs and back.params == params
    run = held[-1]
    online = OnlineClassifier(back, run.robots)
    streamed = [online.step(run.v[:, k], run.yaw_rate[:, k], None, run.msg_seq[:, k]).index for k in range(run.samples)]
    assert np.array_equal(streamed, novice.decisions(run))


def test_older_inputs_reach_far_back_and_the_realigned_norm_finds_the_lag():
    from qbot_lab.diagnosis.novice.causal import NoviceParams, causal_norm, causal_windows, realigned_norm
    from qbot_lab.diagnosis.operators.fir import shift

    params = NoviceParams(history=3, older=2, older_step=10)
    assert params.ages.tolist() == [22, 12, 2, 1, 0]
    run = simulate(CAVConfig(), [0])[0]
    spec = type("Spec", (), {"inputs": ("v1",)})()
    x = causal_windows(run, [spec], params.ages)[0]  # (N, 5)
    v1 = run.v[0]
    assert np.array_equal(x[30], v1[[8, 18, 28, 29, 30]])
    assert np.array_equal(x[15], [0.0, v1[3], v1[13], v1[14], v1[15]])  # zeros before t = 0
    estimate = v1 + np.sin(np.arange(run.samples))  # any signal; the output is it, 7 samples later
    z = shift(estimate, 7)
    assert np.allclose(realigned_norm(z, estimate, (5, 9), 50), 0.0, atol=1e-9)
    assert np.all(realigned_norm(z, estimate, (0, 5), 50)[60:] > 0.1)  # the lag outside the range
    assert np.array_equal(realigned_norm(z, estimate, (7, 7), 50), causal_norm(z - shift(estimate, 7), 50))


def test_training_refuses_networks_that_read_further_back_than_d0_runs_last(tmp_path):
    from qbot_lab.diagnosis.training.dagger import train
    from qbot_lab.diagnosis.training.config import TrainingConfig
    from qbot_lab.errors import QbotLabError

    config = CAVConfig()
    d0 = simulate(config.replace(fault={"name": "fdi"}), [0, 1])  # 50 s: 501 samples
    with pytest.raises(QbotLabError, match="read 600 samples back"):
        train(d0, config, tmp_path / "m", TrainingConfig(history=100, older=50, older_step=10))
    assert not (tmp_path / "m" / "expert.json").exists()


@pytest.mark.parametrize("name", ["motor", "fdi", "delay"])
def test_a_cav_fault_changes_nothing_before_its_onset(name):
    config = CAVConfig().replace(sim={"duration": 30.0})
    healthy = simulate(config, [7])[0]
    faulty = simulate(config.replace(fault={"name": name, "onset": 12.0}), [7])[0]
    before = healthy.t < 12.0
    assert np.array_equal(faulty.v[:, before], healthy.v[:, before])
    assert not np.array_equal(faulty.v[:, ~before], healthy.v[:, ~before])
    assert faulty.meta["fault"]["onset"] == 12.0 and faulty.meta["fault"]["start"] == 12.0
    drawn = simulate(config.replace(fault={"name": name, "onset": [10.0, 20.0]}), [7, 8])
    assert all(10.0 <= run.meta["fault"]["onset"] <= 20.0 for run in drawn)
    assert "onset" not in to_mapping(config)["fault"]  # runs without onsets are written as before


@pytest.mark.parametrize("onset, message", [(30.0, "not before the run's end"), (-1.0, "fault.onset"),
                                            (float("nan"), "fault.onset"), ([5.0, 2.0], "fault.onset")])
def test_bad_cav_onsets_are_refused(onset, message):
    with pytest.raises(ConfigError, match=message):
        CAVConfig().replace(sim={"duration": 30.0}, fault={"name": "fdi", "onset": onset})


def test_a_long_cav_platoon_places_each_fault_at_any_member():
    from qbot_lab.cav.config import platoon_models, with_members
    from qbot_lab.runs import fault_member

    assert platoon_models(5) == (1, 2, 1, 3, 2) and platoon_models(20)[:10] == platoon_models(10)
    twenty = with_members(CAVConfig(), 20).replace(sim={"duration": 10.0})
    models = twenty.platoon.models
    assert twenty.fault.motor_vehicle == tuple(k for k in range(2, 21) if models[k - 1] == 2)
    assert twenty.fault.fdi_senders == twenty.fault.delay_senders == tuple(range(1, 20))
    struck, seeds = {}, list(range(12))
    healthy = simulate(twenty.replace(fault={"name": "none"}), seeds)
    for label in ("motor", "fdi"):
        runs = simulate(twenty.replace(fault={"name": label}), seeds)
        struck[label] = {fault_member(run.meta["fault"]) for run in runs}
        for run, base in zip(runs, healthy):  # upstream of the fault the platoon is as the healthy one
            k = fault_member(run.meta["fault"])
            moved = np.abs(run.v[k - 1] - base.v[k - 1]).max() / np.abs(base.v[k - 1]).max()
            assert np.array_equal(run.v[: k - 1], base.v[: k - 1]) and moved > 1e-3, (label, k, moved)
            if label == "motor":
                assert models[k - 1] == 2
    assert len(struck["motor"]) >= 3 and len(struck["fdi"]) >= 8  # drawn along the platoon, not at one member
    with pytest.raises(ConfigError, match="3 to 100"):
        platoon_models(101)


@pytest.mark.slow
def test_the_section_7_example_scores_a_models_own_expert_and_novice(rational, tmp_path):
    from qbot_lab.diagnosis.models import load_model
    from qbot_lab.diagnosis.training.config import TrainingConfig
    from qbot_lab.diagnosis.training.dagger import train
    from qbot_lab.study.cav_example import run_example

    d0, _, _ = rational
    tiny = TrainingConfig(history=20, hidden=(8,), linear=True, d0_epochs=1, dagger_epochs=1, rollouts=2,
                          retrain_epochs=1, validation_per_class=1, stride=10, search_per_class=10)
    train(d0, CAVConfig(), tmp_path / "model", tiny)
    generate(tmp_path / "d", DatasetSpec(CAVConfig(), per_class=2, seed=5), InlineExecutor())
    results = run_example(tmp_path / "d", tmp_path / "model", seed=3, out=tmp_path / "example")
    model, run = load_model(tmp_path / "model"), switching_example(CAVConfig(), 3)
    expert = model["transmissibility_extended"]  # the one the novices imitated, not a fit on the 6 runs given
    for method, classifier, window in (("transmissibility_extended (offline)", expert, expert.window),
                                       ("dagger (online)", model["dagger"], 100)):
        again = classify_windows(classifier, run, window)
        assert [results[method][k] for k in ("decisions", "segments")] == [again["decisions"], again["segments"]]
    assert (tmp_path / "example" / "example.json").is_file()
