"""Reference trajectories' small parts by hand: speeds, parameters, reach, CSV.

See docs/mutation.md.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vlctrl.errors import ConfigError, UnreachableReferenceError
from vlctrl.references.trajectories import (
    Sinusoid,
    SinusoidTrajectory,
    check_reachable,
    make_trajectory,
    speed_parameters,
)

START = np.array([0.0193, 0.1097])


def test_speed_parameters_set_each_base_rate() -> None:
    assert speed_parameters("circle", 7.0) == {"omega": 7.0}
    assert speed_parameters("eight", 7.0) == {"f0": pytest.approx(7.0 / (4 * math.pi), rel=1e-15)}
    assert speed_parameters("knot", 7.0) == {"a": 3.5, "b": 7.0}
    with pytest.raises(ConfigError, match="circle, eight, knot, not to the csv"):
        speed_parameters("csv", 7.0)


@pytest.mark.parametrize("name", ["circle", "eight", "knot"])
def test_speed_parameters_give_the_rate_they_promise(name: str) -> None:
    # the largest angular rate of any term is the base rate W
    trajectory = make_trajectory(name, speed_parameters(name, 3.0), START)
    assert isinstance(trajectory, SinusoidTrajectory)
    rates = [term.omega for axis in trajectory.terms for term in axis]
    assert max(rates) == pytest.approx(3.0, rel=1e-12)


def test_resolved_parameters_are_floats_with_the_defaults_and_the_offset() -> None:
    circle = make_trajectory("circle", {"omega": 4}, START)
    params = circle.parameters()
    assert params == {"amplitude": 0.01, "omega": 4.0, "offset": [START[0] - 0.01, START[1]]}
    assert type(params["omega"]) is float
    knot = make_trajectory("knot", {"delta": 0}, START).parameters()
    assert knot["delta"] == 0.0 and type(knot["delta"]) is float
    assert make_trajectory("eight", {}, START).parameters()["form"] == "base"


@pytest.mark.parametrize(
    ("name", "params", "message"),
    [
        ("circle", {"omega": "fast"}, "circle: omega must be a finite number, got 'fast'"),
        ("circle", {"amplitude": math.inf}, "amplitude must be a finite number"),
        ("circle", {"amplitude": 0.0}, "circle: amplitude must be positive, got 0.0"),
        ("circle", {"omega": -1.0}, "omega must be positive"),
        ("knot", {"b": 0.0}, "knot: b must be positive"),
        ("eight", {"f0": 0.0}, "eight: f0 must be positive"),
        ("eight", {"form": "round"}, "form must be 'base' or 'printed'"),
    ],
)
def test_bad_parameters_are_refused(name: str, params: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        make_trajectory(name, params, START)


def test_a_sum_of_sinusoids_by_hand() -> None:
    trajectory = SinusoidTrajectory(
        "test",
        (1.0, 2.0),
        (Sinusoid(0.5, 2.0, 0.25), Sinusoid(0.1, 3.0, 0.0)),
        (Sinusoid(0.3, 1.0, 0.0),),
        {"k": 1},
    )
    t = 0.7
    x = 1.0 + 0.5 * math.sin(2.0 * t + 0.25) + 0.1 * math.sin(3.0 * t)
    vx = 0.5 * 2.0 * math.cos(2.0 * t + 0.25) + 0.1 * 3.0 * math.cos(3.0 * t)
    np.testing.assert_allclose(trajectory.position(t), [x, 2.0 + 0.3 * math.sin(t)], rtol=1e-15)
    np.testing.assert_allclose(trajectory.velocity(t), [vx, 0.3 * math.cos(t)], rtol=1e-15)
    np.testing.assert_allclose(trajectory.position([t, 0.0])[1], [1.0 + 0.5 * math.sin(0.25), 2.0])
    assert trajectory.parameters() == {"k": 1, "offset": [1.0, 2.0]}
    assert trajectory.end_time() == math.inf


def test_a_reference_inside_the_inner_reach_is_refused() -> None:
    # links 0.1 and 0.02: the workspace is the annulus 0.08 .. 0.12 m
    circle = make_trajectory("circle", {"amplitude": 0.02, "omega": 1.0}, np.array([0.1, 0.0]))
    with pytest.raises(UnreachableReferenceError) as info:
        check_reachable(circle, [0.1, 0.02], 4.0, 1e-3)
    message = str(info.value)
    # |p| = sqrt(0.0068 + 0.0032 cos t) < 0.08 m once cos t < -1/8 (t > 1.6961 s), deepest
    # at t = pi (0.06 m, 0.02 m in): the first step out is reported, then the worst
    assert message.startswith("the circle reference leaves the arm's reach at t = 1.6970 s: (")
    assert "m is 0.0800 m from the base, 0.0000 m inside the inner 0.0800 m reach" in message
    assert message.endswith("(worst 0.0200 m out at t = 3.1420 s)")


def test_a_run_as_long_as_its_csv_passes(tmp_path: Path) -> None:
    path = tmp_path / "p.csv"
    path.write_text("t,x,y\n0,0.05,0.05\n1,0.05,0.05\n2,0.05,0.05\n3,0.05,0.05\n")
    trajectory = make_trajectory("csv", {"path": str(path)}, START)
    check_reachable(trajectory, [0.044] * 3, 3.0, 1e-3)
    assert trajectory.parameters() == {
        "path": str(path),
        "origin": "absolute",
        "velocity": "spline derivative",
    }
    np.testing.assert_allclose(trajectory.position(1.5), [0.05, 0.05], atol=1e-15)


def test_a_csv_with_velocities_says_so(tmp_path: Path) -> None:
    path = tmp_path / "v.csv"
    path.write_text("T, X, Y, VX, VY\n0,1,1,2,0\n1,3,1,2,0\n2,5,1,2,0\n3,7,1,2,0\n")
    trajectory = make_trajectory("csv", {"path": str(path), "origin": "initial-tip"}, START)
    assert trajectory.parameters()["velocity"] == "given"
    assert trajectory.parameters()["origin"] == "initial-tip"
    np.testing.assert_allclose(trajectory.position(1.0), START + np.array([2.0, 0.0]), rtol=1e-12)
    np.testing.assert_allclose(trajectory.velocity(2.5), [2.0, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,x,y,vx,vz\n0,0,0,0,0\n1,0,0,0,0\n2,0,0,0,0\n3,0,0,0,0\n", "got t,x,y,vx,vz"),
        ("t,x,y,vx\n0,0,0,0\n1,0,0,0\n2,0,0,0\n3,0,0,0\n", "columns must be t,x,y"),
        ("x,t,y\n0,0,0\n1,1,0\n2,2,0\n3,3,0\n", "got x,t,y"),
        ("t,x,y\n0,0,0\n1,0\n2,0,0\n3,0,0\n", "data row 2: expected 3 values, got 2"),
        ("0,0,0\n1,0,0\n1.5,0,0\n1.2,0,0\n2,0,0\n", "not increasing at data row 4"),
        ("t,x,y\n\n , ,\n", "needs at least 4 rows, has 0"),
        ("0\n1\n2\n3\n", "has 1 columns and no header; expected 3"),
        ("t,0,0\n0,0,0\n1,0,0\n2,0,0\n3,0,0\n", "got t,0,0"),
    ],
)
def test_more_bad_csv_files(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ConfigError, match=message):
        make_trajectory("csv", {"path": str(path)}, START)


def test_a_csv_origin_must_be_known(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="origin must be 'absolute' or 'initial-tip'"):
        make_trajectory("csv", {"path": str(tmp_path), "origin": "centre"}, START)
    with pytest.raises(ConfigError, match="the csv trajectory needs a file"):
        make_trajectory("csv", {}, START)
