"""Property tests of the command line: any flags give a scenario (or a run) or one line.

``vlctrl run`` flags are parsed and resolved for many examples (fast), run end to
end for a few (each a short closed loop), and ``vlctrl model`` is run end to end.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import json
import shutil
import tempfile
import tomllib
from pathlib import Path
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import FLAG_VALUES, plausible_run_flags, run_flags

from vlctrl.cli import build_parser, main
from vlctrl.cli.run import default_out_dir
from vlctrl.cli.scenario_args import scenario_from_args
from vlctrl.errors import VlctrlError
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.results.run_dir import scenario_toml
from vlctrl.scenario.loading import scenario_to_mapping

FOLDER = Path(tempfile.mkdtemp(prefix="vlctrl-cli-properties-"))
atexit.register(shutil.rmtree, FOLDER, True)


def parse(argv: list[str]) -> Any:
    """The parsed arguments, or None if argparse refused them (in one line, exit 2)."""
    stderr = io.StringIO()
    try:
        with contextlib.redirect_stderr(stderr):
            return build_parser().parse_args(argv)
    except SystemExit as exc:
        assert exc.code == 2, stderr.getvalue()
        assert len(stderr.getvalue().strip().splitlines()) == 1, stderr.getvalue()
        return None


def run_main(argv: list[str]) -> tuple[int, str, str]:
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's own refusal
            code = int(exc.code or 0)
    return code, stdout.getvalue(), stderr.getvalue()


@given(run_flags())
def test_any_run_flags_give_a_scenario_or_one_line(flags: list[str]) -> None:
    args = parse(["run", *flags])
    if args is None:
        return
    try:
        scenario = scenario_from_args(args)
    except VlctrlError as exc:
        assert "\n" not in str(exc)
        return
    # Accepted: the resolved scenario reruns identically from its scenario.toml ...
    again = scenario_from_mapping(tomllib.loads(scenario_toml(scenario)), source="scenario.toml")
    assert scenario_to_mapping(again) == scenario_to_mapping(scenario)
    # ... and its default output folder is inside runs/, or refused in one line.
    try:
        out = default_out_dir(scenario)
    except VlctrlError as exc:
        assert "\n" not in str(exc)
    else:
        assert out.parent == Path("runs") and out.name == scenario.name


SHORT_RUN = st.fixed_dictionaries(
    {
        "--duration": st.sampled_from(["0.02", "0.05", "0.1"]),
        "--window": st.sampled_from(["0", "0.01", "0.05"]),
    }
)


@settings(max_examples=12)
@given(plausible_run_flags(), SHORT_RUN, st.booleans())
def test_any_run_flags_run_or_are_refused_in_one_line(
    flags: list[str], short: dict[str, str], log: bool
) -> None:
    # Keep each run short: the drawn flags first, the short duration last (it wins).
    out = FOLDER / "run"
    shutil.rmtree(out, ignore_errors=True)
    argv = ["run", *flags, *[v for kv in short.items() for v in kv], "--no-figures"]
    argv += [] if log else ["--no-log"]
    code, _, err = run_main([*argv, "--out", str(out)])
    assert "Traceback" not in err
    assert code in (0, 2, 3), (code, err)
    if code == 2:
        assert len(err.strip().splitlines()) == 1, err
        return
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == ("completed" if code == 0 else "diverged")
    assert (out / "scenario.toml").is_file() and (out / "model.xml").is_file()
    if log:
        assert (out / "run.mcap").is_file()


@given(
    st.lists(
        st.sampled_from(["--links", "--lengths", "--masses", "--plane"]).flatmap(
            lambda flag: FLAG_VALUES[flag].map(lambda values: [flag, *values])
        ),
        max_size=4,
    ).map(lambda groups: [word for group in groups for word in group]),
    st.lists(st.sampled_from(["--dt", "--integrator"]), max_size=2),
    st.sampled_from(["1e-4", "0", "10", "nan", "-1", "1e308", "abc"]),
)
def test_any_model_flags_print_a_model_or_one_line(
    arm_flags: list[str], sim_flags: list[str], dt: str
) -> None:
    extra: list[str] = []
    for flag in sim_flags:
        extra += [flag, dt if flag == "--dt" else "euler"]
    code, stdout, err = run_main(["model", *arm_flags, *extra])
    assert "Traceback" not in err
    assert code in (0, 2), err
    if code == 0:
        assert stdout.startswith("<mujoco") and err == ""
    else:
        assert len(err.strip().splitlines()) == 1 and stdout == ""
