"""The progress bar of `vlctrl run`: on a terminal only, and it changes no number."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import cast

import numpy as np
import pytest

from vlctrl.cli import main
from vlctrl.recording import Recording, Sample
from vlctrl.results import progress
from vlctrl.results.progress import ProgressBar


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _sample(t: float) -> Sample:
    zero = np.zeros(3)
    return Sample(step=int(t * 1e4), t=t, q=zero, qd=zero, tau=zero, diagnostics={})


def test_the_bar_draws_simulated_time_and_clears_its_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(progress, "_REDRAW_S", 0.0)
    screen = _Terminal()
    bar = ProgressBar("vlctrl run", 2.0, 20_000, 10, stream=screen)
    assert bar.every == 100  # about 200 samples, a multiple of the stride given
    bar.record(_sample(0.5))
    bar.record(_sample(2.0))
    drawn = screen.getvalue()
    assert "\rvlctrl run [" + "#" * 8 + "-" * 22 + "] 0.50 / 2 s" in drawn
    assert "[" + "#" * 30 + "] 2.00 / 2 s" in drawn
    bar.finish(cast(Recording, None))  # the bar reads nothing of the recording
    assert screen.getvalue().endswith("\r") and not ProgressBar.wanted(io.StringIO())


def test_a_run_on_a_terminal_shows_it_and_its_numbers_are_the_same(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "--duration", "0.2", "--window", "0.1", "--no-figures"]
    assert main([*argv, "--out", str(tmp_path / "piped")]) == 0
    assert "[" not in capsys.readouterr().err  # not a terminal: nothing drawn
    monkeypatch.setattr(progress, "_REDRAW_S", 0.0)
    screen = _Terminal()
    monkeypatch.setattr("sys.stderr", screen)
    assert main([*argv, "--out", str(tmp_path / "shown")]) == 0
    assert "vlctrl run [" in screen.getvalue() and "/ 0.2 s" in screen.getvalue()
    shown, piped = (
        json.loads((tmp_path / name / "metrics.json").read_text()) for name in ("shown", "piped")
    )
    for record in (shown, piped):
        record.pop("wall_time_s")
    assert shown == piped
