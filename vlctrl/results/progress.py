"""A progress bar for a long run, on a terminal only: a `Recorder` that draws simulated time.

``vlctrl run`` hands one to the loop when stderr is a terminal; piped or captured, nothing is
drawn (a log file gets no carriage returns). It draws at most a few times a second, and
clears its line when the run finishes, so the summary that follows stands alone.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO

from vlctrl.recording import Recording, Sample

__all__ = ["ProgressBar"]

_WIDTH = 30  # characters of the bar
_REDRAW_S = 0.25  # seconds of wall clock between redraws at most


class ProgressBar:
    """Simulated time against the run's duration, drawn on ``stream``.

    Args:
        label: What runs, before the bar (``vlctrl run``).
        duration: The run's length [s].
        steps: Its control steps.
        stride: A stride the loop already returns to Python at (the log's), so that the
            bar costs no extra returns; the bar samples at a multiple of it.
        stream: Where to draw (default stderr).
    """

    def __init__(
        self, label: str, duration: float, steps: int, stride: int, stream: TextIO | None = None
    ) -> None:
        self.label = label
        self.duration = duration
        self.stream = stream if stream is not None else sys.stderr
        base = max(int(stride), 1)
        self.every = base * max(1, math.ceil(steps / 200 / base))  # about 200 samples a run
        self._last = 0.0
        self._drawn = False

    @staticmethod
    def wanted(stream: TextIO | None = None) -> bool:
        """Whether to draw at all: only on a terminal."""
        target = stream if stream is not None else sys.stderr
        try:
            return target.isatty()
        except (AttributeError, ValueError):
            return False

    def record(self, sample: Sample) -> None:
        now = time.monotonic()
        if now - self._last < _REDRAW_S:
            return
        self._last = now
        share = min(max(sample.t / self.duration, 0.0), 1.0) if self.duration > 0 else 1.0
        filled = round(share * _WIDTH)
        bar = "#" * filled + "-" * (_WIDTH - filled)
        self._write(f"\r{self.label} [{bar}] {sample.t:.2f} / {self.duration:g} s")
        self._drawn = True

    def finish(self, recording: Recording) -> None:
        if self._drawn:
            self._write("\r" + " " * (len(self.label) + _WIDTH + 30) + "\r")

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # a closed terminal: the run goes on without its bar
            self._drawn = False
