"""The novice, DAgger and the online classifier: causal, consistent, resumable, safe to load."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import InlineExecutor
from qbot_lab.diagnosis.training.dagger import train
from qbot_lab.diagnosis.training.config import TrainingConfig, load_training_config
from qbot_lab.diagnosis.expert.classifier import TransmissibilityExpert
from qbot_lab.diagnosis.models import evaluate_model, read_expert_file
from qbot_lab.diagnosis.novice.causal import CheckpointError, Novice
from qbot_lab.diagnosis.novice.online import OnlineClassifier
from qbot_lab.errors import QbotLabError
from qbot_lab.study.switching import follow, switching_run

pytestmark = pytest.mark.slow  # the fast tier (pytest -m "not slow") leaves these out

TINY = TrainingConfig(history=40, hidden=(32, 32), d0_epochs=2, dagger_epochs=1, rollouts=3, retrain_epochs=1,
                      validation_per_class=1, stride=4)


@pytest.fixture(scope="module")
def trained(config, tmp_path_factory):
    root = tmp_path_factory.mktemp("novice")
    generate(root / "d0", DatasetSpec(config, per_class=8, seed=20), InlineExecutor())
    d0 = list(Dataset(root / "d0"))
    log = train(d0, config, root / "model", TINY).log
    return root, d0, log


def test_training_writes_checkpoints_log_and_plot(trained):
    root, _, log = trained
    model = root / "model"
    for name in ("expert.json", "novice_d0.pt", "novice_d0.json", "round-001.pt", "dagger.pt", "dagger.json",
                 "log.json", "dagger.png", "aggregate-001.json"):
        assert (model / name).is_file(), name
    assert [e["epoch"] for e in log["epochs"]] == [0, 1]
    epoch = log["epochs"][1]
    assert 0.0 <= epoch["disagreement_rate"] <= 1.0 and epoch["samples_aggregated"] >= 0
    assert {"accuracy", "sample_agreement"} <= set(epoch["validation"])


def test_the_novice_uses_no_future_sample(trained):
    root, d0, _ = trained
    novice = Novice.load(root / "model")
    run = d0[0]
    k = 250
    changed = dataclasses.replace(run, v=run.v.copy(), yaw_rate=run.yaw_rate.copy())
    changed.v[:, k + 1 :] += 0.3 * np.random.default_rng(0).standard_normal(changed.v[:, k + 1 :].shape)
    changed.yaw_rate[:, k + 1 :] = 0.5
    before, after = novice.decisions(run), novice.decisions(changed)
    assert np.array_equal(before[: k + 1], after[: k + 1])
    assert not np.array_equal(novice.estimates(run)[:, k + 1 :], novice.estimates(changed)[:, k + 1 :])


def test_a_subset_of_networks_estimates_as_in_the_whole_ensemble(trained):
    root, d0, _ = trained
    novice = Novice.load(root / "model")
    detecting = [i for i, s in enumerate(novice.specs) if s.label == "healthy"]
    assert 0 < len(detecting) < len(novice.specs)
    run = d0[5]
    assert np.array_equal(novice.estimates(run, detecting), novice.estimates(run)[detecting])
    levels = list(novice.detector_levels_)
    novice.calibrate(d0)  # training's last calibration, on the same runs
    assert novice.detector_levels_ == levels


def test_online_classifier_streams_the_same_decisions(trained):
    root, d0, _ = trained
    novice = Novice.load(root / "model")
    run = d0[7]
    online = OnlineClassifier(novice, run.robots)
    streamed = [online.step(run.v[:, k], run.yaw_rate[:, k], run.gyro[:, k]) for k in range(run.samples)]
    assert np.array_equal([s.index for s in streamed], novice.decisions(run))
    assert streamed[-1].norms.shape == (3,) and streamed[-1].label in novice.classes_


def _linear_novice(trained):
    """The trained model's networks rebuilt with a linear path (random layers, least-squares linear path)."""
    from qbot_lab.diagnosis.models import load_model
    from qbot_lab.diagnosis.novice.causal import causal_windows, expert_targets

    root, d0, _ = trained
    novice = Novice.load(root / "model")
    linear = Novice(novice.specs, novice.classes_, dataclasses.replace(novice.params, hidden=(8,), linear=True))
    expert = load_model(root / "model")["transmissibility_extended"]
    x = np.concatenate([causal_windows(run, linear.specs, linear.params.ages) for run in d0[:3]], axis=1)
    y = np.concatenate([expert_targets(expert, run) for run in d0[:3]], axis=1)
    linear.net.set_scaling(x, y)
    linear.detector_levels_ = novice.detector_levels_
    return linear


