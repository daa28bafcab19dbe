"""Recorders that watch a run and write it down: the MCAP log for Foxglove and `vlctrl inspect`.

Each is a `vlctrl.closed_loop.Recorder`; none knows anything of control laws.
"""

from vlctrl.recorders.mcap_log import (
    DEFAULT_LOG_RATE_HZ,
    TOPICS,
    McapRecorder,
    frame_names,
    log_stride,
)

__all__ = ["DEFAULT_LOG_RATE_HZ", "TOPICS", "McapRecorder", "frame_names", "log_stride"]
