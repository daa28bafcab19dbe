"""The ``vlctrl`` command line: one module per subcommand, errors as one line and an exit code.

Exit codes: 0 success, 2 bad input (a `VlctrlError`), 3 a run diverged (its
metrics are still written), 4 an output could not be written (a full disk),
130 interrupted (Ctrl-C), 143 terminated (SIGTERM), 141 the output pipe closed
(``vlctrl list | head -1``).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import re
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from vlctrl import interrupts
from vlctrl.errors import VlctrlError

__all__ = ["COMMANDS", "main"]

# Subcommand modules under vlctrl.cli, in the order `vlctrl --help` lists them, with the one
# line it shows for each. Only the command that runs is imported (the others pull in MuJoCo,
# numba, scipy's integrators, ...: seconds of start-up for nothing).
COMMANDS = {
    "run": "run one scenario and write its metrics",
    "model": "print the rendered MJCF of an arm",
    "tune": "find a controller's tuned gains by the documented sweep",
    "list": "list controllers, trajectories and gain sets",
    "inspect": "summarise a run's MCAP log and recompute its metrics from /tip",
    "bench": "run the benchmark matrix and write DIR/results.md",
    "validate": "compare MuJoCo with the bond-graph reference on one scenario",
    "reproduce": "reproduce the paper's three cases and write DIR/report.md",
    "results": "show, filter and compare results stores (runs.parquet of a bench or sweep)",
}
# A command's module, where its name would shadow a standard-library module.
_MODULES = {"inspect": "inspect_log"}


# A value that starts with a minus but is a number or a list of numbers ("-0.01,0.01",
# "-inf", "-1e-3"), which argparse would otherwise take for an unknown option.
_NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d|inf\b|nan\b|infinity\b)[\w.+\-,]*$", re.IGNORECASE)

EXIT_PIPE_CLOSED = 141  # 128 + SIGPIPE, what a shell reports for a writer whose reader left


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors: no usage dump, just what is wrong and where to look."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_VALUE

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(command: str | None = None) -> ArgumentParser:
    """The parser, each subcommand registered by its module.

    Args:
        command: Register only this subcommand in full (the others are listed, not
            imported); None registers every one, "" none.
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
    for name, summary in COMMANDS.items():
        if command is None or name == command:
            importlib.import_module(f"vlctrl.cli.{_MODULES.get(name, name)}").register(subparsers)
        else:
            subparsers.add_parser(name, help=summary)
    return parser


def _command_in(argv: Sequence[str]) -> str:
    """The subcommand ``argv`` names ("" if none): the first word that is not an option."""
    word = next((a for a in argv if not a.startswith("-")), "")
    return word if word in COMMANDS else ""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``vlctrl`` console script.

    Whatever happens, the outcome is an exit code and at most one line on
    stderr: Ctrl-C and SIGTERM at any moment (start-up included), a reader that
    closes the pipe, or memory running out.

    Args:
        argv: The arguments; None for the process's own command line, in which
            case main is the whole process, and its signal handlers stay in place
            to ignore a signal that arrives while the interpreter exits.
    """
    command = "vlctrl"
    with interrupts.handle_signals(restore=argv is not None):
        try:
            # [*argv], not list(argv): importing vlctrl.cli.list shadows `list` in this module.
            words = sys.argv[1:] if argv is None else [*argv]
            parser = build_parser(_command_in(words))
            args = parser.parse_args(words)
            if getattr(args, "handler", None) is None:
                parser.print_help()
                return 2
            command = f"vlctrl {args.command}"
            return int(args.handler(args))
        except VlctrlError as exc:
            _say(f"{command}: error: {exc}")
            return exc.exit_code
        except KeyboardInterrupt as exc:
            _say(f"{command}: {interrupts.signal_name(exc)}")
            return interrupts.exit_code(exc)
        except BrokenPipeError:
            _silence_stdout()
            return EXIT_PIPE_CLOSED
        except MemoryError:
            _say(f"{command}: error: out of memory (a shorter run, or a longer --dt, needs less)")
            return 2
        except Exception as exc:
            # A Ctrl-C inside an extension module's import comes back as its ImportError.
            interrupt = _interrupt_behind(exc)
            if interrupt is None:
                raise
            _say(f"{command}: {interrupts.signal_name(interrupt)}")
            return interrupts.exit_code(interrupt)


def _interrupt_behind(error: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C or SIGTERM that caused ``error`` (through its causes), if one did."""
    seen: set[int] = set()
    cause: BaseException | None = error
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return cause
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return None


def _say(line: str) -> None:
    """One line on stderr, never a second failure (stderr itself may be a closed pipe)."""
    with contextlib.suppress(OSError, ValueError):
        print(line.replace("\n", " "), file=sys.stderr, flush=True)


def _silence_stdout() -> None:
    # Python flushes stdout at exit; with the reader gone that would fail again, loudly.
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
