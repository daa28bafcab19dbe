"""Recorders that watch a run and write it down: the MCAP log for Foxglove and `vlctrl inspect`.

Each is a `vlctrl.sim.loop.Recorder`; none knows anything of control laws.
"""

from vlctrl.results.mcap.recorder import (
    DEFAULT_LOG_RATE_HZ,
    TOPICS,
    McapRecorder,
    frame_names,
    log_stride,
)

__all__ = ["DEFAULT_LOG_RATE_HZ", "TOPICS", "McapRecorder", "frame_names", "log_stride"]
