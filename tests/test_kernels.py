"""The compiled wheel loop and measurement give the numpy loop's bits, and leave MuJoCo's callbacks as found."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from qbot_lab.errors import SimulationError
from qbot_lab.sim.config import ExperimentConfig, load_config
from qbot_lab.sim.experiment import Experiment
from qbot_lab.sim.control import counts_to_speed, encoder_counts
from qbot_lab.sim.kernels import data_offsets, planar_poses, sample_measurement
from qbot_lab.sim.testbed import Testbed as Platoon  # (not collected as a test class)


def drive_both(config: ExperimentConfig, samples: int, runs: int = 3):
    """The same commands (speeds, turn rates, motor-fault offsets, changing every tick, and encoders that lose
    counts from a third and again from two thirds of the way) through the compiled and the numpy wheel loop;
    returns each testbed's measurements and final state."""
    rng = np.random.default_rng(5)
    ticks = config.ticks_per_sample
    commands = [(rng.uniform(-0.3, 0.8, (ticks, runs, 3)), rng.uniform(-1, 1, (ticks, runs, 3)),
                 rng.normal(0, 0.1, (ticks, runs, 3, 2))) for _ in range(samples)]
    mass = 1 + 0.1 * rng.uniform(-1, 1, (runs, 3))
    encoders = {k: rng.uniform(0.7, 1.0, (runs, 3, 2)) for k in (samples // 3, 2 * samples // 3)}
    results = []
    for compiled, threads in ((False, 1), (True, 2)):
        testbed = Platoon(config, runs=runs, threads=threads, compiled=compiled)
        testbed.set_tolerances(mass, np.ones((runs, 3, 2)), np.ones((runs, 3, 2)))
        measurements = [testbed.reset()]
        for k, c in enumerate(commands):
            if k in encoders:
                testbed.scale_encoders(encoders[k])
            measurements.append(testbed.advance(*c))
        results.append((measurements, testbed._qpos.copy(), testbed._qvel.copy()))
    return results


def test_compiled_wheel_loop_gives_the_numpy_loops_bits():
    (numpy_m, numpy_q, numpy_v), (compiled_m, compiled_q, compiled_v) = drive_both(ExperimentConfig(), 60)
    assert np.array_equal(numpy_q, compiled_q) and np.array_equal(numpy_v, compiled_v)
    for a, b in zip(numpy_m, compiled_m):
        for name in ("v", "yaw_rate", "pose", "true_yaw_rate"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.abs(numpy_m[-1].v).max() > 0.1, "the robots moved"


def test_the_callback_is_installed_only_while_stepping():
    testbed = Platoon(ExperimentConfig())
    testbed.reset()
    before = mujoco.get_mjcb_control()
    testbed.advance(np.full((1, 3), 0.3), 0.0)
    assert mujoco.get_mjcb_control() is before
    ctrl = testbed._ctrl.copy()
    testbed.batch.forward()  # the flag is down between samples: a forward pass runs no controller tick
    assert np.array_equal(testbed._ctrl, ctrl)


def test_data_offsets_are_distinct_pointer_slots():
    offsets = data_offsets()
    assert len(set(offsets)) == 3 and all(o % 8 == 0 and o > 0 for o in offsets)


def test_measurement_kernel_matches_the_numpy_formulas():
    testbed = Platoon(ExperimentConfig(), runs=2)
    rng = np.random.default_rng(1)
    qpos, qvel = rng.normal(size=(2, testbed.model.nq)) * 50, rng.normal(size=(2, testbed.model.nv))
    for root in testbed._root_qpos:
        qpos[:, root + 3 : root + 7] /= np.linalg.norm(qpos[:, root + 3 : root + 7], axis=1, keepdims=True)
    previous = np.floor(rng.uniform(-1e5, 1e5, (2, 3, 2)))
    counts, v, yaw_rate, pose, true_yaw_rate, finite = sample_measurement(
        qpos, qvel, None, previous, testbed._wheel_qpos, testbed._root_qpos, testbed._yaw_dof, 0.1, testbed.geometry)
    assert finite and np.array_equal(counts, encoder_counts(qpos[:, testbed._wheel_qpos]))
    wheel = counts_to_speed(counts - previous, 0.1)
    r, track = testbed.geometry.wheel_radius, testbed.geometry.track
    assert np.array_equal(v, 0.5 * r * (wheel[..., 1] + wheel[..., 0]))
    assert np.array_equal(yaw_rate, r * (wheel[..., 1] - wheel[..., 0]) / track)
    assert np.array_equal(true_yaw_rate, qvel[:, testbed._yaw_dof])
    root = qpos[:, testbed._root_qpos[:, None] + np.arange(7)]
    w, x, y, z = np.moveaxis(root[..., 3:], -1, 0)
    assert np.array_equal(pose[..., :2], root[..., :2])
    assert np.array_equal(pose[..., 2], np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
    assert np.array_equal(planar_poses(qpos, testbed._root_qpos), pose)
    given = counts + 3  # counts the lab's drive train reports are taken as given
    assert np.array_equal(sample_measurement(qpos, qvel, given, previous, testbed._wheel_qpos, testbed._root_qpos,
                                             testbed._yaw_dof, 0.1, testbed.geometry)[0], given)
    qpos[1, 0] = np.nan
    assert not sample_measurement(qpos, qvel, None, previous, testbed._wheel_qpos, testbed._root_qpos,
                                  testbed._yaw_dof, 0.1, testbed.geometry)[-1]


def test_a_blown_up_state_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to MUJOCO_LOG.TXT in the working directory
    testbed = Platoon(ExperimentConfig())
    testbed.reset()
    testbed._qpos[0, 0] = np.nan
    with pytest.raises(SimulationError, match="physics failed"):
        testbed.advance(np.full((1, 3), 0.3), 0.0)


def test_compiled_lab_tier_loop_gives_the_numpy_loops_bits():
    """The lab's drive train in the callback: encoders every sensor packet, late and across the gear gap, the
    battery's sag, friction and dead band (and, without them, no band at all); a motor fault, and an encoder
    that loses counts from 3 s on."""
    lab = load_config("lab").replace(sim={"duration": 8.0})
    for departures, fault in (({}, {"name": "motor"}), ({}, {"name": "encoder", "onset": 3.0}),
                              ({"drive_friction": 0.0, "dead_zone": 0.0, "backlash": 0.0}, {"name": "motor"})):
        config = lab.replace(lab=departures, fault=fault)
        records = []
        for compiled in (False, True):
            experiment = Experiment(config, runs=2, threads=2 if compiled else 1, compiled=compiled)
            assert (experiment.testbed._kernel is not None) == compiled
            experiment.reset([3, 4])
            while not experiment.done:
                experiment.step()
            records.append(experiment.records())
        for a, b in zip(*records):
            for name in ("v", "yaw_rate", "gyro", "pose", "v_des", "msg_seq"):
                assert np.array_equal(getattr(a, name), getattr(b, name)), name
