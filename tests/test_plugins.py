"""Controllers from outside the package: MODULE:NAME everywhere, entry points, batches, tuning."""

from __future__ import annotations

import json
import math
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from helpers import EXAMPLES, restored_registries, vlctrl_subprocess

import vlctrl
from vlctrl.cli import main
from vlctrl.errors import ConfigError
from vlctrl.pipeline.runs import run_batch
from vlctrl.scenario.gains import GAIN_SPACES, GainSpace
from vlctrl.sim.runner import prepare
from vlctrl.studies.tuning import TuningRule, tune

PATH = "my_controller:MyController"
SHORT = ["--duration", "0.2", "--window", "0.05", "--no-figures", "--no-log"]


@pytest.fixture
def outside(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """examples/ importable, and whatever its controller registers undone afterwards."""
    monkeypatch.syspath_prepend(str(EXAMPLES))
    with restored_registries():
        yield
    sys.modules.pop("my_controller", None)


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_a_controller_in_a_file_outside_the_repository_runs_from_the_command_line(
    tmp_path: Path,
) -> None:
    elsewhere = tmp_path / "mine"
    elsewhere.mkdir()
    shutil.copy(EXAMPLES / "my_controller.py", elsewhere / "mymodule.py")
    argv = ["run", "--controller", "mymodule:MyController", "--gains", "tuned", *SHORT]
    done = vlctrl_subprocess(*argv, "--out", str(tmp_path / "a"), pythonpath=[elsewhere])
    assert done.returncode == 0, done.stderr
    assert "mymodule:MyController on circle" in done.stdout
    assert "Kp = 100000 N/m, Kd = 30 N s/m" in done.stdout  # its own gain space and tuned set
    record = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert record["controller"] == "mymodule:MyController"
    assert record["controller_parameters"] == {"stiffness": 1e5, "damping": 30.0}
    assert record["status"] == "completed"
    # measured RMS y 0.0618 mm over [0.05, 0.2] s (the start-up transient is in the window)
    assert 0.02 < record["rms_error_mm"]["y"] < 0.2
    rerun_argv = ["run", str(tmp_path / "a" / "scenario.toml"), "--no-figures", "--no-log"]
    # the run's scenario.toml names the module: a file, so it is imported only when asked
    refused = vlctrl_subprocess(*rerun_argv, "--out", str(tmp_path / "b"), pythonpath=[elsewhere])
    assert refused.returncode == 2 and "--allow-imports" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1 and not (tmp_path / "b").exists()
    rerun = vlctrl_subprocess(
        *rerun_argv, "--allow-imports", "--out", str(tmp_path / "b"), pythonpath=[elsewhere]
    )
    assert rerun.returncode == 0, rerun.stderr
    again = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert again["rms_error_mm"] == record["rms_error_mm"]
    # without it on the path: one line, exit 2
    missing = vlctrl_subprocess(*argv, "--out", str(tmp_path / "c"))
    assert missing.returncode == 2
    assert missing.stderr.strip().splitlines() == [
        "vlctrl run: error: command line: [controller] cannot import module 'mymodule': "
        "No module named 'mymodule'"
    ]


def test_a_scenario_file_names_an_outside_controller(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], outside: None
) -> None:
    scenario = tmp_path / "mine.toml"
    scenario.write_text(f'[controller]\nname = "{PATH}"\ngains = "tuned"\n')
    code, _, err = run_cli(capsys, "run", str(scenario), *SHORT, "--out", str(tmp_path / "r"))
    assert code == 2 and "vlctrl imports a module that a file names only when asked" in err
    argv = ["run", str(scenario), "--allow-imports", *SHORT, "--out", str(tmp_path / "r")]
    code, _, err = run_cli(capsys, *argv)
    assert code == 0, err
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["controller"] == PATH
    with pytest.raises(ConfigError, match="allow_imports=True"):
        vlctrl.load_scenario(scenario)
    assert vlctrl.load_scenario(scenario, allow_imports=True).controller.name == PATH


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("nomodule:Thing", "cannot import module 'nomodule': No module named 'nomodule'"),
        ("my_controller:Nothing", "module 'my_controller' has no attribute 'Nothing'"),
        ("my_controller:FloatArray", "is not a vlctrl.Controller subclass"),
        ("my_controller:tip_and_jacobian", "a function is neither a vlctrl.Controller subclass"),
        ("os:sep", "a str is neither a vlctrl.Controller subclass nor a function marked"),
        ("builtins:print", "is neither a vlctrl.Controller subclass nor a function marked"),
        ("os:system", "is neither a vlctrl.Controller subclass nor a function marked"),
        ("my_controller:", "is not of the form MODULE:NAME"),
    ],
)
def test_a_bad_module_name_is_one_line(
    name: str, message: str, capsys: pytest.CaptureFixture[str], outside: None, tmp_path: Path
) -> None:
    code, _, err = run_cli(capsys, "run", "--controller", name, *SHORT, "--out", str(tmp_path))
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_a_factory_that_returns_no_controller_fails_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "badfactory.py").write_text(
        "import vlctrl\n\n\n@vlctrl.makes_controller\n"
        "def make(context):\n    return 'a controller'\n"
    )
    done = vlctrl_subprocess(
        "run", "--controller", "badfactory:make", *SHORT, "--out", str(tmp_path / "r"),
        pythonpath=[tmp_path],
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "vlctrl run: error: controller badfactory:make returned str, not a vlctrl.Controller"
    ]


