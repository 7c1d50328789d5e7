"""Where the model files are: resolved from the installed package, never from the working directory."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from qbot_lab.errors import AssetError

__all__ = ["ASSETS", "asset_path", "ROBOT_XML", "SCENE_XML", "ARENA_XML", "TRAINING", "training_preset", "PRESETS",
           "experiment_preset", "config_path"]

#: The package's asset folder (a link to the repository's top-level ``assets/``; a copy in a wheel).
ASSETS = Path(__file__).resolve().parent / "assets"

#: The packaged training configurations (a link to the repository's top-level ``training/``).
TRAINING = Path(__file__).resolve().parent / "training"

#: The packaged experiment presets, ``design`` and ``lab`` (a link to the repository's top-level ``presets/``).
PRESETS = Path(__file__).resolve().parent / "presets"

ROBOT_XML = "mjcf/qbot2e/qbot2e.xml"
SCENE_XML = "mjcf/qbot2e/scene.xml"
ARENA_XML = "mjcf/arena.xml"


def asset_path(relative: str, root: Path | None = None) -> Path:
    """Absolute path of an asset such as ``"mjcf/qbot2e/qbot2e.xml"``; raises naming the path it tried."""
    path = (ASSETS if root is None else Path(root)) / relative
    if not path.is_file():
        raise AssetError(f"missing model asset: {path}")
    return path


def _preset(folder: Path, name: str, kind: str) -> Path:
    path = folder / f"{name}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in folder.glob("*.toml")))
        raise AssetError(f"no {kind} preset {name!r} ({path}); known: {known}")
    return path


def training_preset(name: str) -> Path:
    """The packaged training TOML ``training/<name>.toml`` (``quick``, ``paper``, ``lab``, ``loop``, ``add_class``,
    ``cav``)."""
    return _preset(TRAINING, name, "training")


def experiment_preset(name: str) -> Path:
    """The packaged experiment TOML ``presets/<name>.toml`` (``design``, ``lab``)."""
    return _preset(PRESETS, name, "experiment")


def config_path(text: str | Path, preset: Callable[[str], Path] = experiment_preset) -> Path:
    """A TOML given as a path or as a preset's name (``design``, ``lab`` for experiments; pass
    ``preset=training_preset`` for trainings): a bare name is a preset, a name with a suffix or a folder a file."""
    path = Path(text)
    if path.suffix or len(path.parts) > 1:
        return path
    return preset(str(text))
