"""report.md, rendered from a `Reproduction` through ``templates/report.md.j2``.

The template lays the report out; every number comes from the typed results
and is formatted by one of the named filters below (`FILTERS`). The template
is rendered with `jinja2.StrictUndefined`, so a field the results do not have
is an error, not an empty cell.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import jinja2

from vlctrl.scenario import paper
from vlctrl.studies.markdown import markdown_environment
from vlctrl.studies.reproduce.cases import (
    CASES,
    GAIN_SETS,
    PAPER_LEVEL,
    PI_MODES,
    PLANES,
    CaseKey,
    SweepKey,
    case_by_name,
)
from vlctrl.studies.reproduce.plan import RecordedKey
from vlctrl.studies.reproduce.reproduction import Reproduction
from vlctrl.studies.reproduce.results import AXES, ratio
from vlctrl.studies.tuning import TuningRule

__all__ = [
    "DRIFT_ROWS",
    "FILTERS",
    "TEMPLATE",
    "TEMPLATES_DIR",
    "circle_run",
    "fixed",
    "general",
    "make_environment",
    "parameter",
    "relative_to",
    "render_report",
    "significant",
    "template_context",
]

TEMPLATES_DIR = Path(__file__).resolve().parent / "templates"
TEMPLATE = "report.md.j2"


def circle_run(plane: str, gain_set: str, controller: str = "virtual-link") -> RecordedKey:
    """The recorded run of Case I (the circle) in ``plane`` with ``gain_set`` and ``controller``.

    The recorded runs are made with the digital PI (``tustin``).
    """
    return RecordedKey(CaseKey("circle", plane, gain_set, "tustin"), controller)


# Section 6's rows: the circle's recorded runs by controller, plane and gain set.
DRIFT_ROWS = (
    circle_run("horizontal", "paper"),
    circle_run("horizontal", "tuned"),
    circle_run("horizontal", "paper", "jacobian-transpose"),
    circle_run("horizontal", "tuned", "jacobian-transpose"),
    circle_run("horizontal", "tuned", "virtual-link-posture"),
    circle_run("vertical", "tuned"),
    circle_run("vertical", "tuned", "jacobian-transpose"),
    circle_run("vertical", "tuned", "virtual-link-posture"),
)


def significant(value: float | None, digits: int = 3) -> str:
    """``value`` to ``digits`` significant digits (``{:.3g}``); ``-`` if not measured (None, NaN).

    The report's one number format for measurements.
    """
    if value is None:
        return "-"
    number = float(value)
    if math.isnan(number):
        return "-"
    if math.isinf(number):
        return "inf"
    return f"{number:.{digits}g}"


def general(value: float) -> str:
    """``value`` in Python's general format (``{:g}``): gains, steps, grid values."""
    return f"{value:g}"


def fixed(value: float, digits: int) -> str:
    """``value`` with ``digits`` decimals (``{:.Nf}``)."""
    return f"{value:.{digits}f}"


def parameter(value: Any) -> str:
    """A trajectory parameter: floats to 4 significant digits, lists as ``(a, b)``."""
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list | tuple):
        return "(" + ", ".join(parameter(v) for v in value) + ")"
    return str(value)


def relative_to(path: str, root: Path) -> Path:
    """``path`` relative to ``root`` (both resolved): a link from report.md to a figure."""
    return Path(path).resolve().relative_to(root.resolve())


FILTERS = {
    "sig": significant,
    "g": general,
    "fixed": fixed,
    "param": parameter,
    "relative_to": relative_to,
}


def make_environment(loader: jinja2.BaseLoader) -> jinja2.Environment:
    """The report's Jinja2 environment over ``loader``: strict, the filters, Markdown whitespace."""
    return markdown_environment(loader, FILTERS, {"finite": math.isfinite})


@functools.cache
def _environment() -> jinja2.Environment:
    return make_environment(jinja2.FileSystemLoader(TEMPLATES_DIR))


def template_context(reproduction: Reproduction, out: Path) -> dict[str, Any]:
    """What the template sees: the results as ``r``, ``out``, the paper, the axes and the keys.

    Also ``torque_budget``, the tuning rule's peak-torque budget [N m]
    (`vlctrl.studies.tuning.TuningRule`), which the report measures pairs against.
    """
    return {
        "r": reproduction,
        "out": out,
        "paper": paper,
        "CASES": CASES,
        "PLANES": PLANES,
        "GAIN_SETS": GAIN_SETS,
        "PI_MODES": PI_MODES,
        "PAPER_LEVEL": PAPER_LEVEL,
        "AXES": AXES,
        "DRIFT_ROWS": DRIFT_ROWS,
        "CaseKey": CaseKey,
        "RecordedKey": RecordedKey,
        "SweepKey": SweepKey,
        "circle_run": circle_run,
        "case_by_name": case_by_name,
        "ratio": ratio,
        "torque_budget": TuningRule().torque_limit_nm,
        "nan": math.nan,
    }


def render_report(reproduction: Reproduction, out: Path) -> str:
    """report.md for ``reproduction`` written into ``out``: every number is one of its own.

    Raises:
        jinja2.UndefinedError: the template names something the results do not have.
    """
    template = _environment().get_template(TEMPLATE)
    return template.render(template_context(reproduction, out))