def test_bench_runs_an_outside_controller_beside_the_built_in_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], outside: None
) -> None:
    config = tmp_path / "bench.toml"
    config.write_text(
        f'controllers = ["virtual-link", "{PATH}"]\ntrajectories = ["circle"]\n'
        'arms = ["3-paper", "5-tapered"]\ngain_sets = ["paper", "tuned"]\n'
        'duration = 0.2\nwindow = [0.05]\nconditions = ["nominal"]\nspeeds = [10.0]\n'
    )
    out = tmp_path / "b"
    code, _, err = run_cli(capsys, "bench", "--config", str(config), "--out", str(out))
    assert code == 2 and "--allow-imports" in err and not out.exists()  # a file's code: asked?
    argv = ["bench", "--config", str(config), "--allow-imports", "--out", str(out)]
    code, _, err = run_cli(capsys, *argv)
    assert code == 0, err
    records = json.loads((out / "results.json").read_text())
    ran = {(r["controller"], r["bench"]["arm"], r["bench"]["gain_set"]) for r in records}
    assert ran == {
        ("virtual-link", arm, gains)
        for arm in ("3-paper", "5-tapered")
        for gains in ("paper", "tuned")
    } | {(PATH, arm, "tuned") for arm in ("3-paper", "5-tapered")}
    assert all(r["status"] == "completed" for r in records)
    table = (out / "results.md").read_text()
    assert f"| {PATH} | paper | n/a" in table  # its gain space says Table III is not its
    assert f"| {PATH} | tuned (Kp = 100000 N/m, Kd = 30 N s/m) |" in table
    # --controller adds one to the matrix, and matrix.toml reruns it (its module: asked for)
    rerun = ["bench", "--config", str(out / "matrix.toml"), "--allow-imports"]
    code, _, err = run_cli(capsys, *rerun, "--out", str(tmp_path / "c"))
    assert code == 0, err
    assert len(json.loads((tmp_path / "c" / "results.json").read_text())) == len(records)
    plain = tmp_path / "plain.toml"
    plain.write_text(
        'controllers = ["virtual-link"]\ntrajectories = ["circle"]\narms = ["3-paper"]\n'
        'gain_sets = ["tuned"]\nduration = 0.2\nwindow = [0.05]\n'
        'conditions = ["nominal"]\nspeeds = [10.0]\n'
    )
    code, _, err = run_cli(
        capsys, "bench", "--config", str(plain), "--controller", PATH, "--out", str(tmp_path / "d")
    )
    assert code == 0, err
    added = json.loads((tmp_path / "d" / "results.json").read_text())
    assert [r["controller"] for r in added] == ["virtual-link", PATH]
    code, _, err = run_cli(
        capsys, "bench", "--config", str(plain), "--controller", "x:y", "--out", str(tmp_path / "e")
    )
    assert code == 2 and "cannot import module 'x'" in err


