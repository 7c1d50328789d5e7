"""The ``qbot-lab`` command line: one module per command group (:mod:`.runs`, :mod:`.data`, :mod:`.recordings`,
:mod:`.diagnosis`, :mod:`.study`, :mod:`.viz`, :mod:`.cav`); handlers parse and print, the library does the work.
Bad input exits 2 with one line."""

from __future__ import annotations

import argparse
import sys

from qbot_lab.blas import one_thread
from qbot_lab.cli import cav, data, diagnosis, recordings, runs, study, viz
from qbot_lab.cli.args import Parser
from qbot_lab.errors import QbotLabError

__all__ = ["main", "build_parser"]

#: The command groups, in the order their commands are listed by ``qbot-lab --help``.
GROUPS = (runs, data, recordings, diagnosis, study, viz, cav)


def build_parser() -> argparse.ArgumentParser:
    """The ``qbot-lab`` parser with every group's commands."""
    parser = Parser(prog="qbot-lab", description="The QBot 2e platoon fault-classification testbed.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for group in GROUPS:
        group.register(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``qbot-lab`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with one_thread():  # numpy's BLAS: the same bits on any machine (qbot_lab.blas)
            args.handler(args)
    except QbotLabError as exc:
        print(f"qbot-lab {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into a pager or head that closed early
        return 0
    except KeyboardInterrupt:
        if args.command == "view":
            return 0
        kept = {"dataset": "finished runs are kept: run the same command to resume",
                "reproduce": "finished stages are kept: run the same command to resume"}.get(args.command,
                                                                                         "nothing was written")
        print(f"qbot-lab {args.command}: interrupted; {kept}", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
