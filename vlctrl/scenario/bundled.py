"""The scenarios that ship with vlctrl: the paper's cases and the bench's presets, by name.

They live in ``scenarios/`` of a checkout and in ``vlctrl/_scenarios/`` inside
an installed wheel (pyproject's force-include); `bundled_dir` finds whichever
is there, so ``vlctrl run case1_circle`` and ``load_scenario("case1_circle")``
work from any directory, installed or not.

A bundled name is a file's stem, with no folder and no suffix: ``case1_circle``.
Anything else (``case1_circle.toml``, ``./case1_circle``, a path) is a file of the
user's, so a bundled name is never shadowed by a file in the working directory.
"""

from __future__ import annotations

import re
from pathlib import Path

from vlctrl.errors import ConfigError

__all__ = ["bundled_dir", "bundled_path", "bundled_scenarios", "is_bundled_name"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_\-]*$")
_MARK = "case1_circle.toml"  # a file every copy of the folder holds


def bundled_dir() -> Path:
    """The folder of the bundled scenario files: the wheel's copy, else the checkout's.

    Raises:
        ConfigError: neither is there (a broken install).
    """
    package = Path(__file__).resolve().parents[1]
    for candidate in (package / "_scenarios", package.parent / "scenarios"):
        if (candidate / _MARK).is_file():
            return candidate
    raise ConfigError(f"cannot find vlctrl's bundled scenarios (with {_MARK}) near {package}")


def bundled_scenarios() -> dict[str, Path]:
    """Every bundled scenario by name (the file's stem), sorted."""
    return {path.stem: path for path in sorted(bundled_dir().glob("*.toml"))}


def is_bundled_name(text: str) -> bool:
    """Whether ``text`` has the form of a bundled name (no folder, no suffix)."""
    return bool(_NAME.match(text))


def bundled_path(name: str) -> Path | None:
    """The file of the bundled scenario ``name``, or None if ``name`` is not one."""
    if not is_bundled_name(name):
        return None
    return bundled_scenarios().get(name)
