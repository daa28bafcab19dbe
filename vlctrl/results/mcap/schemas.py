"""The JSON schemas of vlctrl's MCAP channels: Foxglove's published ones, and vlctrl's own.

/tf, /scene and /joints use Foxglove's schemas (``foxglove.FrameTransforms``,
``foxglove.SceneUpdate``, ``foxglove.JointStates``), stored unchanged in
``foxglove/`` beside this file (see its README for where each came from), so
that Foxglove's panels understand them. /tip and /controller carry vlctrl's
own data and use the schemas built here.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from importlib import resources
from typing import Any

__all__ = [
    "CONTROLLER_SCHEMA_NAME",
    "FOXGLOVE_SCHEMAS",
    "TIP_SCHEMA",
    "TIP_SCHEMA_NAME",
    "controller_schema",
    "foxglove_schema",
]

# Schema name -> file in foxglove/.
FOXGLOVE_SCHEMAS = {
    "foxglove.FrameTransforms": "FrameTransforms.json",
    "foxglove.SceneUpdate": "SceneUpdate.json",
    "foxglove.JointStates": "JointStates.json",
}

TIP_SCHEMA_NAME = "vlctrl.TipState"
CONTROLLER_SCHEMA_NAME = "vlctrl.ControllerDiagnostics"


@functools.cache
def foxglove_schema(name: str) -> dict[str, Any]:
    """Foxglove's JSON schema called ``name`` (e.g. ``"foxglove.SceneUpdate"``), as stored."""
    text = (
        resources.files(__package__)
        .joinpath("foxglove", FOXGLOVE_SCHEMAS[name])
        .read_text(encoding="utf-8")
    )
    schema: dict[str, Any] = json.loads(text)
    if schema.get("title") != name:
        raise RuntimeError(f"stored schema {FOXGLOVE_SCHEMAS[name]} is not {name}")
    return schema


def _time(description: str) -> dict[str, Any]:
    # Foxglove's time: whole seconds and nanoseconds.
    return {
        "type": "object",
        "title": "time",
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "required": ["sec", "nsec"],
        "description": description,
    }


def _xy(description: str) -> dict[str, Any]:
    return {
        "type": "object",
        "description": description,
        "properties": {"x": {"type": "number"}, "y": {"type": "number"}},
        "required": ["x", "y"],
        "additionalProperties": False,
    }


def _tip_point(description: str) -> dict[str, Any]:
    return {
        "type": "object",
        "description": description,
        "properties": {
            "position": _xy("Tip position in the base frame [m]"),
            "velocity": _xy("Tip velocity in the base frame [m/s]"),
        },
        "required": ["position", "velocity"],
        "additionalProperties": False,
    }


_STEP = {"type": "integer", "minimum": 0, "description": "Control step index k (t = k dt)"}

TIP_SCHEMA: dict[str, Any] = {
    "title": TIP_SCHEMA_NAME,
    "description": "The arm's tip at one control step: the reference (eqs. 19-24), the actual "
    "tip from the joint angles and rates (eqs. 2 and 6), and the error, reference minus "
    "actual, per axis.",
    "type": "object",
    "properties": {
        "timestamp": _time("Simulation time of the step"),
        "step": _STEP,
        "reference": _tip_point("Reference tip"),
        "actual": _tip_point("Actual tip"),
        "error": _tip_point("Reference minus actual"),
    },
    "required": ["timestamp", "step", "reference", "actual", "error"],
    "additionalProperties": False,
}


def controller_schema(sizes: Mapping[str, int]) -> dict[str, Any]:
    """Schema of /controller for a controller whose diagnostics have these names and sizes.

    The recorder knows nothing of control laws: each diagnostic is an array of
    numbers under its own name, in the controller's units.
    """
    properties: dict[str, Any] = {"timestamp": _time("Simulation time of the step"), "step": _STEP}
    for name, size in sizes.items():
        properties[name] = {
            "type": "array",
            "items": {"type": "number"},
            "minItems": size,
            "maxItems": size,
            "description": f"Controller diagnostic {name!r} (Controller.diagnostics)",
        }
    return {
        "title": CONTROLLER_SCHEMA_NAME,
        "description": "The controller's internals at one control step, by name.",
        "type": "object",
        "properties": properties,
        "required": ["timestamp", "step", *sizes],
        # A diagnostic that first appears later in the run is still an array of numbers.
        "additionalProperties": {"type": "array", "items": {"type": "number"}},
    }
