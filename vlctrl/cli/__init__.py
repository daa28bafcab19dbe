"""The ``vlctrl`` command line: one module per subcommand, errors as one line and an exit code.

Exit codes: 0 success, 2 bad input (any `VlctrlError`), 3 a run diverged
(its metrics are still written), 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

from vlctrl.errors import VlctrlError

__all__ = ["COMMANDS", "main"]

# Subcommand modules under vlctrl.cli, in the order `vlctrl --help` lists them.
COMMANDS = ("run", "model", "tune", "list", "inspect", "bench", "validate", "reproduce")
# A command's module, where its name would shadow a standard-library module.
_MODULES = {"inspect": "inspect_log"}


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors: no usage dump, just what is wrong and where to look."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(command: str | None = None) -> ArgumentParser:
    """The parser, each subcommand registered by its module (only ``command``'s, if given).

    A command's module may import what its run needs (MuJoCo, numba): naming
    the command imports that module alone, so ``vlctrl list`` stays light.
    """
    parser = ArgumentParser(
        prog="vlctrl",
        description="Reproduce and benchmark the virtual-link controller of Sutar et al. (2013) "
        "on MuJoCo.",
    )
    from vlctrl import __version__

    parser.add_argument("--version", action="version", version=f"vlctrl {__version__}")
    subparsers = parser.add_subparsers(
        dest="command", metavar="COMMAND", parser_class=ArgumentParser
    )
    for name in (command,) if command in COMMANDS else COMMANDS:
        importlib.import_module(f"vlctrl.cli.{_MODULES.get(name, name)}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``vlctrl`` console script."""
    words = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(next((w for w in words if not w.startswith("-")), None))
    args = parser.parse_args(words)
    if getattr(args, "handler", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.handler(args))
    except VlctrlError as exc:
        print(f"vlctrl {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"vlctrl {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
