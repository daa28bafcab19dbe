"""Output safety (issue 11, defects 1, 4, 5b, 8): nothing of the user's is removed, one
command per directory, atomic products, and a full or read-only disk is one line with
nothing on disk claiming completion.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from vlctrl.cli import main
from vlctrl.results.log_reader import read_log
from vlctrl.results.run_dir import PRODUCTS as RUN_PRODUCTS

LOCK_FILE = ".vlctrl.lock"  # vlctrl.results.outputs.LOCK_FILE (imported in the tests that
# use the new API, so that each test here can be run against the code before issue 11)

SHORT = ["--duration", "0.3", "--window", "0.1", "--no-figures"]


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def cli_command() -> list[str]:
    script = Path(sys.executable).parent / "vlctrl"
    return [str(script)] if script.exists() else [sys.executable, "-m", "vlctrl"]


# -- 1: --force removes only vlctrl's own files ---------------------------------------------


def test_reproduce_force_keeps_a_users_files_in_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import vlctrl.studies.reproduce as reproduce

    calls: list[Path] = []
    monkeypatch.setattr(reproduce, "reproduce", lambda out, *a, **k: calls.append(out))
    out = tmp_path / "repro"
    case = out / "figures" / "circle-paper"
    case.mkdir(parents=True)
    (out / "report.md").write_text("old report")
    (case / "trajectory.png").write_bytes(b"old figure")
    (case / "my-notes.txt").write_text("mine")
    (out / "figures" / "README").write_text("mine too")
    (out / "figures" / "knot-tuned").mkdir()
    (out / "figures" / "knot-tuned" / "error.png").write_bytes(b"old figure")
    code, _, err = run_cli(capsys, "reproduce", "--out", str(out), "--force", "--no-figures")
    assert code == 0, err
    assert calls == [out]
    assert (case / "my-notes.txt").read_text() == "mine"
    assert (out / "figures" / "README").read_text() == "mine too"
    assert not (case / "trajectory.png").exists() and not (out / "report.md").exists()
    assert not (out / "figures" / "knot-tuned").exists()  # emptied of vlctrl's own: removed


def test_force_removes_an_earlier_runs_products_and_stale_temporaries_only(tmp_path: Path) -> None:
    from vlctrl.results.outputs import claim_output_dir

    out = tmp_path / "r"
    out.mkdir()
    theirs = ["notes.txt", ".run.mcap.mine.tmp", "run.mcap.bak", ".metrics.json.tmp"]
    ours = ["metrics.json", "run.mcap", ".run.mcap.k2x_9abc.tmp", ".metrics.json.0a1b2c3d.tmp"]
    for name in theirs + ours:
        (out / name).write_text("x")
    (out / "error.png").mkdir()  # a folder named like a product is not a product
    with claim_output_dir(out, force=True, products=RUN_PRODUCTS):
        pass
    left = sorted(p.name for p in out.iterdir())
    assert left == sorted([*theirs, "error.png"])


# -- 4: one command per directory -------------------------------------------------------------


def test_a_run_into_a_directory_another_command_holds_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vlctrl.errors import OutputLockedError
    from vlctrl.results import outputs
    from vlctrl.results.outputs import claim_output_dir

    assert outputs.LOCK_FILE == LOCK_FILE
    out = tmp_path / "busy"
    with claim_output_dir(out, force=False, command="vlctrl run"):
        assert (out / LOCK_FILE).read_text().split()[0] == str(os.getpid())
        for force in ([], ["--force"]):
            code, _, err = run_cli(capsys, "run", *SHORT, "--out", str(out), *force)
            assert code == 2, err
            assert f"is in use by vlctrl run (pid {os.getpid()})" in err
            assert len(err.strip().splitlines()) == 1
        with pytest.raises(OutputLockedError):
            claim_output_dir(out, force=True)
    assert not (out / LOCK_FILE).exists()
    code, _, err = run_cli(capsys, "run", *SHORT, "--out", str(out))  # free again, and empty
    assert code == 0, err
    assert not (out / LOCK_FILE).exists()


def test_a_second_run_into_a_running_ones_directory_is_refused_with_the_holders_pid(
    tmp_path: Path,
) -> None:
    out = tmp_path / "shared"
    # The first runs long (it is stopped once the others have been refused).
    flags = ["--window", "0.5", "--no-log", "--no-figures", "--out", str(out)]
    first = subprocess.Popen(
        [*cli_command(), "run", *flags, "--duration", "300", "--kp", "1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not (out / "model.xml").exists():
            assert first.poll() is None and time.monotonic() < deadline, first.communicate()
            time.sleep(0.01)
        others = [
            subprocess.run(
                [*cli_command(), "run", *flags, "--duration", "1", "--kp", "2", *force],
                capture_output=True,
                text=True,
                timeout=300,
                check=False,
            )
            for force in ([], ["--force"])
        ]
        running = first.poll() is None
    finally:
        first.send_signal(signal.SIGINT)
        _, first_err = first.communicate(timeout=300)
    assert running, "the first run ended before the others were refused: the test proves nothing"
    assert first.returncode == 130, first_err
    for other in others:
        assert other.returncode == 2, other.stderr
        assert f"is in use by vlctrl run (pid {first.pid})" in other.stderr
        assert len(other.stderr.strip().splitlines()) == 1
    # Everything in the directory is the first run's.
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["gains"]["kp"] == 1.0 and metrics["status"] == "interrupted"
    assert "kp = 1.0" in (out / "scenario.toml").read_text()
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "model.xml", "scenario.toml"]


# -- 8: a full disk, a read-only directory ------------------------------------------------


@contextlib.contextmanager
def mounted(where: Path, options: str) -> Iterator[bool]:
    """A tmpfs at ``where`` with mount ``options``, if this machine lets the test mount one."""
    where.mkdir(parents=True, exist_ok=True)
    if shutil.which("mount") is None or os.geteuid() != 0:
        yield False
        return
    result = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)],
        capture_output=True,
        check=False,
    )
    if result.returncode != 0:
        yield False
        return
    try:
        yield True
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def check_nothing_claims_completion(out: Path) -> None:
    """If metrics.json says completed, every product it lists is there and whole."""
    metrics_path = out / "metrics.json"
    if not metrics_path.exists():
        return
    metrics = json.loads(metrics_path.read_text())
    if metrics["status"] != "completed":
        assert metrics["reason"]
        return
    log = read_log(out / "run.mcap")
    assert not log.truncated and not getattr(log, "damaged", False)
    assert log.metadata["status"]["status"] == "completed"
    for name in ("scenario.toml", "model.xml", "trajectory.png", "error.png", "strobe.png"):
        assert (out / name).stat().st_size > 0, name


# Sizes that fill the disk at different moments: the inputs, the log, the figures, the end.
DISK_SIZES = ["8k", "160k", "900k", "4m"]


@pytest.mark.parametrize("size", DISK_SIZES)
def test_a_full_disk_is_one_line_and_nothing_claims_completion(
    size: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    disk = tmp_path / "disk"
    with mounted(disk, f"size={size}") as ok:
        if not ok:
            pytest.skip("cannot mount a tmpfs here (see the writer-failure test below)")
        out = disk / "run"
        code, _, err = run_cli(
            capsys, "run", "--duration", "0.6", "--window", "0.2", "--log-rate", "2000",
            "--out", str(out),
        )  # fmt: skip
        assert "Traceback" not in err
        if code != 0:
            assert code == 4, err
            assert len(err.strip().splitlines()) == 1, err
            assert "No space left on device" in err
        if out.exists():
            check_nothing_claims_completion(out)
            assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
            assert not (out / LOCK_FILE).exists()


class _FailingStream:
    """A file that takes ``budget[0]`` more bytes, then fails as a full disk does."""

    def __init__(self, stream: Any, budget: list[int]) -> None:
        self._stream = stream
        self._budget = budget

    def write(self, data: bytes) -> int:
        if len(data) > self._budget[0]:
            self._budget[0] = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self._budget[0] -= len(data)
        return int(self._stream.write(data))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)

    def __enter__(self) -> _FailingStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self._stream.close()


# (the file the disk fills in, bytes of it that still fit): every product, and within the log.
FAILURES = [
    ("scenario.toml", 0),
    ("model.xml", 100),
    ("run.mcap", 0),
    ("run.mcap", 200_000),
    ("trajectory.png", 0),
    ("strobe.png", 5_000),
    ("animation.gif", 50_000),
    ("metrics.json", 0),
]


@pytest.mark.parametrize(("product", "fits"), FAILURES)
def test_a_writer_that_fails_part_way_leaves_nothing_claiming_completion(
    product: str,
    fits: int,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from vlctrl.results import outputs

    original = outputs.open_temporary
    budget = [fits]

    def failing(handle: int, target: Path) -> Any:
        stream = original(handle, target)
        return _FailingStream(stream, budget) if target.name == product else stream

    monkeypatch.setattr(outputs, "open_temporary", failing)
    out = tmp_path / "r"
    code, _, err = run_cli(
        capsys, "run", "--duration", "0.6", "--window", "0.2", "--log-rate", "2000",
        "--out", str(out),
    )  # fmt: skip
    assert code == 4, err
    assert f"cannot write {out / product}: No space left on device" in err
    assert len(err.strip().splitlines()) == 1
    if out.exists():
        check_nothing_claims_completion(out)
        assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
        assert not (out / product).exists()
    if product == "metrics.json":
        assert not (out / "metrics.json").exists()  # the completed run could not say so
    elif product not in ("scenario.toml", "model.xml"):
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["status"] == "error" and product in metrics["reason"]


@contextlib.contextmanager
def read_only_dir(where: Path) -> Iterator[None]:
    with mounted(where, "ro,size=64k") as ok:
        if ok:
            yield
            return
        if os.geteuid() == 0:
            pytest.skip("root ignores permissions and cannot mount here")
        where.chmod(0o555)
        try:
            yield
        finally:
            where.chmod(0o755)


def test_a_read_only_output_directory_is_one_line_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import vlctrl.studies.validation as validation

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("validate ran although its output cannot be written")

    monkeypatch.setattr(validation, "simulate_reference", never)
    ro = tmp_path / "ro"
    with read_only_dir(ro):
        for argv, message in (
            (["run", *SHORT, "--out", str(ro)], f"cannot write to output directory {ro}"),
            (["run", *SHORT, "--out", str(ro / "sub")], f"cannot create output directory {ro}"),
            (["validate", "--duration", "0.01", "--out", str(ro)], "cannot write to output"),
            (["bench", "--quick", "--out", str(ro)], "cannot write to output"),
        ):
            code, _, err = run_cli(capsys, *argv)
            assert code == 2, err
            assert message in err
            assert "Read-only file system" in err or "Permission denied" in err
            assert len(err.strip().splitlines()) == 1