def test_a_linear_path_extrapolates_where_tanh_layers_flatten():
    from qbot_lab.diagnosis.novice.networks import EnsembleMLP

    rng = np.random.default_rng(0)
    taps = rng.standard_normal(12) / 4
    x = rng.uniform(-1, 1, (1, 4000, 12))
    wide = rng.uniform(-4, 4, (1, 1000, 12))  # four times the training range
    errors = []
    for linear in (False, True):
        net = EnsembleMLP(1, 12, (32, 32), seed=1, linear=linear)
        y = (x[0] @ taps)[None]
        net.set_scaling(x, y)
        net.fit(x, y, epochs=20, batch=128, lr=3e-3, seed=2)
        errors.append(np.sqrt(np.mean((net.predict(wide)[0] - wide[0] @ taps) ** 2)))
    assert errors[1] < 0.25 * errors[0]


def test_a_linear_path_holds_an_inverse_relation_and_training_leaves_it_as_fitted():
    from scipy.signal import lfilter

    from qbot_lab.diagnosis.novice.networks import EnsembleMLP

    # a smooth input (a double pole at 0.95, as a car's speed) and the inverse filter of it as the target: the
    # backward relation of the CAV platoon's detectors, which lives in the inputs' nearly collinear directions
    noise = np.random.default_rng(0).standard_normal(6000)
    u = lfilter([1.0], [1.0, -1.9, 0.9025], noise)
    x = np.lib.stride_tricks.sliding_window_view(u, 12)[:, ::-1][None].copy()  # newest first
    y = (x[0, :, 0] - 1.9 * x[0, :, 1] + 0.9025 * x[0, :, 2])[None]
    net = EnsembleMLP(1, 12, (16, 16), seed=1, linear=True)
    net.set_scaling(x[:, :4000], y[:, :4000])
    fitted = net.linear.detach().clone()

    def error():
        return np.sqrt(np.mean((net.predict(x[:, 4000:])[0] - y[0, 4000:]) ** 2)) / y.std()

    assert error() < 1e-3, "the layers start from adding nothing to the least-squares map"
    net.fit(x[:, :4000], y[:, :4000], epochs=2, batch=128, lr=1e-3, seed=2)
    assert torch.equal(net.linear, fitted) and error() < 1e-2


def test_a_linear_path_streams_online_as_offline_and_survives_its_checkpoint(trained, tmp_path):
    root, d0, _ = trained
    linear = _linear_novice(trained)
    run = d0[5]
    classifier = OnlineClassifier(linear, run.robots)
    steps = [classifier.step(run.v[:, k], run.yaw_rate[:, k], run.gyro[:, k]) for k in range(run.samples)]
    online, offline = np.stack([s.norms for s in steps], axis=1), linear.class_norms(run)
    # at rest (the first sample) the scaled inputs are -mean/std, whose product with a large least-squares
    # coefficient (QBot's encoder channels are nearly collinear) cancels to rounding: the offline path's float32
    # leaves up to 1e-3 m/s there, the online path's folded float64 constant less, and their near-zero norms tie
    # either way; from the next sample on, both paths give the same norms and decisions
    assert np.abs(online[:, 0]).max() < 1e-3 and np.abs(offline[:, 0]).max() < 1e-3
    assert np.allclose(online[:, 1:], offline[:, 1:], rtol=1e-4, atol=1e-6)
    assert np.array_equal([s.index for s in steps][1:], linear.decisions(run)[1:])
    linear.save(tmp_path, "novice")
    back = Novice.load(tmp_path, "novice")
    meta = back.checkpoint_
    assert meta["params"]["linear"] is True and back.net.linear is not None
    assert np.array_equal(back.estimates(run), linear.estimates(run))


