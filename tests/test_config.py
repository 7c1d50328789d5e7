"""Configuration: defaults of the paper's experiment, strict keys, validated values, TOML loading."""

from __future__ import annotations

import pytest

from qbot_lab.config import from_mapping, to_mapping
from qbot_lab.errors import ConfigError
from qbot_lab.sim.config import ExperimentConfig, load_config


def test_defaults_are_the_papers_experiment():
    cfg = ExperimentConfig()
    assert cfg.sim.samples == 501
    assert cfg.reference.amplitude == 0.15
    assert cfg.platoon.robots == 3
    assert cfg.substeps == 2 and cfg.ticks_per_sample == 10


def test_round_trip_through_mappings():
    cfg = ExperimentConfig().replace(sim={"duration": 10}, reference={"period": 1.0})
    assert from_mapping(to_mapping(cfg), ExperimentConfig) == cfg
    assert cfg.sim.duration == 10.0 and isinstance(cfg.sim.duration, float)


@pytest.mark.parametrize(
    "values, message",
    [
        ({"sim": {"duration": -1.0}}, "sim.duration must be positive"),
        ({"sim": {"duration": float("nan")}}, "must be finite"),
        ({"sim": {"duration": 10.05}}, "whole number of sample times"),
        ({"sim": {"bogus": 1}}, "unknown configuration key sim.'bogus'"),
        ({"bogus": {}}, "unknown configuration key 'bogus'"),
        ({"reference": {"amplitude": "fast"}}, "must be a number"),
        ({"fault": {"name": "gremlins"}}, "unknown fault 'gremlins'"),
        ({"platoon": {"robots": 0}}, "platoon.robots"),
        ({"platoon": {"spacing": 0.1}}, "overlap"),
        ({"sim": {"timestep": 0.003}}, "whole number of sim.timestep"),
    ],
)
def test_bad_values_are_refused_with_a_clear_message(values, message):
    with pytest.raises(ConfigError, match=message.replace("'", ".").replace("(", r"\(")):
        from_mapping(values, ExperimentConfig)


def test_load_config_from_toml(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[sim]\nduration = 20\n[reference]\namplitude = 0.1\n")
    cfg = load_config(path)
    assert cfg.sim.duration == 20.0 and cfg.reference.amplitude == 0.1
    path.write_text("[sim\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(path)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "none.toml")
