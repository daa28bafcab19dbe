"""Hypothesis strategies for the input surfaces: scenario mappings, CLI flags, CSV, bench configs.

Each strategy mostly builds values a user would plausibly write, and mixes in
hostile ones (wrong types, NaN, huge and tiny numbers, control characters, dates,
deep nesting), so that both the accepting and the refusing paths are exercised.
"""

from __future__ import annotations

import datetime
import math
from typing import Any

from hypothesis import strategies as st

from vlctrl.control.registry import controller_names
from vlctrl.scenario.specs import INTEGRATORS, PLANES, REDUCTIONS

# -- leaves ---------------------------------------------------------------------------------

hostile_text = st.text(
    alphabet=st.characters(codec="utf-8", exclude_categories=["Cs"])
    | st.sampled_from("\x00\n\t\x1b/\\\"'<>&.-"),
    max_size=12,
)
any_float = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [0.0, -0.0, 1e308, -1e308, 5e-324, 1e-300, 1e300, math.nan, math.inf, -math.inf]
)
big_int = st.integers(min_value=-(2**70), max_value=2**70)
dates = st.datetimes(min_value=datetime.datetime(1, 1, 1), max_value=datetime.datetime(9999, 1, 1))

scalar = st.one_of(
    st.booleans(), big_int, any_float, hostile_text, dates, dates.map(lambda d: d.date())
)
# Anything a TOML or JSON document can hold (and None, which JSON can): the "wrong value" pool.
weird = st.recursive(
    scalar | st.none(),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(hostile_text, inner, max_size=3),
    max_leaves=6,
)


