"""The lab tier: each departure visible in the signals of a run made for it, the design tier unchanged."""

from __future__ import annotations

import dataclasses
import hashlib

import mujoco
import numpy as np
import pytest

from qbot_lab.cli import main
from qbot_lab.errors import ConfigError
from qbot_lab.sim.config import ExperimentConfig, lab_tier, load_config
from qbot_lab.sim.experiment import Experiment, simulate
from qbot_lab.sim.lab import LabConfig

ONE = ExperimentConfig().replace(sim={"duration": 4.0}, platoon={"robots": 1})
G = 9.81


def drive(config: ExperimentConfig, v: float, seeds=(0,)):
    """Runs of ``config`` with every robot told to hold forward speed ``v`` (m/s) from rest."""
    experiment = Experiment(config, runs=len(seeds))
    experiment.reset(list(seeds))
    while not experiment.done:
        experiment.step(v_des=np.full((len(seeds), config.platoon.robots), v))
    return experiment.records()


def true_speed(run) -> np.ndarray:
    """Speed of each robot's base from its true pose, over each sample period (m/s)."""
    step = np.diff(run.pose[..., :2], axis=1)
    return np.hypot(step[..., 0], step[..., 1]) / 0.1


def signals_digest(runs) -> str:
    h = hashlib.sha256()
    for run in runs:
        for name in ("v", "yaw_rate", "v_des", "pose", "msg_seq"):
            h.update(getattr(run, name).tobytes())
    return h.hexdigest()[:16]


#: Digests of 10 s design-tier runs (seeds 5 and 6) made by the testbed before the lab tier existed (commit
#: b11a3f8's parent). The motor fault's run, whose robot turns, ends in other last bits on an AMD EPYC than on the
#: machine that first recorded it: that commit gives the second digest there, so both are its.
BEFORE_THE_LAB = {"none": {"6d92a5ef3afd7f8b"}, "motor": {"9ca8f0469e05a686", "03b44b05a5a73fc1"},
                  "fdi": {"181c618929a50da3"}, "delay": {"454b19b95517fce7"}, "dos": {"5878ae200d21a2ba"}}


@pytest.mark.skipif(mujoco.__version__ != "4.0.1", reason="digests recorded with MuJoCo 4.0.1")
@pytest.mark.parametrize("fault", sorted(BEFORE_THE_LAB))
def test_design_tier_runs_are_bit_identical_to_before_the_lab(fault):
    config = ExperimentConfig().replace(sim={"duration": 10.0}, fault={"name": fault})
    assert signals_digest(simulate(config, [5, 6])) in BEFORE_THE_LAB[fault]


def test_design_preset_is_the_default_and_lab_turns_every_departure_on():
    assert load_config("design") == ExperimentConfig()
    assert not ExperimentConfig().lab.enabled
    lab = load_config("lab")
    off = [f.name for f in dataclasses.fields(LabConfig) if not getattr(lab.lab, f.name)]
    assert off == []
    assert lab.channel.reference_link and lab.channel.jitter_tail > 0 and lab.channel.burst_enter > 0
    assert lab.tolerance.motor_constant > ExperimentConfig().tolerance.motor_constant
    assert lab.tolerance.wheel_mismatch > 0
    # lab_tier keeps what the lab does not change
    moved = lab_tier(ExperimentConfig().replace(sim={"duration": 20.0}, fault={"name": "fdi"}))
    assert moved.sim.duration == 20.0 and moved.fault.name == "fdi" and moved.lab == lab.lab


def test_a_slipping_wheel_reads_faster_than_the_robot_moves_and_friction_bounds_the_acceleration():
    for mu in (1.0, 0.1):
        run = drive(ONE.replace(lab={"wheel_friction": [mu, mu]}), 0.6)[0]
        speed = true_speed(run)[0]
        slip = run.v[0, 1:] - speed
        acceleration = np.diff(speed) / 0.1
        if mu == 1.0:
            assert slip.max() < 0.05  # encoder quantisation and the 0.1 s averaging only
        else:
            assert slip.max() > 0.2  # the tyres spin: the encoders run ahead of the robot
            # the floor can push the robot at most mu g (the wheels carry part of its weight)
            assert acceleration.max() <= mu * G * 1.05


