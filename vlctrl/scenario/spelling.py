"""How a message names a setting: as the command line's flag, or as the Python API's keyword.

The same checks serve ``vlctrl run --noise-q 1e-6`` and
``vlctrl.load_scenario(noise_q=1e-6)``; a refusal should name what the user
wrote. The API runs its checks inside `keywords`, and the messages that name a
setting ask `keywords_active` which spelling to use.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from contextvars import ContextVar

__all__ = ["example", "keywords", "keywords_active"]

_KEYWORDS: ContextVar[bool] = ContextVar("vlctrl_setting_keywords", default=False)


def keywords_active() -> bool:
    """Whether settings are being named as the API's keywords (else as the CLI's flags)."""
    return _KEYWORDS.get()


@contextlib.contextmanager
def keywords() -> Iterator[None]:
    """Name settings as keywords (``noise_q``) in the messages raised inside."""
    token = _KEYWORDS.set(True)
    try:
        yield
    finally:
        _KEYWORDS.reset(token)


def example(keyword: str, flag: str, value: str) -> str:
    """``--window 0.5`` on the command line, ``window=0.5`` from Python."""
    return f"{keyword}={value}" if keywords_active() else f"--{flag} {value}"