def test_an_online_step_allocates_no_array_of_its_own(trained):
    import tracemalloc

    root, d0, _ = trained
    novice = Novice.load(root / "model")
    run = d0[3]
    online = OnlineClassifier(novice, run.robots)
    for k in range(10):
        online.step(run.v[:, k], run.yaw_rate[:, k], run.gyro[:, k])
    window = online._x.nbytes  # the networks' input windows, which the step gathers in place
    tracemalloc.start()
    try:
        base, _ = tracemalloc.get_traced_memory()
        for k in range(10, 60):
            tracemalloc.reset_peak()
            online.step(run.v[:, k], run.yaw_rate[:, k], run.gyro[:, k])
            assert tracemalloc.get_traced_memory()[1] - base < window / 2
    finally:
        tracemalloc.stop()


def test_resume_continues_from_the_last_epoch(trained, config):
    root, d0, _ = trained
    model = root / "model"
    d0_weights = (model / "novice_d0.pt").read_bytes()
    messages = []
    log = train(d0, config, model, dataclasses.replace(TINY, dagger_epochs=3, validate_every=3),
                progress=messages.append).log
    assert "resuming after epoch 1" in messages
    assert [e["epoch"] for e in log["epochs"]] == [0, 1, 2, 3]
    assert (model / "novice_d0.pt").read_bytes() == d0_weights, "D0 training was not redone"
    # validate_every: epoch 2 is not scored, the last one is
    assert log["epochs"][2]["validation"] is None
    assert {"accuracy", "sample_agreement"} <= set(log["epochs"][3]["validation"])


def test_resuming_with_other_settings_is_refused_but_a_later_field_at_its_default_is_not(trained, config, tmp_path):
    import shutil

    root, d0, _ = trained
    before = {p.name: p.read_bytes() for p in (root / "model").iterdir() if p.is_file()}
    for changed, named in ((dict(hidden=(16, 16)), "hidden"), (dict(rollouts=4), "rollouts"),
                           (dict(lr_decay=0.5, seed=1), "lr_decay, seed")):
        with pytest.raises(QbotLabError, match=rf"other settings \({named}\)"):
            train(d0, config, root / "model", dataclasses.replace(TINY, **changed))
    assert {p.name: p.read_bytes() for p in (root / "model").iterdir() if p.is_file()} == before, "nothing written"
    # a folder of a version before training.lr_decay: its log lacks the field, which ran at its default
    old = shutil.copytree(root / "model", tmp_path / "old")
    saved = json.loads((old / "log.json").read_text())
    saved["settings"].pop("lr_decay")
    saved["epochs"] = saved["epochs"][:1]  # interrupted after the D0 stage
    (old / "log.json").write_text(json.dumps(saved))
    messages = []
    train(d0, config, old, dataclasses.replace(TINY, rollout_tier="mixed"), progress=messages.append)
    assert "resuming after epoch 0" in messages  # only the D0 stage's settings count before a round is done
    (old / "log.json").write_text("{not json")
    with pytest.raises(QbotLabError, match="log.json is unreadable"):
        train(d0, config, old, TINY)


def test_evaluate_scores_all_four_methods(trained):
    root, d0, _ = trained
    results = evaluate_model(root / "model", d0[:6])
    assert set(results["methods"]) == {"transmissibility", "transmissibility_extended", "novice_d0",
                                       "dagger"}


