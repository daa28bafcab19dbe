"""Reference trajectories (eqs. 19-24): velocities, start point, shape, speeds, parameters,
reach check, CSV input."""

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
CASES = [
    ("circle", {}),
    ("eight", {}),
    ("eight", {"form": "printed", "f0": 0.02}),
    ("knot", {}),
    ("circle", {"amplitude": 0.004, "omega": 3.0}),
    ("knot", {"a": 2.0, "b": 4.0, "delta": 0.3}),
]


@pytest.mark.parametrize(("name", "params"), CASES)
def test_velocity_is_the_derivative_of_position(name: str, params: dict) -> None:
    trajectory = make_trajectory(name, params, START)
    t = np.linspace(0.0, 3.0, 301)
    h = 1e-6
    numeric = (trajectory.position(t + h) - trajectory.position(t - h)) / (2 * h)
    np.testing.assert_allclose(trajectory.velocity(t), numeric, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize(("name", "params"), CASES)
def test_starts_at_the_initial_tip(name: str, params: dict) -> None:
    np.testing.assert_allclose(
        make_trajectory(name, params, START).position(0.0), START, atol=1e-15
    )


def test_circle_is_eq_19_counter_clockwise() -> None:
    circle = make_trajectory("circle", {}, START)
    t = np.linspace(0, 2 * math.pi / 10, 200)
    centre = START - [0.01, 0.0]
    np.testing.assert_allclose(
        np.linalg.norm(circle.position(t) - centre, axis=-1), 0.01, rtol=1e-12
    )
    v0 = circle.velocity(0.0)
    np.testing.assert_allclose(
        v0, [0.0, 0.1], atol=1e-15
    )  # A*omega, upwards at the rightmost point


def test_knot_velocity_keeps_delta_unlike_eq_24a() -> None:
    knot = make_trajectory("knot", {}, START)
    a, amplitude, delta = 5.0, 0.01, math.pi / 2
    t = 0.3
    assert knot.velocity(t)[0] == pytest.approx(amplitude * a * math.cos(a * t + delta))
    assert knot.velocity(t)[0] != pytest.approx(
        amplitude * a * math.cos(a * t)
    )  # eq. (24a) as printed


def test_eight_is_a_figure_eight_at_the_circles_speed() -> None:
    eight = make_trajectory("eight", {}, START)
    t = np.linspace(0, 2 * math.pi / 5, 2001)  # one period of y (x runs at 10 rad/s)
    p = eight.position(t)
    assert np.ptp(p[:, 0]) == pytest.approx(0.02, rel=1e-6)
    assert np.ptp(p[:, 1]) == pytest.approx(0.02, rel=1e-6)
    v = eight.velocity(t)
    assert np.abs(v[:, 0]).max() == pytest.approx(0.1, rel=1e-6)  # the circle's A*omega
    assert np.linalg.norm(v, axis=-1).max() == pytest.approx(math.sqrt(5) / 20, rel=1e-4)
    # crosses itself at the centre: x returns to its start while y is mid-way
    centre = START - [0.0, 0.01]
    assert np.min(np.linalg.norm(p - centre, axis=-1)) < 1e-4


def test_printed_eight_equals_eq_21_scaled() -> None:
    f0, scale = 0.02, 0.1
    eight = make_trajectory("eight", {"form": "printed", "f0": f0}, START)
    t = np.linspace(0, 10, 50)
    w = 4 * math.pi * f0
    x21 = (
        0.1 * np.sin(w * t)
        + 0.4 * math.pi * f0 * np.cos(w * t)
        - 1.6 * math.pi**2 * f0**2 * np.sin(w * t)
    )
    y21 = (
        0.1 * np.cos(w / 2 * t)
        - 0.2 * math.pi * f0 * np.sin(w / 2 * t)
        - 0.4 * math.pi**2 * f0**2 * np.cos(w / 2 * t)
    )
    p = eight.position(t) - eight.position(0.0)
    np.testing.assert_allclose(p[:, 0], scale * (x21 - x21[0]), atol=1e-15)
    np.testing.assert_allclose(p[:, 1], scale * (y21 - y21[0]), atol=1e-15)


def test_printed_eight_at_the_circles_speed_is_unreachable() -> None:
    eight = make_trajectory("eight", {"form": "printed"}, START)
    with pytest.raises(UnreachableReferenceError):
        check_reachable(eight, [0.044] * 3, 1.0, 1e-3)


def test_unreachable_reference_says_when_where_how_far() -> None:
    big = make_trajectory("circle", {"amplitude": 0.05}, START)
    with pytest.raises(UnreachableReferenceError) as info:
        check_reachable(big, [0.044] * 3, 2.0, 1e-3)
    message = str(info.value)
    assert (
        "t = " in message
        and " m from the base" in message
        and "beyond the 0.1320 m reach" in message
    )


def test_reachable_reference_passes() -> None:
    check_reachable(make_trajectory("knot", {}, START), [0.044] * 3, 5.0, 1e-4)


def test_unknown_parameter_lists_the_valid_ones() -> None:
    with pytest.raises(
        ConfigError, match=r"unknown parameter 'radius' \(valid: amplitude, omega\)"
    ):
        make_trajectory("circle", {"radius": 1.0}, START)


def test_unknown_trajectory_lists_the_valid_ones() -> None:
    with pytest.raises(ConfigError, match="valid: circle, eight, knot, csv"):
        make_trajectory("square", {}, START)


def write_csv(path: Path, rows: list[list[float]], header: str | None = "t,x,y") -> Path:
    lines = ([header] if header else []) + [",".join(str(v) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_csv_positions_and_spline_velocities(tmp_path: Path) -> None:
    t = np.linspace(0, 2, 201)
    x, y = 0.02 + 0.01 * np.cos(3 * t), 0.1 + 0.01 * np.sin(3 * t)
    path = write_csv(tmp_path / "path.csv", np.column_stack([t, x, y]).tolist())
    trajectory = make_trajectory("csv", {"path": str(path)}, START)
    s = np.linspace(0.1, 1.9, 37)
    np.testing.assert_allclose(trajectory.position(s)[:, 0], 0.02 + 0.01 * np.cos(3 * s), atol=1e-8)
    np.testing.assert_allclose(trajectory.velocity(s)[:, 1], 0.03 * np.cos(3 * s), atol=1e-5)
    assert trajectory.end_time() == 2.0


def test_csv_with_velocity_columns_and_no_header(tmp_path: Path) -> None:
    t = np.linspace(0, 1, 11)
    rows = np.column_stack([t, t * 0.01, t * 0, np.full_like(t, 0.01), t * 0]).tolist()
    path = write_csv(tmp_path / "v.csv", rows, header=None)
    trajectory = make_trajectory("csv", {"path": str(path), "origin": "initial-tip"}, START)
    np.testing.assert_allclose(trajectory.position(0.0), START)
    np.testing.assert_allclose(trajectory.velocity(0.5), [0.01, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,x,y\n0,0,0\n1,0,0\n", "at least 4 rows"),
        ("t,x,y\n0,0,0\n1,0,0\n1,0,0\n2,0,0\n", "not increasing at data row 3"),
        ("t,x,y\n0,0,0\n1,a,0\n2,0,0\n3,0,0\n", "data row 2, column x: not a number"),
        ("t,x\n0,0\n1,0\n2,0\n3,0\n", "the header must be t,x,y"),
        ("t,x,y\n0,0,0\n1,0,nan\n2,0,0\n3,0,0\n", "NaN"),
        ("t,x,y\n1,0,0\n2,0,0\n3,0,0\n4,0,0\n", "must start at 0"),
        ("", "is empty"),
        (
            "t,x,y,vx,vz\n0,0,0,0,0\n1,0,0,0,0\n2,0,0,0,0\n3,0,0,0,0\n",
            "the header must be t,x,y or t,x,y,vx,vy",
        ),
        ("t,x,y,vx\n0,0,0,0\n1,0,0,0\n2,0,0,0\n3,0,0,0\n", "the header must be t,x,y"),
        ("x,t,y\n0,0,0\n1,1,0\n2,2,0\n3,3,0\n", "the header must be t,x,y or t,x,y,vx,vy"),
        ("t,x,y\n0,0,0\n1,0\n2,0,0\n3,0,0\n", "data row 2: expected 3 values, got 2"),
        ("0,0,0\n1,0,0\n1.5,0,0\n1.2,0,0\n2,0,0\n", "not increasing at data row 4"),
        ("t,x,y\n\n , ,\n", "needs at least 4 rows, has 0"),
        ("0\n1\n2\n3\n", "has 1 columns and no header; expected 3"),
        ("t,0,0\n0,0,0\n1,0,0\n2,0,0\n3,0,0\n", "the header must be t,x,y or t,x,y,vx,vy"),
    ],
)
def test_bad_csv_files_are_refused_with_a_reason(
    tmp_path: Path, content: str, message: str
) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ConfigError, match=message):
        make_trajectory("csv", {"path": str(path)}, START)


def test_missing_csv_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        make_trajectory("csv", {"path": str(tmp_path / "nope.csv")}, START)


def test_a_run_longer_than_the_csv_is_refused(tmp_path: Path) -> None:
    rows = [[t, 0.05, 0.05] for t in (0, 1, 2, 3)]
    trajectory = make_trajectory("csv", {"path": str(write_csv(tmp_path / "s.csv", rows))}, START)
    with pytest.raises(ConfigError, match="ends at 3 s but the run lasts 5 s"):
        check_reachable(trajectory, [0.044] * 3, 5.0, 1e-3)


def test_references_that_give_the_same_numbers_share_an_evaluation_key(tmp_path: Path) -> None:
    """A batch evaluates arms with equal keys once (vlctrl.sim.batch): equal keys, equal bits."""
    t = np.arange(3000) * 1e-4
    circle = make_trajectory("circle", {}, START)
    again = make_trajectory("circle", {}, START.copy())
    assert circle is not again and circle.evaluation_key() == again.evaluation_key()
    for a, b in ((circle.position, again.position), (circle.velocity, again.velocity)):
        assert np.array_equal(a(t), b(t))
    others = [
        make_trajectory("circle", {"amplitude": 0.0100001}, START),
        make_trajectory("circle", {}, START + np.array([1e-9, 0.0])),
        make_trajectory("circle", {"omega": 10.0000001}, START),
        make_trajectory("eight", {}, START),
        make_trajectory("knot", {}, START),
    ]
    assert isinstance(circle, SinusoidTrajectory)
    x_terms, y_terms = circle.terms
    shifted = [Sinusoid(term.amplitude, term.omega, term.phase + 1e-12) for term in y_terms]
    others.append(SinusoidTrajectory("circle", (0.0, 0.0), x_terms, tuple(shifted), {}))
    others.append(SinusoidTrajectory("circle", (0.0, 0.0), x_terms, y_terms, {}))
    louder = [Sinusoid(term.amplitude * 1.001, term.omega, term.phase) for term in y_terms]
    others.append(SinusoidTrajectory("circle", (0.0, 0.0), x_terms, tuple(louder), {}))
    keys = {circle.evaluation_key(), *(o.evaluation_key() for o in others)}
    assert len(keys) == 1 + len(others)
    rows = np.column_stack([t, 0.05 + 0.01 * t, 0.08 + 0.0 * t]).tolist()
    path = write_csv(tmp_path / "path.csv", rows)
    first, second = (make_trajectory("csv", {"path": str(path)}, START) for _ in range(2))
    assert first.evaluation_key() != second.evaluation_key()  # a CSV is equal only to itself
    assert first.evaluation_key() == first.evaluation_key()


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


def test_a_csv_origin_must_be_known(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="origin must be 'absolute' or 'initial-tip'"):
        make_trajectory("csv", {"path": str(tmp_path), "origin": "centre"}, START)
    with pytest.raises(ConfigError, match="the csv trajectory needs a file"):
        make_trajectory("csv", {}, START)
