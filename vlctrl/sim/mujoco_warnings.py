"""MuJoCo's warnings, collected instead of printed: how a loop learns that a step went wrong."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

__all__ = ["capture_mujoco_warnings"]


@contextlib.contextmanager
def capture_mujoco_warnings() -> Iterator[list[str]]:
    """Collect MuJoCo's warning messages in a list instead of printing them to stderr.

    MuJoCo reports each kind of warning once per MjData through this hook.
    """
    messages: list[str] = []
    import mujoco

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)
