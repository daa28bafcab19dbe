"""The exceptions vlctrl raises on purpose, one hierarchy rooted at `VlctrlError`.

The CLI turns every `VlctrlError` into a one-line message and a non-zero exit;
anything else reaching the top is a bug.
"""

from __future__ import annotations

__all__ = [
    "BondGraphError",
    "ConfigError",
    "LogReadError",
    "ModelError",
    "OutputExistsError",
    "OutputLockedError",
    "OutputWriteError",
    "UnreachableReferenceError",
    "VlctrlError",
]


class VlctrlError(Exception):
    """Root of every error vlctrl raises deliberately."""

    exit_code: int = 2


class ConfigError(VlctrlError):
    """A parameter, flag or scenario file is invalid (says which and why)."""


class UnreachableReferenceError(ConfigError):
    """The reference trajectory leaves the arm's workspace during the run."""


class ModelError(VlctrlError):
    """An MJCF model does not compile, or MuJoCo warns while stepping it."""


class OutputExistsError(VlctrlError):
    """The output directory holds an earlier run and `--force` was not given."""


class OutputLockedError(OutputExistsError):
    """Another vlctrl command is writing into the output directory (names its pid)."""


class OutputWriteError(VlctrlError):
    """An output could not be written part way (a full disk, an I/O error): exit code 4."""

    exit_code = 4


class LogReadError(VlctrlError):
    """A run log (MCAP) is missing, not MCAP, or cut short (says what could be read)."""


class BondGraphError(VlctrlError):
    """A bond graph is ill-formed or cannot be solved (names the element at fault)."""