def mostly(valid: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """``valid`` nineteen times in twenty, something hostile otherwise."""
    return st.sampled_from([True] * 19 + [False]).flatmap(lambda ok: valid if ok else weird)


def rarely(draw: st.DrawFn, one_in: int) -> bool:
    """True about once in ``one_in`` draws (hypothesis's integers lean on their bounds)."""
    return draw(st.sampled_from([False] * (one_in - 1) + [True]))


def positive_float(low: float, high: float) -> st.SearchStrategy[float]:
    return st.floats(min_value=low, max_value=high, allow_nan=False, allow_infinity=False)


# -- scenario mappings ----------------------------------------------------------------------


@st.composite
def arm_tables(draw: st.DrawFn) -> dict[str, Any]:
    links = draw(
        mostly(st.integers(min_value=2, max_value=9))
        if not rarely(draw, 20)
        else st.sampled_from([0, 1, 491, 10**9])
    )
    table: dict[str, Any] = {}
    if draw(st.booleans()):
        table["links"] = links
    count = (
        links if isinstance(links, int) and not isinstance(links, bool) and 0 < links < 20 else 3
    )
    for key, low, high in (("lengths", 0.004, 0.09), ("masses", 1e-4, 1.0)):
        choice = 3 if rarely(draw, 20) else draw(st.sampled_from([0, 1, 2]))
        if choice == 1:
            table[key] = draw(mostly(positive_float(low, high)))
        elif choice == 2:
            table[key] = draw(
                st.lists(mostly(positive_float(low, high)), min_size=count, max_size=count)
            )
        elif choice == 3:
            table[key] = draw(weird)
    if draw(st.booleans()):
        table["initial_angles"] = draw(
            mostly(st.lists(positive_float(-3.0, 3.0), min_size=count, max_size=count))
        )
    for key, value in (
        ("plane", st.sampled_from(PLANES)),
        ("gravity", positive_float(0.0, 20.0)),
        ("joint_inertia", positive_float(1e-5, 1e-2)),
        ("joint_damping", positive_float(0.0, 1e-2)),
    ):
        if draw(st.integers(0, 3)) == 0:
            table[key] = draw(mostly(value))
    if rarely(draw, 15):
        table[draw(hostile_text)] = draw(weird)
    return table


TRAJECTORY_PARAMS = {
    "circle": ("amplitude", "omega"),
    "eight": ("amplitude", "f0", "form"),
    "knot": ("amplitude_x", "amplitude_y", "a", "b", "delta"),
    "csv": ("path", "origin"),
}


@st.composite
def trajectory_tables(draw: st.DrawFn) -> dict[str, Any]:
    name = draw(mostly(st.sampled_from(list(TRAJECTORY_PARAMS))))
    table: dict[str, Any] = {"name": name} if draw(st.booleans()) or name != "circle" else {}
    keys = TRAJECTORY_PARAMS.get(name, ("amplitude",)) if isinstance(name, str) else ("x",)
    params: dict[str, Any] = {}
    for key in keys:
        if draw(st.integers(0, 2)) == 0:
            if key == "form":
                params[key] = draw(mostly(st.sampled_from(["base", "printed"])))
            elif key == "origin":
                params[key] = draw(mostly(st.sampled_from(["absolute", "initial-tip"])))
            elif key == "path":
                params[key] = draw(mostly(st.sampled_from(["", "missing.csv", "/dev/null", "."])))
            else:
                params[key] = draw(mostly(positive_float(1e-4, 20.0)))
    if rarely(draw, 12):
        params[draw(hostile_text)] = draw(weird)
    if params or rarely(draw, 10):
        table["params"] = draw(weird) if rarely(draw, 12) else params
    return table


@st.composite
def controller_tables(draw: st.DrawFn) -> dict[str, Any]:
    table: dict[str, Any] = {}
    if draw(st.booleans()):
        table["name"] = draw(mostly(st.sampled_from(controller_names())))
    gains = st.one_of(
        st.sampled_from(["paper", "tuned"]),
        st.fixed_dictionaries(
            {},
            optional={
                "kp": mostly(positive_float(0.0, 1e4)),
                "ki": mostly(positive_float(0.0, 1e6)),
                "name": mostly(st.sampled_from(["custom", "mine", "tuned"])),
            },
        ),
    )
    if draw(st.booleans()):
        table["gains"] = draw(mostly(gains))
    if rarely(draw, 3):
        table["reduction"] = draw(mostly(st.sampled_from(REDUCTIONS)))
    if rarely(draw, 6):
        table["split"] = draw(mostly(st.integers(min_value=0, max_value=8)))
    if rarely(draw, 8):
        table["options"] = draw(mostly(st.dictionaries(hostile_text, scalar, max_size=2)))
    return table


@st.composite
def sim_tables(draw: st.DrawFn) -> dict[str, Any]:
    table: dict[str, Any] = {}
    duration = draw(mostly(positive_float(1e-3, 2.0)))
    for key, value in (
        ("dt", mostly(positive_float(1e-5, 1e-2))),
        ("duration", st.just(duration)),
        ("integrator", mostly(st.sampled_from(INTEGRATORS))),
        ("substeps", mostly(st.integers(min_value=0, max_value=4))),
    ):
        if draw(st.booleans()):
            table[key] = draw(value)
    if isinstance(duration, float) and draw(st.integers(0, 3)):
        start = draw(positive_float(0.0, duration))
        table["window"] = draw(st.sampled_from([[start], [start, duration], start]) | weird)
    elif draw(st.booleans()):
        table["window"] = draw(weird)
    return table


@st.composite
def scenario_mappings(draw: st.DrawFn) -> dict[str, Any]:
    """A scenario table as a TOML file or the Python API might give it."""
    data: dict[str, Any] = {}
    for key, strategy in (
        ("arm", arm_tables()),
        ("trajectory", trajectory_tables()),
        ("controller", controller_tables()),
        ("sim", sim_tables()),
    ):
        if not rarely(draw, 5):
            data[key] = draw(weird) if rarely(draw, 15) else draw(strategy)
    if draw(st.booleans()):
        data["name"] = draw(mostly(st.text(min_size=1, max_size=20)))
    if rarely(draw, 15):
        data[draw(hostile_text)] = draw(weird)
    return data


# -- command-line flags ---------------------------------------------------------------------

numbers_text = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-5, max_value=600).map(str),
    st.sampled_from(["1e308", "-0.01", "1e-300", "nan", "-inf", "0", "3", "abc", "", "1_0"]),
)
number_lists = st.lists(numbers_text, min_size=1, max_size=4).map(",".join)
flag_text = st.one_of(numbers_text, hostile_text)

