"""Numbers that describe a run: tracking error, gaps between robots, heading drift."""

from __future__ import annotations

import numpy as np

from qbot_lab.runs import Run

__all__ = ["best_lag", "tracking_rms", "tracking_lag", "min_gaps", "robot_diameter", "summary"]

#: Kobuki base diameter in m (collision cylinder radius 0.176 m): centres closer than this have collided.
robot_diameter = 0.352


def _targets(run: Run) -> np.ndarray:
    """What each robot is meant to track: the reference for qbot1, its predecessor's speed for the others."""
    return np.vstack([run.v_ref[None], run.v[:-1]])


def best_lag(source: np.ndarray, target: np.ndarray, max_lag: int) -> int:
    """The delay in samples (0..max_lag) that best aligns ``target`` with ``source`` (least mean square): the one
    lag search of the package (run summaries, the experts' delay-aware operators, the baselines' features)."""
    n = len(source)
    errors = [np.mean((target[lag:] - source[: n - lag]) ** 2) for lag in range(max_lag + 1)]
    return int(np.argmin(errors))


def tracking_lag(run: Run, max_lag: float = 1.0) -> np.ndarray:
    """Per robot, the lag in s (a whole number of samples, at most half the run) that best aligns its speed
    with its target."""
    dt = run.t[1] - run.t[0]
    target = _targets(run)
    most = min(int(round(max_lag / dt)), run.samples // 2)
    return np.array([best_lag(target[i], run.v[i], most) for i in range(run.robots)]) * dt


def tracking_rms(run: Run, lag: float | np.ndarray = 0.0) -> np.ndarray:
    """Per robot, the RMS difference in m/s between its speed and its target delayed by ``lag`` s."""
    dt = run.t[1] - run.t[0]
    target = _targets(run)
    shifts = np.broadcast_to(np.round(np.asarray(lag) / dt).astype(int), (run.robots,))
    return np.array([np.sqrt(np.mean((run.v[i, s:] - target[i, : run.samples - s]) ** 2)) for i, s in
                     enumerate(shifts)])


def min_gaps(run: Run) -> np.ndarray:
    """Per pair of neighbours (qbot1-qbot2, qbot2-qbot3, ...), the smallest centre distance in m over the run."""
    xy = run.pose[:, :, :2]
    return np.linalg.norm(xy[:-1] - xy[1:], axis=-1).min(axis=1)


def _short(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_short(v) for v in value) + "]"
    return str(value)


def summary(run: Run) -> str:
    """A one-screen text summary of a run."""
    cfg = run.meta["config"]
    fault = run.meta["fault"]
    params = ", ".join(f"{k}={_short(v)}" for k, v in fault.items() if k != "name") or "no parameters"
    lag = tracking_lag(run, max_lag=4.0)
    raw, aligned = tracking_rms(run), tracking_rms(run, lag)
    gaps = min_gaps(run)
    lines = [
        f"run: seed {run.meta['seed']}, {run.t[-1]:.1f} s, {run.samples} samples at {cfg['sim']['sample_time']} s, "
        f"fault {fault['name']} ({params})",
        f"reference: band-limited noise, max {cfg['reference']['amplitude']} m/s, hold {cfg['reference']['period']} s",
        f"{'robot':<7}{'tracks':<10}{'max|v| m/s':>11}{'rms err m/s':>13}{'lag s':>7}{'rms@lag':>9}"
        f"{'max|yaw| rad/s':>16}{'heading end deg':>17}{'x, y end m':>16}",
    ]
    for i in range(run.robots):
        target = "reference" if i == 0 else f"qbot{i}"
        x, y, heading = run.pose[i, -1]
        lines.append(
            f"qbot{i + 1:<3}{target:<10}{np.abs(run.v[i]).max():>11.3f}{raw[i]:>13.4f}{lag[i]:>7.1f}"
            f"{aligned[i]:>9.4f}{np.abs(run.yaw_rate[i]).max():>16.4f}{np.degrees(heading):>17.2f}"
            f"{x:>9.2f},{y:>6.2f}"
        )
    if "channel" in run.meta:
        lines.append("V2V: " + "; ".join(
            f"qbot{i + 1}->qbot{i + 2} {c['sent']} sent, {c['lost']} lost, {c['duplicated']} duplicated, "
            f"{c['discarded_late']} discarded late" for i, c in enumerate(run.meta["channel"])))
    if "reference_channel" in run.meta:
        c = run.meta["reference_channel"]
        lines.append(f"reference link (computer->qbot1): {c['sent']} sent, {c['lost']} lost, "
                     f"{c['sent_in_burst']} in bad spells, latency mean {1e3 * (c['latency_mean_s'] or 0):.1f} ms, "
                     f"p99 {1e3 * (c['latency_p99_s'] or 0):.1f} ms")
    if "lab" in run.meta:
        lab = run.meta["lab"]
        friction = [f for wheels in lab["wheel_friction"] for f in wheels if f is not None]
        battery = f"battery {lab['battery_v']:.2f} V" if lab["battery_v"] is not None else "fixed supply"
        spread = f", tyre friction {min(friction):.2f}-{max(friction):.2f}" if friction else ""
        lines.append(f"lab tier: {battery}{spread}, gyro bias up to "
                     f"{max(abs(b) for b in lab['gyro_bias_deg_s']):.3f} deg/s")
    lines.append("closest approach (centre distance, m): " + ", ".join(
        f"qbot{i + 1}-qbot{i + 2} {g:.3f}" for i, g in enumerate(gaps)) + f"  (contact below {robot_diameter})")
    return "\n".join(lines)
