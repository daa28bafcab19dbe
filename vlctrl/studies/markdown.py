"""The Jinja2 environment the Markdown reports render through (the reproduction's, the bench's).

Strict (a name the context lacks is an error, not an empty string), no HTML escaping, and the
whitespace rules that let a template lay out Markdown tables and paragraphs line by line.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jinja2

__all__ = ["markdown_environment"]


def markdown_environment(
    loader: jinja2.BaseLoader,
    filters: Mapping[str, Any],
    tests: Mapping[str, Any] | None = None,
) -> jinja2.Environment:
    """A strict Markdown environment over ``loader`` with the report's ``filters`` and ``tests``."""
    env = jinja2.Environment(
        loader=loader,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
    )
    env.filters.update(filters)
    env.tests.update(tests or {})
    return env
