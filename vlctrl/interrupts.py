"""Ctrl-C and SIGTERM as exceptions, held back while a product is being written.

The command line (`handle_signals`) turns SIGINT into `KeyboardInterrupt` and
SIGTERM into `Terminated`, a subclass of it, so every path that finishes a run
on Ctrl-C (the closed loop finishes its recorders, ``vlctrl run`` writes its
metrics) finishes it on SIGTERM too. Writers wrap what must not be cut in half
in `deferred`: a signal that arrives inside is held and raised when the block
ends. Once a run is finishing (`finishing`), further signals are only noted, so
pressing Ctrl-C again does not lose what is being written.

Outside `handle_signals` (vlctrl used as a library), `deferred` holds Ctrl-C
the same way if Python's own handler is installed, and leaves any other
handler alone.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from types import FrameType, TracebackType

__all__ = [
    "EXIT_CODES",
    "Terminated",
    "deferred",
    "exit_code",
    "finishing",
    "handle_signals",
    "received",
    "signal_name",
]

EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}  # 128 + the signal number


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C would be (so it is handled wherever Ctrl-C is)."""


@dataclass
class _State:
    installed: bool = False
    depth: int = 0  # nesting of `deferred` blocks
    finishing: bool = False  # a signal has been raised: later ones are only noted
    held: int | None = None  # a signal held by a `deferred` block, not raised yet
    first: int | None = None  # the first signal received


# The innermost `handle_signals` block's state last (a stack, for nested calls in tests).
_STATES = [_State()]


def _current() -> _State:
    return _STATES[-1]


def _after_fork_in_child() -> None:
    # A worker forked by a process pool is not the command: it gets Python's own handlers
    # back (a pool stops its workers with SIGTERM, which must stop them, not raise in them).
    if len(_STATES) > 1:
        del _STATES[1:]
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _exception(signum: int) -> KeyboardInterrupt:
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _handler(signum: int, frame: FrameType | None) -> None:
    state = _current()
    if state.first is None:
        state.first = signum
    if state.finishing:
        return
    if state.depth:
        state.held = state.held or signum
        return
    state.finishing = True
    raise _exception(signum)


@contextlib.contextmanager
def handle_signals(*, restore: bool = True) -> Iterator[None]:
    """Within the block, SIGINT raises KeyboardInterrupt and SIGTERM `Terminated`.

    Args:
        restore: Put the previous handlers back afterwards. The console script
            passes False: the process is about to exit, and a signal that comes
            while it does (a late Ctrl-C) is then ignored rather than turned into
            a traceback or a death by signal.

    Only the main thread can install handlers; elsewhere the block changes nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in EXIT_CODES}
    state = _State(installed=True)
    _STATES.append(state)
    for s in EXIT_CODES:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        if restore:
            for s, handler in previous.items():
                signal.signal(s, handler)
            _STATES.remove(state)
        else:
            # Nothing is left to interrupt. SIG_IGN, not our handler: Python's shutdown resets
            # a Python-level handler to the default, which would let a late Ctrl-C kill the
            # process after it has said how it ended.
            state.finishing = True
            for s in EXIT_CODES:
                signal.signal(s, signal.SIG_IGN)


class deferred:
    """Hold SIGINT/SIGTERM until the block is done, then raise the first one held.

    Nothing is raised at the end if the block itself raised, or if the run is
    already `finishing`. Blocks nest; the outermost one raises.
    """

    def __init__(self) -> None:
        self._library: list[int] | None = None

    def __enter__(self) -> None:
        state = _current()
        if state.installed:
            state.depth += 1
            return
        if (
            threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler
        ):
            held: list[int] = []
            self._library = held
            signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        state = _current()
        if self._library is not None:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            if self._library and kind is None:
                raise KeyboardInterrupt
            return
        if not state.installed:
            return
        state.depth -= 1
        if state.depth or state.held is None or state.finishing:
            return
        signum, state.held = state.held, None
        if kind is None:
            state.finishing = True
            raise _exception(signum)


@contextlib.contextmanager
def finishing() -> Iterator[None]:
    """From here on, signals are noted and never raised (a run is writing what it has).

    Use `received` afterwards to learn whether one came.
    """
    state = _current()
    was, state.finishing = state.finishing, True
    try:
        yield
    finally:
        state.finishing = was


def received() -> int | None:
    """The first signal received within `handle_signals`, or None."""
    return _current().first


def exit_code(error: KeyboardInterrupt) -> int:
    """130 for Ctrl-C, 143 for SIGTERM (128 + the signal's number, as a shell reports it)."""
    return EXIT_CODES[signal.SIGTERM if isinstance(error, Terminated) else signal.SIGINT]


def signal_name(error: KeyboardInterrupt) -> str:
    """How to name the interrupt in a message."""
    return "terminated (SIGTERM)" if isinstance(error, Terminated) else "interrupted (Ctrl-C)"