FLAG_VALUES: dict[str, st.SearchStrategy[list[str]]] = {
    "--links": st.lists(numbers_text, min_size=1, max_size=1),
    "--lengths": st.lists(number_lists | flag_text, min_size=1, max_size=1),
    "--masses": st.lists(number_lists | flag_text, min_size=1, max_size=1),
    "--plane": st.lists(st.sampled_from([*PLANES, "sideways"]), min_size=1, max_size=1),
    "--trajectory": st.lists(
        st.sampled_from(["circle", "eight", "knot", "csv", "square", "path.csv", "."]) | flag_text,
        min_size=1,
        max_size=1,
    ),
    "--param": st.lists(
        st.tuples(
            st.sampled_from(["amplitude", "omega", "f0", "form", "a", "delta", "path", ""])
            | hostile_text,
            st.sampled_from(["=", "", "=="]),
            numbers_text | hostile_text,
        ).map("".join),
        min_size=1,
        max_size=1,
    ),
    "--controller": st.lists(st.sampled_from([*controller_names(), "pid"]), min_size=1, max_size=1),
    "--reduction": st.lists(st.sampled_from([*REDUCTIONS, "none"]), min_size=1, max_size=1),
    "--split": st.lists(numbers_text, min_size=1, max_size=1),
    "--gains": st.lists(st.sampled_from(["paper", "tuned", "bogus"]), min_size=1, max_size=1),
    "--kp": st.lists(numbers_text, min_size=1, max_size=1),
    "--ki": st.lists(numbers_text, min_size=1, max_size=1),
    "--duration": st.lists(numbers_text, min_size=1, max_size=1),
    "--dt": st.lists(numbers_text, min_size=1, max_size=1),
    "--substeps": st.lists(numbers_text, min_size=1, max_size=1),
    "--integrator": st.lists(st.sampled_from([*INTEGRATORS, "verlet"]), min_size=1, max_size=1),
    "--window": st.lists(numbers_text, min_size=1, max_size=3),
    "--name": st.lists(
        flag_text | st.sampled_from(["../x", "/abs", ".", "a b"]), min_size=1, max_size=1
    ),
}


@st.composite
def run_flags(draw: st.DrawFn) -> list[str]:
    """An argument list for ``vlctrl run`` (after the command name)."""
    argv: list[str] = []
    for flag in draw(st.lists(st.sampled_from(sorted(FLAG_VALUES)), max_size=7)):
        argv += [flag, *draw(FLAG_VALUES[flag])]
    return argv


# -- CSV files ------------------------------------------------------------------------------


@st.composite
def csv_files(draw: st.DrawFn) -> bytes:
    """The bytes of a path file: mostly CSV-shaped, sometimes a BOM, garbage or wrong bytes."""
    columns = draw(st.sampled_from([3, 5, 3, 4, 2]))
    rows = draw(st.integers(min_value=0, max_value=8))
    increasing = draw(st.booleans())
    times = sorted(draw(st.lists(positive_float(0.0, 10.0), min_size=rows, max_size=rows)))
    if increasing and times:
        times[0] = 0.0
    lines: list[str] = []
    header = draw(
        st.sampled_from(["t,x,y", "t,x,y,vx,vy", "T, X, Y", "time,x,y", "", None]) | hostile_text
    )
    if header is not None:
        lines.append(header)
    for t in times:
        values = [repr(t)] + [
            draw(
                st.one_of(
                    positive_float(0.0, 0.15).map(repr),
                    numbers_text,
                )
            )
            for _ in range(columns - 1)
        ]
        lines.append(draw(st.sampled_from([",", ", ", ";"])).join(values))
    if rarely(draw, 6):
        lines.insert(draw(st.integers(0, len(lines))), draw(hostile_text))
    text = draw(st.sampled_from(["\n", "\r\n"])).join(lines)
    payload = text.encode("utf-8", "surrogatepass")
    if rarely(draw, 5):
        payload = b"\xef\xbb\xbf" + payload
    if rarely(draw, 8):
        payload += draw(st.binary(max_size=8))
    return payload


