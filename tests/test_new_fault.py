"""Adding a fault class is one new file: a class registered from this test file alone runs through
``simulate`` (the API, the command line and a TOML table of its own) and ``dataset``, with no other change."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from qbot_lab.cli import main
from qbot_lab.config import check_non_negative
from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import InlineExecutor
from qbot_lab.errors import ConfigError
from qbot_lab.runs import load_run
from qbot_lab.sim.experiment import simulate
from qbot_lab.sim.faults import Fault, FaultEffects, FaultRealization, fault_names, register, unregister


@dataclass(frozen=True)
class WobbleSettings:
    """A sinusoid of ``amplitude`` m/s and ``frequency`` Hz on the left wheel's command of ``robot``."""

    amplitude: float = 0.04
    frequency: float = 0.5
    robot: int = 3

    def __post_init__(self) -> None:
        check_non_negative("fault.wobble.amplitude", self.amplitude)


class Wobble(Fault):
    name = "wobble"
    Settings = WobbleSettings

    def realize(self, rng, config, grid):
        settings = config.fault.wobble
        phase = float(rng.uniform(0, 2 * np.pi))
        effects = FaultEffects.none(grid)
        effects.wheel_offset[:, settings.robot - 1, 0] = settings.amplitude * np.sin(
            2 * np.pi * settings.frequency * grid.ticks + phase)
        return FaultRealization({"location": f"qbot{settings.robot}", "robot": settings.robot, "phase": phase},
                                effects)

    def check(self, config, span):
        if config.fault.wobble.robot > config.platoon.robots:
            raise ConfigError("fault.wobble.robot is not in the platoon")


@pytest.fixture
def wobble():
    register(Wobble)
    yield
    unregister("wobble")


def test_a_registered_class_is_a_choice_and_runs(wobble, config):
    assert "wobble" in fault_names()
    (run,) = simulate(config.replace(sim={"duration": 10.0}, fault={"name": "wobble", "wobble": {"robot": 2}}), [4])
    assert run.label == "wobble" and run.meta["fault"]["robot"] == 2
    assert run.meta["config"]["fault"]["wobble"] == {"amplitude": 0.04, "frequency": 0.5, "robot": 2}
    yaw = np.abs(run.yaw_rate).max(axis=1)
    assert yaw[1] > 0.1 and yaw[1] > 10 * max(yaw[0], yaw[2]), f"the wobbling robot turns, the others do not: {yaw}"
    with pytest.raises(ConfigError, match="wobble.robot"):
        config.replace(fault={"name": "wobble", "wobble": {"robot": 7}})
    with pytest.raises(ConfigError, match="fault.wobble.amplitude"):
        config.replace(fault={"wobble": {"amplitude": -1.0}})


def test_the_command_line_and_a_toml_table_know_it(wobble, tmp_path, capsys):
    toml = tmp_path / "wobble.toml"
    toml.write_text("[fault.wobble]\namplitude = 0.02\n")
    out = tmp_path / "run.npz"
    assert main(["simulate", "--fault", "wobble", "--duration", "5", "--config", str(toml), "--out", str(out)]) == 0
    run = load_run(out)
    assert run.label == "wobble" and run.meta["config"]["fault"]["wobble"]["amplitude"] == 0.02
    assert "fault wobble" in capsys.readouterr().out


def test_a_dataset_holds_it(wobble, tmp_path, config):
    spec = DatasetSpec(config=config.replace(sim={"duration": 5.0}), classes=("none", "wobble"), per_class=2)
    generate(tmp_path / "data", spec, InlineExecutor())
    dataset = Dataset(tmp_path / "data")
    assert sorted(dataset.labels) == ["none", "none", "wobble", "wobble"]
    runs = [dataset.run(i) for i in range(len(dataset))]
    assert {r.meta["fault"].get("robot") for r in runs if r.label == "wobble"} == {3}
    dataset.verify()


def test_unregistered_it_is_unknown_again(config):
    assert "wobble" not in fault_names()
    with pytest.raises(ConfigError, match="unknown fault 'wobble'"):
        config.replace(fault={"name": "wobble"})
