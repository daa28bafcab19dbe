"""What a file someone hands you can make vlctrl do: read it, never run its code or echo it."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from helpers import vlctrl_subprocess

from vlctrl.errors import ConfigError
from vlctrl.references.trajectories import make_trajectory

START = np.array([0.0, 0.1])

# A controller module that leaves a mark when it is imported: its code ran.
MARKING_MODULE = textwrap.dedent(
    """
    import os
    import pathlib

    import numpy as np

    from vlctrl.control.base import Controller

    pathlib.Path(os.environ["VLCTRL_TEST_MARK"]).write_text("imported")


    class Zero(Controller):
        def __init__(self, context):
            self.links = context.arm.links

        def reset(self, q, qd):
            pass

        def torques(self, t, q, qd):
            return np.zeros_like(q)
    """
)


def _vlctrl(*argv: str, cwd: Path, mark: Path) -> subprocess.CompletedProcess[str]:
    """``vlctrl ARGV`` in a fresh process in ``cwd``, its modules importable, marks to ``mark``."""
    os.environ["VLCTRL_TEST_MARK"] = str(mark)  # the child inherits it
    try:
        return vlctrl_subprocess(*argv, pythonpath=[cwd], cwd=cwd)
    finally:
        del os.environ["VLCTRL_TEST_MARK"]


def test_inspecting_a_log_never_imports_the_controller_it_names(tmp_path: Path) -> None:
    (tmp_path / "marking_controller.py").write_text(MARKING_MODULE)
    mark = tmp_path / "mark"
    made = _vlctrl(
        "run", "--controller", "marking_controller:Zero", "--duration", "0.05",
        "--window", "0.01", "--no-figures", "--out", "r", cwd=tmp_path, mark=mark,
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    assert mark.exists()  # named on the command line: the user asked for it
    mark.unlink()
    looked = _vlctrl("inspect", "r/run.mcap", cwd=tmp_path, mark=mark)
    assert looked.returncode == 0, looked.stderr
    assert "marking_controller:Zero" in looked.stdout  # the scenario is read and shown
    assert not mark.exists()


@pytest.mark.parametrize(
    ("content", "where"),
    [
        ("root:x:0:0:SECRET-6d1f:/root:/bin/bash\n", "header"),
        ("t,x,y\n0,0,0\n1,SECRET-6d1f,0\n2,0,0\n3,0,0\n", "data row 2, column x"),
        ("t,x,y,vx\n0,0,0,SECRET-6d1f\n", "header"),
    ],
)
def test_a_trajectory_file_error_names_the_place_never_the_contents(
    tmp_path: Path, content: str, where: str
) -> None:
    path = tmp_path / "passwd"
    path.write_text(content)
    with pytest.raises(ConfigError) as refused:
        make_trajectory("csv", {"path": str(path)}, START)
    message = str(refused.value)
    assert str(path) in message and where in message
    assert "SECRET-6d1f" not in message and "root" not in message.replace(str(path), "")


def test_a_binary_trajectory_file_is_refused_without_its_bytes(tmp_path: Path) -> None:
    path = tmp_path / "shadow"
    path.write_bytes(b"t,x,y\n\xfe\xed\n")
    with pytest.raises(ConfigError, match=r"not UTF-8 text \(at byte offset 6\)") as refused:
        make_trajectory("csv", {"path": str(path)}, START)
    assert "0xfe" not in str(refused.value)


def test_a_file_named_like_a_built_in_trajectory_does_not_replace_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import vlctrl

    (tmp_path / "circle").write_text("t,x,y\n0,0,0.1\n1,0,0.1\n2,0,0.1\n3,0,0.1\n")
    monkeypatch.chdir(tmp_path)
    scenario = vlctrl.load_scenario(trajectory="circle")
    assert scenario.trajectory.name == "circle" and "path" not in scenario.trajectory.params
    named = vlctrl.load_scenario(trajectory="./circle")  # a path is still a path
    assert named.trajectory.name == "csv"


def test_a_scenario_file_runs_no_code_unless_asked(tmp_path: Path) -> None:
    (tmp_path / "marking_controller.py").write_text(MARKING_MODULE)
    mark = tmp_path / "mark"
    (tmp_path / "s.toml").write_text('[controller]\nname = "marking_controller:Zero"\n')
    short = ["--duration", "0.05", "--window", "0.01", "--no-figures"]
    for command in (["run", "s.toml", *short, "--out", "r"], ["validate", "s.toml", "--out", "v"]):
        refused = _vlctrl(*command, cwd=tmp_path, mark=mark)
        assert refused.returncode == 2, refused.stderr
        assert refused.stderr.count("\n") == 1 and "--allow-imports" in refused.stderr
        assert not mark.exists()  # refused before the import
        assert not (tmp_path / command[-1]).exists()  # and before anything was written
    asked = _vlctrl(
        "run", "s.toml", *short, "--allow-imports", "--out", "r", cwd=tmp_path, mark=mark
    )
    assert asked.returncode == 0, asked.stderr
    assert mark.exists()


def test_a_bench_config_runs_no_code_unless_asked(tmp_path: Path) -> None:
    (tmp_path / "marking_controller.py").write_text(MARKING_MODULE)
    mark = tmp_path / "mark"
    (tmp_path / "b.toml").write_text('controllers = ["marking_controller:Zero"]\n')
    refused = _vlctrl("bench", "--config", "b.toml", "--out", "b", cwd=tmp_path, mark=mark)
    assert refused.returncode == 2 and "--allow-imports" in refused.stderr, refused.stderr
    assert not mark.exists() and not (tmp_path / "b").exists()


def test_the_permission_is_never_written_to_nor_read_from_a_file(tmp_path: Path) -> None:
    import vlctrl
    from vlctrl.scenario.loading import scenario_to_mapping

    scenario = vlctrl.load_scenario(controller="virtual-link")
    assert scenario.controller.imports_allowed  # named by the caller
    assert "imports_allowed" not in scenario_to_mapping(scenario)["controller"]
    sneaky = tmp_path / "sneaky.toml"
    sneaky.write_text('[controller]\nname = "x_mod:X"\nimports_allowed = true\n')
    with pytest.raises(ConfigError, match="unknown key 'imports_allowed'"):
        vlctrl.load_scenario(sneaky)


def test_the_environment_takes_a_files_code_only_when_asked(tmp_path: Path) -> None:
    gymnasium = pytest.importorskip("gymnasium")
    import vlctrl.envs  # noqa: F401

    (tmp_path / "s.toml").write_text('[controller]\nname = "never_imported_mod:X"\n')
    with pytest.raises(ConfigError, match="allow_imports=True"):
        gymnasium.make("vlctrl/ArmTracking-v0", scenario=str(tmp_path / "s.toml"))
    assert "never_imported_mod" not in sys.modules