def test_corrupt_or_foreign_checkpoints_are_refused(trained, tmp_path):
    import shutil

    root, _, _ = trained
    model = tmp_path / "m"
    shutil.copytree(root / "model", model)
    (model / "dagger.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="corrupt"):
        Novice.load(model)

    class Evil:
        def __reduce__(self):
            return (print, ("this must never run",))

    torch.save({"payload": Evil()}, model / "dagger.pt")
    with pytest.raises(CheckpointError):
        Novice.load(model)
    meta = json.loads((model / "novice_d0.json").read_text())
    (model / "novice_d0.json").write_text(json.dumps({**meta, "kind": "something else"}))
    with pytest.raises(CheckpointError, match="not a qbot_lab novice"):
        Novice.load(model, "novice_d0")
    with pytest.raises(CheckpointError, match="missing"):
        Novice.load(tmp_path / "nowhere")


def test_switching_experiment_reports_each_segment(trained, config):
    root, _, _ = trained
    novice = Novice.load(root / "model")
    run = switching_run(config, seed=3, segment=20.0)
    result = follow(novice, run)
    assert [s["class"] for s in result["segments"]] == ["motor", "fdi", "delay"]
    assert len(result["decisions"]) == run.samples == 601


def test_training_configs_load_and_refuse_unknown_keys(tmp_path):
    from qbot_lab.paths import ASSETS

    training = ASSETS.parent.parent / "training"
    assert load_training_config(training / "quick.toml").dagger_epochs == 4
    paper = load_training_config(training / "paper.toml")
    assert (paper.dagger_epochs, paper.rollouts) == (40, 100)
    cav, cav_paper = load_training_config("cav"), load_training_config("cav_paper")
    assert cav.linear and cav_paper.linear and (cav_paper.history, cav_paper.older) == (cav.history, cav.older)
    assert (cav_paper.dagger_epochs, cav_paper.rollouts) == (40, 100)
    assert cav_paper.replay > 0 and paper.replay > 0 and cav.replay == 0  # replay: at the paper scales only
    bad = tmp_path / "t.toml"
    bad.write_text("[training]\nepochz = 3\n")
    with pytest.raises(QbotLabError, match="unknown configuration key"):
        load_training_config(bad)


def test_a_fourth_class_joins_a_trained_model(trained, config, tmp_path):
    from qbot_lab.diagnosis.training.add_class import add_class

    root, d0, _ = trained
    generate(tmp_path / "dos", DatasetSpec(config, classes=("dos",), per_class=8, seed=21), InlineExecutor())
    new = list(Dataset(tmp_path / "dos"))
    with pytest.raises(QbotLabError, match="no runs of the new class"):
        add_class(root / "model", [], d0[::4], config, tmp_path / "none", TINY)
    assert not (tmp_path / "none").exists()
    log = add_class(root / "model", new, d0[::4], config, tmp_path / "model4", TINY)
    assert log["classes"] == ["motor", "fdi", "delay", "dos"] and log["network_sample_updates"] > 0
    old = Novice.load(root / "model")
    grown = Novice.load(tmp_path / "model4", "novice_d0")
    assert len(grown.specs) == len(old.specs) + 4
    spec_index = {(s.group, s.output): i for i, s in enumerate(grown.specs)}
    for i, spec in enumerate(old.specs):
        j = spec_index[(spec.group, spec.output)]
        assert torch.equal(grown.net.weights[0][j], old.net.weights[0][i]), "trained networks kept as they were"
    results = evaluate_model(tmp_path / "model4", new[:4] + d0[:4])
    assert set(results["classes"]) == {"motor", "fdi", "delay", "dos"}
    # the dos networks read the held speeds, and their hypotheses are gated by the holds in the messages
    four = Novice.load(tmp_path / "model4")
    assert {name[0] for s in four.specs if s.label == "dos" for name in s.inputs} >= {"h"}
    assert four.gates and all(gate >= 1 for gate in four.gates.values())
    expert = TransmissibilityExpert.from_json(read_expert_file(tmp_path / "model4")["extended"])
    dos = expert.classes_.index("dos")
    assert np.all(np.isinf(expert.class_norms(d0[0])[dos])), "no hold in a run without lost messages"
    assert np.isfinite(expert.class_norms(new[0])[dos]).any()
    run = new[1]
    online = OnlineClassifier(four, run.robots)
    with pytest.raises(QbotLabError, match="sequence numbers"):
        online.step(run.v[:, 0], run.yaw_rate[:, 0], run.gyro[:, 0])
    online.reset()
    streamed = [online.step(run.v[:, k], run.yaw_rate[:, k], run.gyro[:, k], run.msg_seq[:, k]).index
                for k in range(run.samples)]
    assert np.array_equal(streamed, four.decisions(run)), "online decisions equal the offline ones"


def test_replay_retrains_on_the_new_samples_and_a_fixed_draw_of_the_rest():
    from qbot_lab.diagnosis.training.dagger import retraining_set

    x0, xa = np.arange(2 * 50 * 3).reshape(2, 50, 3), 1000 + np.arange(2 * 30 * 3).reshape(2, 30, 3)
    y0, ya = x0[..., 0].astype(float), xa[..., 0].astype(float)
    x, y = retraining_set(x0, y0, xa, ya, 10, 0, np.random.default_rng(0))
    assert x.shape == (2, 80, 3) and np.array_equal(y, np.concatenate([y0, ya], axis=1))  # all of D
    x, y = retraining_set(x0, y0, xa, ya, 10, 25, np.random.default_rng(1))
    assert x.shape == (2, 35, 3) and np.array_equal(x[:, -10:], xa[:, -10:]), "every new sample"
    old = {tuple(row) for row in x[0, :25]}
    assert len(old) == 25 and old <= {tuple(row) for row in np.concatenate([x0, xa[:, :20]], axis=1)[0]}
    again, _ = retraining_set(x0, y0, xa, ya, 10, 25, np.random.default_rng(1))
    assert np.array_equal(x, again) and np.array_equal(y[:, :25], x[..., 0][:, :25])
    with pytest.raises(QbotLabError, match="replay"):
        TrainingConfig(replay=-1)


def test_a_training_started_from_another_s_d0_stage_equals_one_from_scratch(trained, config, tmp_path):
    from qbot_lab.diagnosis.training.dagger import start_from

    root, d0, _ = trained
    quick = dataclasses.replace(TINY, rollout_tier="mixed", beta=1.0, beta_decay=1.0)  # as training/quick.toml
    scratch = train(d0, config, tmp_path / "scratch", quick).log
    start_from(root / "model", tmp_path / "seeded")
    messages = []
    seeded = train(d0, config, tmp_path / "seeded", quick, progress=messages.append).log
    assert "resuming after epoch 0" in messages and not any("choosing" in m for m in messages)  # no expert fit
    for name in ("expert.json", "novice_d0.pt", "dagger.pt", "round-001.pt", "aggregate-001.json"):
        assert (tmp_path / "scratch" / name).read_bytes() == (tmp_path / "seeded" / name).read_bytes(), name
    assert seeded["epochs"][0]["copied_from"] == "model" and seeded["expert_orders"] == scratch["expert_orders"]
    assert "expert_fit" not in seeded["breakdown_s"]  # the copied stage is not this training's time
    for rollout in json.loads((tmp_path / "seeded" / "aggregate-001.json").read_text()):
        taken = rollout["samples"]  # beta = 1: every sample both decide, agreeing or not: one unbroken stretch
        assert len(taken) > d0[0].samples // 2 and taken == list(range(taken[0], taken[0] + len(taken)))


def test_the_final_novice_can_be_the_mean_of_the_last_rounds_networks(trained, config, tmp_path):
    from qbot_lab.diagnosis.training.dagger import start_from

    root, d0, _ = trained
    start_from(root / "model", tmp_path / "model")
    settings = dataclasses.replace(TINY, dagger_epochs=3, average_rounds=2)
    messages = []
    log = train(d0, config, tmp_path / "model", settings, progress=messages.append).log
    final, rounds = Novice.load(tmp_path / "model"), [Novice.load(tmp_path / "model", f"round-00{r}") for r in (2, 3)]
    for name, value in final.net.state_dict().items():
        theirs = [r.net.state_dict()[name] for r in rounds]
        expected = (theirs[0] + theirs[1]) / 2 if name.startswith(("weights", "biases")) else theirs[1]
        torch.testing.assert_close(value, expected, rtol=0, atol=1e-7)  # parameters averaged, scaling kept
    assert not torch.equal(final.net.weights[0], rounds[1].net.weights[0])
    assert log["averaged"]["rounds"] == [2, 3] and final.checkpoint_["averaged"]["rounds"] == [2, 3]
    assert any("mean of rounds 2-3" in m for m in messages)
    assert final.detector_levels_ != rounds[1].detector_levels_  # calibrated again on the averaged networks
    with pytest.raises(QbotLabError, match="average_rounds"):
        TrainingConfig(average_rounds=0)


def test_each_dagger_round_retrains_at_the_decayed_learning_rate(trained, config, tmp_path, monkeypatch):
    from qbot_lab.diagnosis.training.dagger import start_from

    root, d0, _ = trained
    start_from(root / "model", tmp_path / "model")
    asked, partial_fit = [], Novice.partial_fit

    def recorded(self, *args, **kwargs):
        asked.append(kwargs["lr"])
        return partial_fit(self, *args, **kwargs)

    monkeypatch.setattr(Novice, "partial_fit", recorded)
    train(d0, config, tmp_path / "model", dataclasses.replace(TINY, dagger_epochs=2, lr_decay=0.5))
    assert asked == [TINY.lr * 0.5, TINY.lr * 0.25]
    for bad in (0.0, 1.5, float("nan"), True):
        with pytest.raises(QbotLabError, match="lr_decay"):
            TrainingConfig(lr_decay=bad)


def test_a_delay_too_short_for_the_lag_search_is_named_by_the_late_link_offline_and_online(trained, config):
    from qbot_lab.diagnosis.models import load_model
    from qbot_lab.diagnosis.operators.holds import late_links
    from qbot_lab.sim.experiment import simulate

    root, _, _ = trained
    model = load_model(root / "model")
    expert, novice = model["transmissibility_extended"], Novice.load(root / "model")
    searched = [op.lag_range_ for h in expert.hypotheses_ for op in h.operators if op.lag_input]
    (run,) = simulate(config.replace(fault={"name": "delay", "delay": {"delay": [0.2, 0.2], "links": [1]}}), [5])
    assert min(low for low, _ in searched) > 2, "0.2 s lies below every lag the delay operators search"
    late = late_links(run.msg_seq, novice.params.window)
    assert late[0, novice.params.window :].all() and not late[1].any()
    assert expert.predict([run]) == ["delay"]
    closed = expert.class_norms(run, target=2)[[expert.classes_.index(c) for c in ("motor", "fdi")]]
    assert np.isinf(closed[:, late[0]]).all() and not np.isinf(closed[:, ~late[0]]).any()
    decided, robots = novice.site_decisions(run)
    at_receiver = late[0] & (robots == 2)
    assert at_receiver.any() and (decided[at_receiver] == novice.classes_.index("delay")).all()
    online = OnlineClassifier(novice, run.robots)
    streamed = [online.step(run.v[:, k], run.yaw_rate[:, k], run.gyro[:, k], run.msg_seq[:, k]).index
                for k in range(run.samples)]
    assert np.array_equal(streamed, novice.decisions(run))