def test_dead_zone_and_drive_friction_stop_a_wheel_under_their_threshold():
    # proportional control only: a 0.02 m/s set-point asks for 0.09 V, under either threshold
    gentle = ONE.replace(controller={"ki": 0.0})
    moved = {}
    for name, lab in (("design", {}), ("dead_zone", {"dead_zone": 0.5}), ("friction", {"drive_friction": 0.11})):
        config = gentle.replace(lab=lab) if lab else gentle
        moved[name] = np.ptp(drive(config, 0.02)[0].pose[0, :, 0])
    assert moved["design"] > 0.005
    assert moved["dead_zone"] < 1e-4  # the robot only settles on its wheels
    assert moved["friction"] < 1e-3
    # above the threshold the robot moves
    assert np.ptp(drive(ONE.replace(lab={"dead_zone": 0.5}), 0.2)[0].pose[0, :, 0]) > 0.3


def test_the_top_speed_falls_with_the_battery():
    top = {}
    for volts in (13.0, 16.0):
        run = drive(ONE.replace(lab={"battery": [volts, volts]}), 2.0)[0]  # beyond what either can reach
        top[volts] = run.v[0, -10:].mean()
    assert top[13.0] < 0.9 * top[16.0]
    assert top[13.0] / top[16.0] == pytest.approx(13.0 / 16.0, abs=0.06)  # no-load speed scales with voltage
    sagging = drive(ONE.replace(lab={"battery": [16.0, 16.0], "internal_resistance": 1.0}), 2.0)[0]
    assert sagging.v[0, -10:].mean() < top[16.0]


def test_a_healthy_lab_robot_drifts_in_heading_as_kobuki_odometry_does_and_a_design_robot_does_not():
    config = ExperimentConfig().replace(fault={"name": "none"})
    drift = {}
    for tier, cfg in (("design", config), ("lab", lab_tier(config))):
        runs = simulate(cfg, list(range(6)))
        heading = np.array([np.abs(r.pose[:, -1, 2] - r.pose[:, 0, 2]) for r in runs])
        metres = np.array([true_speed(r).sum(axis=1) * 0.1 for r in runs])
        drift[tier] = np.degrees(heading) / metres  # deg per m driven
    assert np.median(drift["design"]) < 0.01 and drift["design"].max() < 0.05  # symmetric robots barely turn
    # Kobuki's gyro-fused odometry: 0.13-0.18 deg/m on a square path; the lab adds slip on top
    assert 3 * np.median(drift["design"]) < np.median(drift["lab"]) < 0.18
    assert drift["lab"].max() < 0.3


def test_link_statistics_in_meta_match_the_channel_configured():
    config = lab_tier(ExperimentConfig()).replace(sim={"duration": 100.0})
    channel = config.channel
    runs = simulate(config, list(range(8)))
    links = [link for r in runs for link in (r.meta["reference_channel"], *r.meta["channel"])]
    sent = sum(link["sent"] for link in links)
    bad = channel.burst_enter / (channel.burst_enter + channel.burst_leave)  # stationary share of bad messages
    in_burst = sum(link["sent_in_burst"] for link in links) / sent
    assert in_burst == pytest.approx(bad, abs=4 * np.sqrt(bad / sent) + 0.004)
    lost = sum(link["lost"] for link in links) / sent
    expected = channel.loss + bad * channel.burst_loss
    assert lost == pytest.approx(expected, abs=4 * np.sqrt(expected / sent) + 0.001)
    mean_latency = np.mean([link["latency_mean_s"] for link in links])
    assert mean_latency == pytest.approx(channel.latency + channel.jitter_tail + bad * channel.burst_latency,
                                         rel=0.1)
    assert all(link["latency_p99_s"] > channel.latency + 3 * channel.jitter_tail for link in links)


def test_the_reference_reaches_qbot1_over_the_lab_wifi():
    run = simulate(lab_tier(ExperimentConfig()).replace(sim={"duration": 20.0}), [3])[0]
    held = run.v_des[0, 1:]  # what qbot1 used over each sample, against what the computer sent
    assert not np.array_equal(held, run.v_ref[1:])
    assert np.mean(held == run.v_ref[1:]) > 0.8  # mostly on time, late or lost in bursts


