"""Resumable output folders: a long job (a dataset, a reproduction, a sweep, a closed-loop study) keeps what it was
asked for in one JSON file of its folder, so that the same command resumes it and any other is refused with one
line instead of mixing two jobs' results; and the JSON files such folders hold, read with one clear error."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from qbot_lab.errors import QbotLabError

__all__ = ["claim_folder", "with_defaults", "read_json", "read_kind", "as_json"]


def as_json(value: Any) -> Any:
    """``value`` as it reads back from JSON (tuples become lists, keys strings), for comparing with a saved one."""
    return json.loads(json.dumps(value))


def read_json(path: Path, error: type[QbotLabError] = QbotLabError) -> Any:
    """The JSON value in ``path``; raises ``error`` naming the file when it cannot be read or parsed."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{path} is unreadable ({exc})") from None


def read_kind(path: Path, kind: str, parse: Callable[[dict], Any], what: str,
              error: type[QbotLabError] = QbotLabError) -> Any | None:
    """``parse`` of the JSON object in ``path`` whose ``kind`` is ``kind`` (a file of a model folder), or None where
    there is no such file; raises ``error`` naming it as ``what`` when it is unreadable, of another kind, or lacks
    what ``parse`` reads."""
    path = Path(path)
    if not path.is_file():
        return None
    data = read_json(path, error)
    try:
        if not isinstance(data, dict) or data.get("kind") != kind:
            raise KeyError("kind")
        return parse(data)
    except (KeyError, TypeError, ValueError, AttributeError, QbotLabError) as exc:
        raise error(f"{path} is not {what} (corrupt, or lacks {exc})") from None


def with_defaults(saved: Any, defaults: Any) -> Any:
    """``saved`` with every key of ``defaults`` (nested mappings, placed as in ``saved``) that it lacks added at its
    default: a job saved before a setting existed ran as that setting's default runs."""
    if not isinstance(saved, dict) or not isinstance(defaults, dict):
        return saved
    filled = {key: with_defaults(value, defaults.get(key)) for key, value in saved.items()}
    return {**{key: value for key, value in defaults.items() if key not in saved}, **filled}


def claim_folder(out: Path, marker: str, asked: Any, kind: str, error: type[QbotLabError] = QbotLabError,
                 key: str | None = "asked", differs: str = "", defaults: Any = None) -> Any | None:
    """Make ``out`` the folder of the job ``asked`` (a JSON value): returns what ``out/marker`` holds where the same
    job was begun there (to resume), or None for a new job (``out`` created, empty or absent before).

    ``marker`` holds ``asked`` under ``key`` (or is ``asked`` itself, with ``key`` None); a key it lacks that
    ``defaults`` holds (:func:`with_defaults`) reads as that default. Refused with ``error``: a marker that asked
    otherwise (``differs`` says how), an unreadable one, and a non-empty folder without one."""
    out = Path(out)
    path = out / marker
    if path.exists():
        try:
            saved = read_json(path, error)
        except error as exc:
            raise error(f"{exc}; choose another --out") from None
        try:
            earlier = saved if key is None else saved[key]
        except (KeyError, TypeError):
            raise error(f"{path} is unreadable (no {key!r}); choose another --out") from None
        if with_defaults(earlier, as_json(defaults)) != as_json(asked):
            raise error(f"{out} holds a {kind} asked otherwise{f' ({differs})' if differs else ''}; "
                        "choose another --out")
        return saved
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise error(f"{out} is not empty and holds no {kind}; choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise error(f"cannot create {out}: {exc.strerror or exc}") from None
    return None
