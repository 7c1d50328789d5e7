"""FIR transmissibility identification on systems whose true transmissibility is known."""

from __future__ import annotations

import numpy as np
import pytest

from qbot_lab.data.metrics import best_lag
from qbot_lab.diagnosis.operators.fir import FIRTransmissibility, windowed_norm
from qbot_lab.errors import QbotLabError
from qbot_lab.runs import Run


def make_run(v: np.ndarray, yaw: np.ndarray | None = None, label: str = "none") -> Run:
    robots, samples = v.shape
    return Run(t=np.arange(samples) * 0.1, v=v, yaw_rate=np.zeros_like(v) if yaw is None else yaw,
               v_ref=v[0], v_des=v, pose=np.zeros((robots, samples, 3)), msg_seq=np.zeros((robots - 1, samples)),
               label=label, meta={"seed": 0})


def follower_runs(rng, count=4, samples=501, a=0.8, noise=0.0):
    """v2 is white noise; v3 follows it through a first-order lag: v3(k) = a v3(k-1) + (1 - a) v2(k-1).
    Then v2(k) = (v3(k+1) - a v3(k)) / (1 - a): a transmissibility with one noncausal tap."""
    runs = []
    for _ in range(count):
        v2 = rng.standard_normal(samples)
        v3 = np.zeros(samples)
        for k in range(1, samples):
            v3[k] = a * v3[k - 1] + (1 - a) * v2[k - 1]
        v1 = rng.standard_normal(samples)
        v2_measured = v2 + noise * rng.standard_normal(samples)
        runs.append(make_run(np.stack([v1, v2_measured, v3])))
    return runs


def test_recovers_known_noncausal_taps_noise_free():
    runs = follower_runs(np.random.default_rng(0))
    op = FIRTransmissibility("v2", ("v1", "v3"), d=3, r=3).fit(runs)
    expected = np.zeros((7, 2))
    expected[3 - 1, 1] = 1 / 0.2  # H_{-1} on v3(k + 1)
    expected[3, 1] = -0.8 / 0.2  # H_0 on v3(k)
    assert op.taps_ == pytest.approx(expected, abs=1e-8)
    estimate, valid = op.predict(runs[0])
    assert estimate[valid] == pytest.approx(runs[0].v[1][valid], abs=1e-8)
    assert np.isnan(estimate[: valid.start]).all() and np.isnan(estimate[valid.stop :]).all()


def test_recovers_taps_with_measurement_noise():
    runs = follower_runs(np.random.default_rng(1), count=20, noise=0.1)
    op = FIRTransmissibility("v2", ("v1", "v3"), d=3, r=3).fit(runs)
    assert op.taps_[2, 1] == pytest.approx(5.0, abs=0.05)
    assert op.taps_[3, 1] == pytest.approx(-4.0, abs=0.05)
    assert np.abs(np.delete(op.taps_.ravel(), [2 * 2 + 1, 3 * 2 + 1])).max() < 0.05


def test_the_noncausal_part_matters():
    """Theory: recovering a leader's speed from its follower needs the follower's future (d >= 1)."""
    rng = np.random.default_rng(2)
    train, test = follower_runs(rng, 4), follower_runs(rng, 2)

    def rms(op):
        errors = []
        for run in test:
            estimate, valid = op.predict(run)
            errors.append(run.v[1][valid] - estimate[valid])
        return np.sqrt(np.mean(np.concatenate(errors) ** 2))

    causal = rms(FIRTransmissibility("v2", ("v3",), d=0, r=10).fit(train))
    noncausal = rms(FIRTransmissibility("v2", ("v3",), d=1, r=10).fit(train))
    assert noncausal < 1e-8
    assert causal > 0.5, "without future samples the white-noise leader cannot be recovered"


def test_lag_aware_operator_realigns_each_run():
    rng = np.random.default_rng(3)
    runs = []
    for lag in (12, 25, 7):
        v1 = rng.standard_normal(501)
        v2 = np.concatenate([np.zeros(lag), v1[:-lag]])
        runs.append(make_run(np.stack([v1, v2, rng.standard_normal(501)])))
    assert [best_lag(r.v[0], r.v[1], 40) for r in runs] == [12, 25, 7]
    plain = FIRTransmissibility("v2", ("v1",), d=2, r=2).fit(runs)
    aware = FIRTransmissibility("v2", ("v1",), d=2, r=2, lag_input="v1").fit(runs)
    for run in runs:
        estimate, valid = aware.predict(run)
        assert estimate[valid][40:] == pytest.approx(run.v[1][valid][40:], abs=1e-8)
    assert np.abs(plain.taps_).max() < 0.2, "one fixed FIR cannot serve three delays"


def test_windowed_norm_is_5_20():
    e = np.array([np.nan, 1.0, 2.0, 2.0, 1.0, np.nan])
    out = windowed_norm(e, 2)
    assert out[1] == pytest.approx(3.0) and out[2] == pytest.approx(3.0)
    assert np.isnan(out[[0, 3, 4, 5]]).all()


def test_bad_input_is_refused_clearly():
    rng = np.random.default_rng(4)
    runs = follower_runs(rng, 2)
    short = follower_runs(rng, 1, samples=300)[0]
    op = FIRTransmissibility("v2", ("v1", "v3"), d=3, r=3)
    with pytest.raises(QbotLabError, match="different lengths"):
        op.fit([*runs, short])
    bad = follower_runs(rng, 1)[0]
    bad.v[1, 10] = np.nan
    with pytest.raises(QbotLabError, match="NaN"):
        op.fit([*runs, bad])
    with pytest.raises(QbotLabError, match="fewer than"):
        FIRTransmissibility("v2", ("v1",), d=300, r=300).fit(runs)
    with pytest.raises(QbotLabError, match="unknown signal"):
        FIRTransmissibility("v7", ("v1",)).fit(runs)
    with pytest.raises(QbotLabError, match="not fitted"):
        FIRTransmissibility("v2", ("v1",)).predict(runs[0])
