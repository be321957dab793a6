"""The ``laserbench`` command: parse, call, print. No logic a test would need lives here.

Each subcommand is a module in :mod:`laserbench.sim.cli` with ``add_parser(subparsers)`` and
``run(args) -> int``; heavy imports happen inside ``run`` so that ``--help`` stays fast.
Exit codes (shared/CONVENTIONS.md): 0 success, 2 bad input, 3 no answer.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from laserbench.algorithms.errors import BadInput, NoAnswer

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS = ["demo", "render", "detect", "estimate", "calibrate", "sweep", "dataset", "gate",
            "export", "land", "mission"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's usage errors are bad input too: exit 2, one line
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="laserbench", description="Laser-vision landing test bench "
                     "(Dougherty & Lee, JGCD 2016).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"laserbench.sim.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"laserbench.sim.cli.{name}":
                continue  # subcommand not built yet
            raise
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except BadInput as exc:
        print(f"laserbench {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except NoAnswer as exc:
        print(f"laserbench {args.command}: no answer: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"laserbench {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
