"""Where the model files are: resolved from the installed package, never from the working directory."""

from __future__ import annotations

from pathlib import Path

from qbot_lab.errors import AssetError

__all__ = ["ASSETS", "asset_path", "ROBOT_XML", "SCENE_XML", "ARENA_XML", "TRAINING", "training_preset"]

#: The package's asset folder (a link to the repository's top-level ``assets/``; a copy in a wheel).
ASSETS = Path(__file__).resolve().parent / "assets"

#: The packaged training configurations (a link to the repository's top-level ``training/``).
TRAINING = Path(__file__).resolve().parent / "training"

ROBOT_XML = "mjcf/qbot2e/qbot2e.xml"
SCENE_XML = "mjcf/qbot2e/scene.xml"
ARENA_XML = "mjcf/arena.xml"


def asset_path(relative: str, root: Path | None = None) -> Path:
    """Absolute path of an asset such as ``"mjcf/qbot2e/qbot2e.xml"``; raises naming the path it tried."""
    path = (ASSETS if root is None else Path(root)) / relative
    if not path.is_file():
        raise AssetError(f"missing model asset: {path}")
    return path


def training_preset(name: str) -> Path:
    """The packaged training TOML ``training/<name>.toml`` (``quick``, ``paper``, ``add_class``)."""
    path = TRAINING / f"{name}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in TRAINING.glob("*.toml")))
        raise AssetError(f"no training preset {name!r} ({path}); known: {known}")
    return path