def test_a_batch_asks_the_stacked_controller_once_a_step_for_every_arm(
    outside: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenarios = [
        vlctrl.load_scenario(
            controller=PATH, kp=kp, ki=30.0, duration=0.1, window=0.02, trajectory=trajectory
        )
        for kp in (1e4, 1e5)
        for trajectory in ("circle", "knot")
    ]
    singles = [vlctrl.run(s).metrics for s in scenarios]
    from my_controller import MyController, StackedController

    calls = []
    original = StackedController.torques

    def counted(self: StackedController, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        calls.append(q.shape)
        return original(self, t, q, qd)

    def refused(self: MyController, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        raise AssertionError("the batch asked one arm's controller")

    monkeypatch.setattr(StackedController, "torques", counted)
    monkeypatch.setattr(MyController, "torques", refused)
    runs = run_batch([prepare(s) for s in scenarios])
    assert len(calls) == scenarios[0].sim.steps and set(calls) == {(4, 3)}
    for run, single in zip(runs, singles, strict=True):
        assert run.mode == "batched" and run.loop == "python"
        metrics = run.metrics.to_json()
        for axis in "xy":
            assert math.isclose(
                metrics["rms_error_mm"][axis], single["rms_error_mm"][axis], rel_tol=1e-12
            )


def test_tune_sweeps_the_gain_space_an_outside_controller_declares(outside: None) -> None:
    rule = TuningRule(duration=0.3, window=(0.1, 0.3))
    result = tune(PATH, rule, workers=1)
    from my_controller import MyController

    assert GAIN_SPACES[PATH] is MyController.gain_space
    assert {(c.gains.kp, c.gains.ki) for c in result.candidates} == set(
        MyController.gain_space.grid()
    )
    assert result.best is not None and (result.best.gains.kp, result.best.gains.ki) == (1e5, 30.0)


def test_tune_refuses_a_controller_without_a_gain_space(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "nospace.py").write_text(
        "from my_controller import MyController\n\n"
        "class Plain(MyController):\n    gain_space = None\n    tuned_gains = None\n"
    )
    monkeypatch.syspath_prepend(str(EXAMPLES))
    monkeypatch.syspath_prepend(str(tmp_path))
    with restored_registries():
        code, _, err = run_cli(capsys, "tune", "nospace:Plain")
        assert code == 2 and "does not name its gains" in err
        code, _, err = run_cli(capsys, "tune", "nospace:Absent")
        assert code == 2 and "has no attribute 'Absent'" in err
    with restored_registries(), pytest.raises(ConfigError, match=r"must be a vlctrl\.scenario"):
        (tmp_path / "badspace.py").write_text(
            "from my_controller import MyController\n\n"
            "class Odd(MyController):\n    gain_space = (1, 2)\n"
        )
        vlctrl.load_scenario(controller="badspace:Odd")


def _fake_distribution(site: Path, name: str, entry: str) -> None:
    """An installed package "fakeplugin" whose entry point names ``entry`` as ``name``."""
    info = site / "fakeplugin-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fakeplugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[vlctrl.controllers]\n{name} = {entry}\n")


def test_an_installed_package_plugs_in_through_its_entry_point(tmp_path: Path) -> None:
    site = tmp_path / "site"
    _fake_distribution(site, "tip-pd", PATH)
    listed = vlctrl_subprocess("list", pythonpath=[site])  # the module is not even importable
    assert listed.returncode == 0, listed.stderr
    assert "controllers from installed packages (entry points vlctrl.controllers):" in listed.stdout
    assert f"  tip-pd                   plug-in from fakeplugin ({PATH})" in listed.stdout
    done = vlctrl_subprocess(
        "run", "--controller", "tip-pd", "--gains", "tuned", *SHORT, "--out", str(tmp_path / "r"),
        pythonpath=[site, EXAMPLES],
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    record = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert record["controller"] == "tip-pd" and record["gains"]["kp"] == 1e5  # its tuned set
    unknown = vlctrl_subprocess("run", "--controller", "tip-pdx", *SHORT, pythonpath=[site])
    assert unknown.returncode == 2 and "mink, tip-pd, or MODULE:NAME" in unknown.stderr


def test_listing_installed_plugins_imports_neither_them_nor_heavy_libraries(
    tmp_path: Path,
) -> None:
    site = tmp_path / "site"
    _fake_distribution(site, "heavy", "heavyplugin:Controller")
    (site / "heavyplugin.py").write_text("raise ImportError('imported when only listed')\n")
    code = (
        "import contextlib, io, sys\n"
        "from vlctrl.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
        "    assert main(['list']) == 0\n"
        "assert 'heavy ' in out.getvalue()\n"
        "print(sorted({'mujoco', 'numba', 'scipy', 'control', 'matplotlib', 'heavyplugin'}"
        " & set(sys.modules)))\n"
    )
    import os
    import subprocess

    env = {**os.environ, "PYTHONPATH": str(site)}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_the_gain_space_of_a_built_in_is_never_replaced(outside: None) -> None:
    from vlctrl.control.plugins import declare_gains

    class Pretender:
        gain_space = GainSpace("a", "-", "b", "-", (1.0,), (1.0,), False, "", False, ("a", "b"))

    before = GAIN_SPACES["virtual-link"]
    declare_gains("virtual-link", Pretender)
    assert GAIN_SPACES["virtual-link"] is before


def test_stacked_references_are_each_reference(tmp_path: Path) -> None:
    from vlctrl.references.trajectories import StackedReferences, make_trajectory

    start = np.array([0.02, 0.11])
    references = [
        make_trajectory("circle", {"amplitude": 0.005}, start),
        make_trajectory("eight", {}, start + 0.001),
        make_trajectory("knot", {"a": 3.0, "b": 6.0}, start),
    ]
    csv = tmp_path / "path.csv"
    csv.write_text("t,x,y\n0,0.02,0.11\n1,0.03,0.11\n2,0.03,0.12\n3,0.02,0.12\n")
    for group in (references, [*references, make_trajectory("csv", {"path": str(csv)}, start)]):
        stacked = StackedReferences(group)
        for t in (0.0, 0.37, 1.5):
            np.testing.assert_allclose(
                stacked.position(t), [r.position(t) for r in group], rtol=0, atol=1e-15
            )
            np.testing.assert_allclose(
                stacked.velocity(t), [r.velocity(t) for r in group], rtol=0, atol=1e-15
            )