# -- bench configs --------------------------------------------------------------------------


@st.composite
def bench_configs(draw: st.DrawFn) -> dict[str, Any]:
    from vlctrl.studies.bench import ARMS, BENCH_TRAJECTORIES

    def names(valid: list[str]) -> st.SearchStrategy[Any]:
        return mostly(st.lists(st.sampled_from(valid) | hostile_text, min_size=0, max_size=3))

    custom = draw(
        st.dictionaries(
            st.sampled_from(["soft", "stiff", "tuned"]) | hostile_text,
            mostly(
                st.fixed_dictionaries(
                    {"kp": mostly(positive_float(0.0, 1e3)), "ki": mostly(positive_float(0.0, 1e5))}
                )
            ),
            max_size=2,
        )
    )
    gain_names = ["paper", "tuned", *[k for k in custom if isinstance(k, str)]]
    table: dict[str, Any] = {}
    keys: list[tuple[str, st.SearchStrategy[Any]]] = [
        ("controllers", names(list(controller_names()))),
        ("trajectories", names(list(BENCH_TRAJECTORIES))),
        ("arms", names(list(ARMS))),
        ("gain_sets", names(gain_names)),
        ("n_link_trajectories", names(list(BENCH_TRAJECTORIES))),
        ("n_link_gain_sets", names(gain_names)),
        ("plane", mostly(st.sampled_from(PLANES))),
        ("duration", mostly(positive_float(1e-3, 5.0))),
        ("dt", mostly(positive_float(1e-5, 1e-2))),
        ("window", mostly(st.lists(positive_float(0.0, 5.0), min_size=1, max_size=2))),
    ]
    for key, value in keys:
        if draw(st.integers(0, 2)) == 0:
            table[key] = draw(value)
    if draw(st.booleans()) and custom:
        table["gains"] = custom
    if rarely(draw, 12):
        table[draw(hostile_text)] = draw(weird)
    return table


PLAUSIBLE_FLAG_VALUES: dict[str, st.SearchStrategy[str]] = {
    "--links": st.integers(min_value=2, max_value=6).map(str),
    "--lengths": positive_float(0.03, 0.06).map(repr),
    "--masses": positive_float(0.001, 0.05).map(repr),
    "--plane": st.sampled_from(PLANES),
    "--trajectory": st.sampled_from(["circle", "eight", "knot"]),
    "--controller": st.sampled_from(controller_names()),
    "--gains": st.sampled_from(["paper", "tuned"]),
    "--kp": positive_float(0.0, 1e3).map(repr),
    "--ki": positive_float(0.0, 1e5).map(repr),
    "--dt": st.sampled_from(["1e-4", "2e-4", "5e-4", "1e-3"]),
    "--substeps": st.sampled_from(["1", "2"]),
    "--integrator": st.sampled_from(INTEGRATORS),
    "--reduction": st.sampled_from(REDUCTIONS),
    "--name": st.text(alphabet=st.characters(codec="utf-8", categories=("L", "N")), min_size=1),
}


@st.composite
def plausible_run_flags(draw: st.DrawFn) -> list[str]:
    """Flags a user might give ``vlctrl run``, each now and then replaced by a hostile one."""
    argv: list[str] = []
    for flag in draw(st.lists(st.sampled_from(sorted(PLAUSIBLE_FLAG_VALUES)), max_size=6)):
        if rarely(draw, 10):
            argv += [flag, *draw(FLAG_VALUES[flag])]
        else:
            argv += [flag, draw(PLAUSIBLE_FLAG_VALUES[flag])]
    return argv
