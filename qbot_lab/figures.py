"""Figures: matplotlib without a display, saved atomically as PNG."""

from __future__ import annotations

import io
from pathlib import Path

from qbot_lab.runs import write_bytes

__all__ = ["pyplot", "save_png"]


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed); imported only when a figure is drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path: Path, dpi: int = 110) -> None:
    """Write ``fig`` to ``path`` as PNG, atomically, and close it."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    pyplot().close(fig)
    write_bytes(Path(path), buffer.getvalue())