def test_the_gyro_records_yaw_rate_with_its_bias_noise_and_quantum():
    config = lab_tier(ExperimentConfig()).replace(sim={"duration": 20.0}, fault={"name": "motor"})
    lab = config.lab
    run = simulate(config, [4])[0]
    # the gyro feeds nothing back: the same run with an ideal gyro moves the same and records the true rate
    ideal = simulate(config.replace(lab={"gyro_noise": 0.0, "gyro_bias": 0.0, "gyro_scale": 0.0,
                                         "gyro_resolution": 0.0}), [4])[0]
    assert np.array_equal(run.pose, ideal.pose)
    quantum = np.radians(lab.gyro_resolution)
    assert np.allclose(run.gyro / quantum, np.round(run.gyro / quantum), atol=1e-6)
    sigma = np.radians(lab.gyro_noise) * np.sqrt(0.5 / lab.sensor_period)
    scale = np.array(run.meta["lab"]["gyro_scale"])[:, None]
    error = run.gyro - (1 + scale) * ideal.gyro
    bias = np.radians(run.meta["lab"]["gyro_bias_deg_s"])
    assert np.allclose(error.mean(axis=1), bias, atol=4 * sigma / np.sqrt(run.samples) + quantum)
    assert np.allclose(error.std(axis=1), sigma, rtol=0.15)
    # the design tier's gyro is ideal: in a steady turn it reads what the encoders do
    turning = ONE.replace(sim={"duration": 6.0})
    experiment = Experiment(turning)
    experiment.reset([0])
    while not experiment.done:
        experiment.step(v_des=np.full((1, 1), 0.2), omega_des=np.full((1, 1), 0.5))
    design = experiment.records()[0]
    assert design.gyro[0, 30:].mean() == pytest.approx(0.5, rel=0.02)
    assert design.gyro[0, 30:].mean() == pytest.approx(design.yaw_rate[0, 30:].mean(), rel=0.01)


def test_each_observation_carries_the_gyro_reading_the_run_records():
    config = lab_tier(ExperimentConfig()).replace(sim={"duration": 3.0}, fault={"name": "motor"})
    experiment = Experiment(config, runs=2)
    seen = [experiment.reset([4, 5]).gyro]
    while not experiment.done:
        seen.append(experiment.step().gyro)
    recorded = np.stack([run.gyro for run in experiment.records()])  # (runs, robots, samples)
    assert np.array_equal(np.stack(seen, axis=-1), recorded)  # what a driver reads online, bit for bit


def test_a_lab_run_is_the_same_whatever_runs_beside_it_and_however_many_threads():
    config = lab_tier(ExperimentConfig()).replace(sim={"duration": 10.0}, fault={"name": "delay"})
    alone = simulate(config, [7])[0]
    together = simulate(config, [3, 7], threads=2)[1]
    assert signals_digest([alone]) == signals_digest([together])
    assert np.array_equal(alone.gyro, together.gyro)


