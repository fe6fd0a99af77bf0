"""The one console entry, ``grammargrasp``: subcommands by pipeline stage.

Each subcommand lives in ``grammargrasp.commands.<name>`` as ``register(subparsers)``, which adds its
parser and sets ``func`` to a thin wrapper over a plain library function. Errors that mean bad input
(:class:`~grammargrasp.errors.InputError`) print one line on stderr and exit with code 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys

from .commands.outputs import check_outputs
from .errors import InputError
from .parallel import RunsFailed

# Order is the order of ``grammargrasp --help``; each module defines register(subparsers).
COMMAND_MODULES = [
    "data",
    "show",
    "grasp",
    "train",
    "evaluate",
    "explore",
    "design",
    "design_compare",
    "adapt",
    "reproduce",
    "sweep",
    "bench",
    "demo",
]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # usage errors: one line, exit 2
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="grammargrasp",
        description=(
            "Grammarization-based grasping: voxelized CAD targets and fingertip designs, three "
            "autoencoders fused into one latent space, and a PoWER agent that explores it, with every "
            "grasp executed in MuJoCo. Run the stages in the order the README gives."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(f"grammargrasp.commands.{name}").register(sub)
    return parser


NUMBER_LIST = re.compile(r"^-\.?\d[\d.eE+-]*(,[-+]?[\d.eE+-]+)+$")
"""A comma-separated list of numbers that starts with a minus sign, e.g. ``-0.015,-0.005,0.01``."""


def join_negative_values(argv: list[str]) -> list[str]:
    """``--opt -0.01,0.02`` -> ``--opt=-0.01,0.02``: argparse reads a comma-separated value that starts
    with a minus sign as an option; the poses the commands print start that way (a single negative
    number argparse handles itself)."""
    out: list[str] = []
    for a in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and NUMBER_LIST.match(a):
            out[-1] = f"{out[-1]}={a}"
        else:
            out.append(a)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(join_negative_values(sys.argv[1:] if argv is None else list(argv)))
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING, format="%(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        check_outputs(args)
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"grammargrasp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except RunsFailed as exc:
        print(f"grammargrasp {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"grammargrasp {args.command}: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
