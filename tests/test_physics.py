"""The simulated QBot 2e against what the real robot does (sources in assets/mjcf/qbot2e/README.md)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import drive

from qbot_lab.sim.control import COUNTS_PER_WHEEL_TURN


def test_equal_wheel_commands_drive_straight_over_10_m(one_robot):
    drive(one_robot, 34.0, v=0.3)  # 0.3 m/s for 34 s: just over 10 m
    x, y, heading = one_robot.poses()[0, 0]
    assert x > 10.0
    assert abs(y) < 0.01, f"lateral offset {y:.4f} m over {x:.1f} m"
    assert abs(np.degrees(heading)) < 0.5, f"heading drift {np.degrees(heading):.3f} deg"


def test_zero_command_does_not_creep(one_robot):
    start = one_robot.poses()[0, 0].copy()
    drive(one_robot, 10.0)
    moved = one_robot.poses()[0, 0] - start
    assert np.hypot(*moved[:2]) < 1e-3, f"crept {np.hypot(*moved[:2]) * 1000:.3f} mm in 10 s"
    assert abs(moved[2]) < 1e-3


def test_commanded_turn_rate_is_reached(one_robot):
    samples = drive(one_robot, 3.0, v=0.1, omega=1.0)
    measured = np.mean([s.yaw_rate[0, 0] for s in samples[-10:]])
    heading = np.unwrap([s.pose[0, 0, 2] for s in samples])
    true_rate = (heading[-1] - heading[-11]) / 1.0
    assert measured == pytest.approx(1.0, abs=0.02)
    assert true_rate == pytest.approx(1.0, abs=0.05), "the body turns at the rate its encoders report"


def test_top_speed_saturates_near_0_7_m_s(one_robot):
    samples = drive(one_robot, 3.0, v=1.5)
    top = np.mean([s.v[0, 0] for s in samples[-10:]])
    true_speed = np.diff([s.pose[0, 0, 0] for s in samples[-11:]]).mean() / 0.1
    assert 0.65 <= top <= 0.72, f"top speed {top:.3f} m/s"
    assert true_speed == pytest.approx(top, abs=0.01), "no wheel slip at top speed"


def test_wheel_loop_step_response_settles_within_half_a_second(one_robot):
    """A 0.3 m/s step: within 2 % of the set-point after 0.5 s, and stays there."""
    samples = drive(one_robot, 2.0, v=0.3)
    v = np.array([s.v[0, 0] for s in samples])
    t = np.array([s.time for s in samples])
    settled = np.abs(v - 0.3) <= 0.02 * 0.3 + 1e-3  # 2 % band, plus one encoder quantum
    assert settled[t >= 0.5 + 1e-9].all(), dict(zip(t.round(1), v.round(4)))
    assert not settled[0], "the first sample is still rising (the loop is not instantaneous)"


def test_right_wheel_disturbance_turns_the_robot(one_robot):
    samples = drive(one_robot, 5.0, v=0.1, right_offset=0.05)
    yaw = np.mean([s.yaw_rate[0, 0] for s in samples[-20:]])
    expected = 0.05 / one_robot.geometry.track  # right wheel 0.05 m/s faster: CCW turn
    assert yaw == pytest.approx(expected, rel=0.1)
    assert np.degrees(samples[-1].pose[0, 0, 2]) > 30


def test_encoder_speeds_are_quantised(one_robot):
    samples = drive(one_robot, 5.0, v=0.123)
    v = np.array([s.v[0, 0] for s in samples])
    quantum = 0.5 * one_robot.geometry.wheel_radius * 2 * np.pi / COUNTS_PER_WHEEL_TURN / 0.1
    steps = v / quantum
    assert np.allclose(steps, np.round(steps), atol=1e-6), "speeds are whole counts per sample"
    assert len(np.unique(np.round(steps[-20:]))) >= 2, "steady speed dithers between count levels"
    assert np.mean(v[-20:]) == pytest.approx(0.123, abs=quantum)