@pytest.mark.parametrize("toml, message", [
    ("[lab]\nwheel_friction = [-0.2, 0.5]\n", "lab.wheel_friction"),
    ("[channel]\nburst_loss = 1.5\n", "channel.burst_loss"),
    ("[channel]\nloss = 1.0\n", "channel.loss"),
    ("[lab]\nbattery = [14.0, 16.0]\ndead_zone = 15.0\n", "lab.dead_zone"),
    ("[lab]\ndead_zone = 20.0\n", "lab.dead_zone"),
    ("[lab]\nsensor_period = 0.015\n", "lab.sensor_period"),
    ("[lab]\nbackload = 1.0\n", "backload"),
])
def test_bad_lab_settings_are_one_line_exit_2_and_nothing_written(tmp_path, capsys, toml, message):
    path = tmp_path / "bad.toml"
    path.write_text(toml)
    out = tmp_path / "run.npz"
    assert main(["simulate", "--config", str(path), "--duration", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists()


def test_presets_by_name_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "run.npz"
    assert main(["simulate", "--config", "lab", "--duration", "2", "--seed", "1", "--out", str(out)]) == 0
    assert main(["simulate", "--config", "moon", "--duration", "2", "--out", str(out)]) == 2
    assert "moon" in capsys.readouterr().err


def test_lab_config_refuses_a_dead_zone_above_the_battery():
    with pytest.raises(ConfigError, match="lab.dead_zone"):
        LabConfig(battery=(12.0, 14.0), dead_zone=12.5)


def test_a_dataset_with_a_dead_zone_above_the_supply_is_refused_before_anything_is_written(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text("[lab]\ndead_zone = 20.0\n")  # no battery: the supply is the actuators' 14.8 V
    out = tmp_path / "data"
    assert main(["dataset", "--config", str(path), "--per-class", "1", "--duration", "10", "--out", str(out)]) == 2
    assert "lab.dead_zone" in capsys.readouterr().err
    assert not out.exists()


def test_training_takes_its_rollouts_from_the_tier_it_is_told():
    from qbot_lab.diagnosis.training.config import TrainingConfig, load_training_config, rollout_config
    from qbot_lab.errors import QbotLabError

    lab = load_training_config("lab")  # the packaged preset, by name
    assert lab.rollout_tier == "lab" and load_training_config("quick").rollout_tier == "mixed"
    config = ExperimentConfig().replace(sim={"duration": 20.0})
    assert rollout_config(config, TrainingConfig()) is config  # the design tier
    moved = rollout_config(config, lab)
    assert moved.lab.enabled and moved.sim.duration == 20.0
    with pytest.raises(QbotLabError, match="rollout_tier"):
        TrainingConfig(rollout_tier="moon")


def test_mixed_rollouts_spread_over_tiers_by_seed_and_replay_alike():
    from qbot_lab.diagnosis.training.config import MIXED_LAB_SCALES, TrainingConfig, rollout_config
    from qbot_lab.diagnosis.training.rollouts import rollouts

    config = ExperimentConfig().replace(sim={"duration": 3.0})
    tiers = rollout_config(config, TrainingConfig(rollout_tier="mixed"))
    assert len(tiers) == len(MIXED_LAB_SCALES) and tiers[0] is config and tiers[2] == lab_tier(config)
    pair = tiers[:2]  # the design tier and half the lab's departures
    runs = rollouts(pair, ["motor", "fdi"], 8, seed=5, epoch=1, threads=1)
    seeds = [run.meta["seed"] for run in runs]
    assert {s % 2 for s in seeds} == {0, 1}  # both tiers met
    for run in runs:  # each run is its tier's run of its seed, whichever tier its neighbours were in
        alone = simulate(pair[run.meta["seed"] % 2].replace(fault={"name": run.label}), [run.meta["seed"]])[0]
        np.testing.assert_array_equal(run.v, alone.v)


def test_rollouts_can_spread_over_weaker_faults_in_every_tier():
    from qbot_lab.diagnosis.training.config import MIXED_LAB_SCALES, TrainingConfig, rollout_config
    from qbot_lab.errors import QbotLabError
    from qbot_lab.sim.config import fault_scaled

    config = ExperimentConfig().replace(sim={"duration": 3.0})
    tiers = rollout_config(config, TrainingConfig(rollout_tier="mixed", rollout_fault_scales=(0.5, 1.0)))
    assert len(tiers) == 2 * len(MIXED_LAB_SCALES) and tiers[1] is config and tiers[5] == lab_tier(config)
    assert tiers[0].fault.motor.amplitude == 0.5 * config.fault.motor.amplitude
    assert tiers[4].fault.fdi.amplitude == 0.5 * config.fault.fdi.amplitude and tiers[4].lab.enabled
    assert tiers[0].fault.delay == config.fault.delay  # the delay class has no amplitude
    weaker = rollout_config(config, TrainingConfig(rollout_fault_scales=(0.25,)))  # one tier: no tuple
    assert weaker == fault_scaled(config, 0.25) and weaker.fault.fdi.amplitude == 0.25 * config.fault.fdi.amplitude
    for bad in ((), (0.0,), (float("nan"),), (0.5, 0.5)):
        with pytest.raises(QbotLabError, match="rollout_fault_scales"):
            TrainingConfig(rollout_fault_scales=bad)


def test_experts_can_read_the_gyro_instead_of_the_encoders_yaw_rate():
    import dataclasses as dc

    from qbot_lab.diagnosis.expert.classifier import extended_expert
    from qbot_lab.diagnosis.training.config import TrainingConfig
    from qbot_lab.diagnosis.operators.fir import signal
    from qbot_lab.errors import QbotLabError

    config = ExperimentConfig().replace(sim={"duration": 20.0})
    runs = [run for fault in ("motor", "fdi", "delay") for run in
            simulate(config.replace(fault={"name": fault}), list(range(8)))]
    expert = extended_expert(["motor", "fdi", "delay"], yaw_signal="g").fit(runs)
    inputs = {name for h in expert.hypotheses_ for op in h.operators for name in (op.output, *op.inputs)}
    assert {"g2", "g3"} <= inputs and not any(name.startswith("w") for name in inputs)
    assert np.array_equal(signal(runs[0], "g2"), runs[0].gyro[1])
    with pytest.raises(QbotLabError, match="gyro"):
        signal(dc.replace(runs[0], gyro=None), "g2")
    assert TrainingConfig(yaw="gyro").yaw == "gyro"
    with pytest.raises(QbotLabError, match="training.yaw"):
        TrainingConfig(yaw="compass")
