"""The bundled scenarios by name: from any directory, never shadowed, listed."""

from __future__ import annotations

from pathlib import Path

import pytest

import vlctrl
from vlctrl.cli import main
from vlctrl.errors import ConfigError
from vlctrl.scenario.bundled import bundled_dir, bundled_scenarios

REPO = Path(__file__).resolve().parents[1]


def test_the_bundled_scenarios_are_the_repositorys_case_files() -> None:
    assert set(bundled_scenarios()) == {p.stem for p in (REPO / "scenarios").glob("*.toml")}
    assert bundled_dir() in (REPO / "scenarios", REPO / "vlctrl" / "_scenarios")


def test_a_bundled_name_loads_from_any_directory_and_is_never_shadowed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    by_path = vlctrl.load_scenario(str(REPO / "scenarios" / "case2_eight.toml"))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "case2_eight").write_text("[arm]\nlinks = 7\n")  # a user's file of that name
    by_name = vlctrl.load_scenario("case2_eight")
    assert by_name == by_path and by_name.arm.links == 3
    assert vlctrl.load_scenario("./case2_eight").arm.links == 7  # a path is the user's file


def test_an_unknown_name_is_one_line_naming_the_bundled_ones(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nor is it a bundled scenario \(case1_circle, "):
        vlctrl.load_scenario("case4_square")


def test_vlctrl_run_and_list_take_the_names(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    argv = ["run", "case3_knot", "--duration", "0.05", "--window", "0.01", "--no-figures"]
    assert main([*argv, "--out", "r"]) == 0
    assert "virtual-link on knot" in capsys.readouterr().out
    assert main(["list"]) == 0
    listed = capsys.readouterr().out
    assert all(f"  {name} " in listed for name in bundled_scenarios())
