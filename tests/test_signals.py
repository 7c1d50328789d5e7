"""Band-limited white noise: held samples, exact maximum, reproducible from a Generator."""

from __future__ import annotations

import numpy as np
import pytest

from qbot_lab.signals import band_limited_noise


def test_maximum_is_exactly_the_amplitude_and_samples_are_held():
    signal = band_limited_noise(np.random.default_rng(1), duration=50.0, amplitude=0.15, period=0.5)
    t = np.arange(501) * 0.1
    values = signal(t)
    assert np.abs(values).max() == pytest.approx(0.15, abs=1e-15)
    assert len(signal.values) == 100
    blocks = values[:500].reshape(-1, 5)  # 0.5 s holds of five 0.1 s samples
    assert np.all(blocks == blocks[:, :1])
    assert len(np.unique(values)) > 50


def test_low_frequency_fault_over_one_run_is_one_constant_sample():
    signal = band_limited_noise(np.random.default_rng(2), duration=50.0, amplitude=0.05, period=50.0)
    values = signal(np.arange(501) * 0.1)
    assert np.all(np.abs(values) == pytest.approx(0.05))
    assert len(np.unique(values)) == 1


def test_same_generator_state_gives_same_signal():
    a = band_limited_noise(np.random.default_rng(7), duration=10.0, amplitude=1.0, period=1.0)
    b = band_limited_noise(np.random.default_rng(7), duration=10.0, amplitude=1.0, period=1.0)
    assert np.array_equal(a.values, b.values)


@pytest.mark.parametrize("kwargs", [{"period": 0.0}, {"amplitude": -1.0}, {"duration": float("nan")}])
def test_bad_arguments_are_refused(kwargs):
    args = {"duration": 1.0, "amplitude": 1.0, "period": 1.0} | kwargs
    with pytest.raises(ValueError):
        band_limited_noise(np.random.default_rng(0), **args)
