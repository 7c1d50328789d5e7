"""The eight classic baselines on run-level features: they fit, predict and repeat themselves."""

from __future__ import annotations

import numpy as np
import pytest

from qbot_lab.diagnosis.baselines import BASELINES, fit_baselines, make_baseline, run_features
from qbot_lab.errors import QbotLabError
from qbot_lab.sim.experiment import simulate


@pytest.fixture(scope="module")
def runs(config):
    cfg = config.replace(sim={"duration": 20.0})
    return [run for name in ("motor", "fdi", "delay") for run in simulate(cfg.replace(fault={"name": name}),
                                                                           list(range(30)))]


def test_features_are_finite_and_show_the_faults(runs):
    x = np.stack([run_features(run) for run in runs])
    assert x.shape == (90, 28) and np.all(np.isfinite(x))
    labels = np.array([run.label for run in runs])
    yaw_std = x[:, [9, 12, 15]].max(axis=1)  # yaw-rate standard deviations of the three robots
    assert yaw_std[labels == "motor"].min() > 5 * yaw_std[labels != "motor"].max()
    lags = x[:, [18, 23]].max(axis=1)  # best-alignment lags of the two followers (s)
    assert lags[labels == "delay"].min() >= 1.0 > lags[labels != "delay"].max()


def test_all_eight_fit_predict_and_repeat(runs):
    models = fit_baselines(runs, seed=0)
    assert set(models) == set(BASELINES)
    x = np.stack([run_features(run) for run in runs])
    again = fit_baselines(runs, seed=0)
    for key, model in models.items():
        predicted = model.predict(x)
        assert set(predicted) <= {"motor", "fdi", "delay"}
        assert np.array_equal(predicted, again[key].predict(x)), key
    with pytest.raises(KeyError, match="unknown baseline"):
        make_baseline("deep_forest")
    with pytest.raises(QbotLabError, match="more than 28 training runs per class"):
        fit_baselines(runs[:20] + runs[30:50] + runs[60:80])
