"""Ctrl-C and SIGTERM at any moment (issue 11, defects 5a-5c): one line, exit 130 or 143,
and a run directory that reads back: metrics.json (status interrupted), scenario.toml,
model.xml and a complete run.mcap.

Most tests send real signals to a ``vlctrl run`` subprocess; the moments that are too
short to hit from outside (figure writing, the final writes) are hit from inside, by
raising the signal in the process at that moment.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from vlctrl.cli import main
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.results.log_reader import read_log

LONG = ["--duration", "300", "--window", "0.5", "--no-figures"]  # stopped long before its end
TIMEOUT = 300  # s; generous, the machine is shared


def cli_command() -> list[str]:
    script = Path(sys.executable).parent / "vlctrl"
    return [str(script)] if script.exists() else [sys.executable, "-m", "vlctrl"]


def start(*argv: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*cli_command(), *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def wait_until(condition: Callable[[], bool], process: subprocess.Popen[str]) -> None:
    deadline = time.monotonic() + TIMEOUT
    while not condition():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.005)


def loop_running(out: Path) -> Callable[[], bool]:
    """True once the log has written its first chunk: the closed loop is stepping."""

    def check() -> bool:
        return any(p.stat().st_size > 0 for p in out.glob(".run.mcap.*.tmp"))

    return check


def finish(process: subprocess.Popen[str]) -> tuple[int, str, str]:
    out, err = process.communicate(timeout=TIMEOUT)
    return process.returncode, out, err


def check_one_line(err: str, starts: str) -> None:
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(starts), err


def check_readable_run(out: Path, status: str = "interrupted") -> dict[str, Any]:
    """The directory of a stopped run: every product readable, nothing half-written left."""
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if n.endswith(".tmp") or n == ".vlctrl.lock"], names
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == status, metrics["reason"]
    scenario = scenario_from_mapping(tomllib.loads((out / "scenario.toml").read_text()))
    assert (out / "model.xml").read_text().startswith("<mujoco")
    log = read_log(out / "run.mcap")
    assert not log.truncated and not log.damaged
    assert log.scenario == scenario
    assert log.metadata["status"]["status"] in (status, "completed")
    return metrics


# -- start-up ----------------------------------------------------------------------------


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc to time it")
@pytest.mark.parametrize(
    ("signum", "code", "line", "loaded"),
    [
        (signal.SIGINT, 130, "vlctrl run: interrupted (Ctrl-C)", "mujoco"),
        (signal.SIGINT, 130, "vlctrl run: interrupted (Ctrl-C)", "llvmlite"),
        (signal.SIGTERM, 143, "vlctrl run: terminated (SIGTERM)", "mujoco"),
    ],
)
def test_a_signal_during_start_up_is_one_line_and_writes_nothing(
    signum: int, code: int, line: str, loaded: str, tmp_path: Path
) -> None:
    out = tmp_path / "r"
    process = start("run", *LONG, "--out", str(out))
    # Inside the imports (which `vlctrl run` makes once its flags are read), once this library
    # is loaded: MuJoCo's and
    # numba's imports take seconds.
    maps = Path(f"/proc/{process.pid}/maps")
    wait_until(lambda: loaded in maps.read_text(errors="replace"), process)
    process.send_signal(signum)
    returncode, stdout, err = finish(process)
    assert returncode == code, err
    check_one_line(err, line)
    assert stdout == ""
    # Interrupted before the run claimed its directory, nothing is written; a signal in the
    # imports the loop makes (numba's, once the inputs are written) leaves a readable run.
    if out.exists():
        check_readable_run(out)


# -- during the closed loop -----------------------------------------------------------------


@pytest.mark.parametrize("signals", [1, 2, 30], ids=["once", "twice-10ms-apart", "30-times"])
def test_ctrl_c_during_the_loop_finishes_the_run_however_often_it_is_pressed(
    signals: int, tmp_path: Path
) -> None:
    out = tmp_path / "r"
    process = start("run", *LONG, "--out", str(out))
    wait_until(loop_running(out), process)
    for _ in range(signals):
        process.send_signal(signal.SIGINT)
        time.sleep(0.01 if signals == 2 else 0.005)
    returncode, _, err = finish(process)
    assert returncode == 130, err
    check_one_line(err, "vlctrl run: interrupted (Ctrl-C) at t = ")
    assert "wrote " in err and "metrics.json" in err and "run.mcap" in err
    metrics = check_readable_run(out)
    assert metrics["reason"].startswith("interrupted (Ctrl-C) at t = ")
    assert read_log(out / "run.mcap").metadata["status"]["status"] == "interrupted"


def test_sigterm_during_the_loop_finishes_the_run_and_exits_143(tmp_path: Path) -> None:
    out = tmp_path / "r"
    process = start("run", *LONG, "--out", str(out))
    wait_until(loop_running(out), process)
    process.send_signal(signal.SIGTERM)
    returncode, _, err = finish(process)
    assert returncode == 143, err
    check_one_line(err, "vlctrl run: terminated (SIGTERM) at t = ")
    metrics = check_readable_run(out)
    assert "SIGTERM" in metrics["reason"]


def test_sigterm_then_ctrl_c_while_finishing_loses_nothing(tmp_path: Path) -> None:
    out = tmp_path / "r"
    process = start("run", *LONG, "--out", str(out))
    wait_until(loop_running(out), process)
    process.send_signal(signal.SIGTERM)
    for _ in range(10):
        time.sleep(0.003)
        process.send_signal(signal.SIGINT)
    returncode, _, err = finish(process)
    # The first signal Python handles says how it ended: SIGTERM, unless the Ctrl-C arrived
    # while the compiled loop still had both pending (CPython then runs SIGINT's handler
    # first, in signal-number order): on a loaded machine it can.
    assert returncode in (130, 143), err
    check_one_line(err, "vlctrl run: " + ("terminated" if returncode == 143 else "interrupted"))
    check_readable_run(out)


# -- at any moment ------------------------------------------------------------------------


@pytest.mark.parametrize("delay", [2.5, 5.0, 7.5, 10.0])
def test_ctrl_c_at_any_moment_leaves_nothing_or_a_readable_run(
    delay: float, tmp_path: Path
) -> None:
    out = tmp_path / "r"
    # A short run with figures: the delays fall in start-up, loop, figures or after the end.
    process = start("run", "--duration", "1", "--window", "0.5", "--out", str(out))
    time.sleep(delay)
    process.send_signal(signal.SIGINT)
    returncode, _, err = finish(process)
    assert "Traceback" not in err
    assert returncode in (0, 130), err
    if returncode == 0:
        check_readable_run(out, status="completed")
        return
    assert len(err.strip().splitlines()) == 1, err
    if not out.exists():  # stopped in start-up, before the directory was claimed
        assert err.strip() in ("vlctrl: interrupted (Ctrl-C)", "vlctrl run: interrupted (Ctrl-C)")
        return
    check_readable_run(out, status=json.loads((out / "metrics.json").read_text())["status"])


# -- moments too short to hit from outside: raised inside the process ------------------------


SHORT = ["--duration", "0.3", "--window", "0.1"]
in_main_thread = pytest.mark.skipif(
    threading.current_thread() is not threading.main_thread(),
    reason="signal handlers can only be installed in the main thread",
)


@in_main_thread
def test_ctrl_c_while_the_figures_are_written_says_so_in_the_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import vlctrl.results.figures as figures

    original = figures.error_figure

    def error_figure(*args: Any, **kwargs: Any) -> Any:
        signal.raise_signal(signal.SIGINT)  # as if Ctrl-C came while the figures are drawn
        return original(*args, **kwargs)

    monkeypatch.setattr(figures, "error_figure", error_figure)
    out = tmp_path / "r"
    code = main(["run", *SHORT, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 130, err
    check_one_line(err, "vlctrl run: interrupted (Ctrl-C) while the figures were written")
    metrics = check_readable_run(out)
    assert "the closed loop had completed" in metrics["reason"]
    assert read_log(out / "run.mcap").metadata["status"]["status"] == "completed"


@in_main_thread
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signals_while_the_products_are_written_are_held_until_they_are(
    signum: int,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import vlctrl.results.run_dir as run

    original = run.write_metrics

    def write_metrics(*args: Any, **kwargs: Any) -> Any:
        for _ in range(5):
            signal.raise_signal(signum)
        return original(*args, **kwargs)

    monkeypatch.setattr(run, "write_metrics", write_metrics)
    out = tmp_path / "r"
    code = main(["run", *SHORT, "--no-figures", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == (130 if signum == signal.SIGINT else 143), captured.err
    check_one_line(captured.err, "vlctrl run: ")
    assert "after the run was written" in captured.err
    check_readable_run(out, status="completed")  # it had completed; the signal came after


@in_main_thread
def test_ctrl_c_while_the_log_is_being_opened_still_leaves_a_complete_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import vlctrl.sim.loop as loop

    def interrupted_reset(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt  # the log is open, the loop has not taken its first step

    monkeypatch.setattr(loop, "reset_to_initial", interrupted_reset)
    out = tmp_path / "r"
    code = main(["run", *SHORT, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 130, err
    check_one_line(err, "vlctrl run: interrupted (Ctrl-C) before the first step")
    metrics = check_readable_run(out)
    assert metrics["samples_in_window"] == 0


def test_a_signal_handler_installed_by_main_is_removed_afterwards(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    assert main(["run", *SHORT, "--no-figures", "--no-log", "--out", str(tmp_path / "r")]) == 0
    capsys.readouterr()
    assert {s: signal.getsignal(s) for s in before} == before


@in_main_thread
def test_a_forked_worker_gets_pythons_own_handlers_back() -> None:
    import multiprocessing

    from vlctrl import interrupts

    def report(queue: Any) -> None:
        queue.put(signal.getsignal(signal.SIGTERM) == signal.SIG_DFL)

    context = multiprocessing.get_context("fork")
    with interrupts.handle_signals():
        queue = context.Queue()
        worker = context.Process(target=report, args=(queue,))
        worker.start()
        worker.join(timeout=60)
        assert queue.get(timeout=60) is True


@in_main_thread
def test_a_signal_while_numba_compiles_is_held_until_the_compiled_call_returns(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # numba compiles a kernel on its first call and writes its cache through llvmlite's ctypes
    # callbacks, where a KeyboardInterrupt is printed as an ignored exception and lost (seen on
    # a fresh clone's cold cache). The loop holds signals around its compiled call instead.
    from helpers import short_scenario

    from vlctrl import interrupts
    from vlctrl.sim import compiled, loop
    from vlctrl.sim.runner import prepare, run_prepared

    original = compiled.step_rows
    calls = {"n": 0, "raised_inside": False}

    def compiling(*args: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 2:  # mid-run: as if a Ctrl-C came while the kernel compiled
            try:
                signal.raise_signal(signal.SIGINT)
            except KeyboardInterrupt:
                calls["raised_inside"] = True
                raise
        return original(*args)

    monkeypatch.setattr(compiled, "step_rows", compiling)
    prepared = prepare(short_scenario(sim={"duration": 0.3, "window": [0.1]}))
    with interrupts.handle_signals(), pytest.raises(KeyboardInterrupt):
        run_prepared(prepared, recorders=[_EveryRow()])
    assert calls["n"] == 2 and not calls["raised_inside"]
    assert loop.compiled_loop_enabled()


class _EveryRow:
    """A recorder that makes the compiled loop return to Python every 100 rows."""

    every = 100

    def record(self, sample: Any) -> None:
        pass

    def finish(self, recording: Any) -> None:
        pass
