"""The examples and docs/api.md run as written, and say what they claim."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from helpers import EXAMPLES, REPO


def _python(*argv: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop("PYTHONPATH", None)  # the examples find my_controller themselves
    return subprocess.run(
        [sys.executable, *argv],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=900,
        check=False,
    )


def _blocks(path: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", path.read_text(), flags=re.S | re.M)


def test_the_python_blocks_of_docs_api_run_in_order(tmp_path: Path) -> None:
    blocks = _blocks(REPO / "docs" / "api.md")
    assert len(blocks) >= 5
    script = tmp_path / "api_md.py"
    script.write_text("\n".join(blocks))
    done = _python(str(script), cwd=REPO)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "plane: invalid choice: 'sideways'" in done.stdout
    assert "my_controller:MyController" in done.stdout


def test_the_readme_example_runs(tmp_path: Path) -> None:
    (block,) = _blocks(REPO / "README.md")
    script = tmp_path / "readme.py"
    script.write_text(block)
    done = _python(str(script), cwd=REPO)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.splitlines()[-1] == "(5000, 2)"


def test_the_custom_controller_runs_through_the_api_and_the_bench(tmp_path: Path) -> None:
    done = _python(str(EXAMPLES / "custom_controller.py"), str(tmp_path), cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.splitlines()
    assert lines[0].startswith("virtual-link ") and "(compiled loop" in lines[0]
    assert lines[1].startswith("my_controller:MyController ") and "(python loop" in lines[1]
    bench = [line.split() for line in lines if line.startswith("  ") and "RMS x" in line]
    assert {(row[0], row[1], row[2]) for row in bench} == {
        (controller, trajectory, arm)
        for controller in ("virtual-link", "my_controller:MyController")
        for trajectory in ("circle", "knot")
        for arm in ("3-paper", "5-tapered")
    }
    assert (tmp_path / "bench" / "results.md").is_file()


def test_the_gym_example_runs_a_random_and_a_pd_policy(tmp_path: Path) -> None:
    done = _python(str(EXAMPLES / "gym_policy.py"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    out = done.stdout
    assert "100 steps to t = 0.010 s (running)" in out
    assert "5000 steps to t = 0.500 s (completed)" in out
    found = re.search(r"RMS x ([0-9.e+-]+) mm, y ([0-9.e+-]+) mm", out)
    rms = [float(v) for v in found.groups()] if found else []
    # measured RMS x 0.00178, y 0.013 mm: the PD policy tracks to micrometres
    assert len(rms) == 2 and all(0.0005 < v < 0.04 for v in rms), out
