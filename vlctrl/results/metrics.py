"""Error and effort metrics of a run, computed from its recording alone.

The paper reports the tip error "after some initial disturbances"; vlctrl
scores the error over a window (by default from 1 s to the end of the run),
per axis, as max-abs and RMS, in mm. Torques are scored over the whole run,
transient included, because an actuator has to deliver those too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlctrl.arm.kinematics import tip_position
from vlctrl.references.trajectories import Trajectory
from vlctrl.results.outputs import json_safe
from vlctrl.sim.loop import Recording

__all__ = ["Metrics", "compute_metrics", "tip_error", "window_mask"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Metrics:
    """Scores of one run. Errors are reference minus actual; NaN where the window holds no sample.

    Attributes:
        max_abs_error_mm: Per-axis max |error| over the window [mm], {"x", "y"}.
        rms_error_mm: Per-axis RMS error over the window [mm], {"x", "y"}.
        peak_torque_nm: Per-joint max |tau| over the run [N*m].
        rms_torque_nm: Per-joint RMS tau over the run [N*m].
        window_s: The window actually scored [s].
        samples_in_window: Number of steps scored.
        diverged: Whether the run blew up.
        status: Closed-loop status (``completed``, ``diverged``, ...).
        reason: Why the run stopped early, if it did.
        wall_time_s: Wall time of the loop [s].
    """

    max_abs_error_mm: dict[str, float]
    rms_error_mm: dict[str, float]
    peak_torque_nm: list[float]
    rms_torque_nm: list[float]
    window_s: tuple[float, float]
    samples_in_window: int
    diverged: bool
    status: str
    reason: str
    wall_time_s: float

    def to_json(self) -> dict[str, Any]:
        """Plain values, with NaN as None (JSON has no NaN; `vlctrl.results.outputs.json_safe`)."""

        return {
            "max_abs_error_mm": json_safe(self.max_abs_error_mm),
            "rms_error_mm": json_safe(self.rms_error_mm),
            "peak_torque_nm": json_safe(self.peak_torque_nm),
            "rms_torque_nm": json_safe(self.rms_torque_nm),
            "window_s": list(self.window_s),
            "samples_in_window": self.samples_in_window,
            "diverged": self.diverged,
            "status": self.status,
            "reason": self.reason,
            "wall_time_s": self.wall_time_s,
        }


def tip_error(recording: Recording, lengths: ArrayLike, reference: Trajectory) -> FloatArray:
    """Reference minus actual tip position at every recorded step [m], ``(K, 2)``."""
    return reference.position(recording.t) - tip_position(lengths, recording.q)


def window_mask(t: ArrayLike, window: tuple[float, float], dt: float) -> NDArray[np.bool_]:
    """Samples with start <= t <= end (to a tenth of a step, so float times do not drop an end)."""
    t_ = np.asarray(t)
    slack = 0.1 * dt
    return (t_ >= window[0] - slack) & (t_ <= window[1] + slack)


def _axis_stats(values: FloatArray) -> tuple[dict[str, float], dict[str, float]]:
    if values.shape[0] == 0:
        nan = float("nan")
        return {"x": nan, "y": nan}, {"x": nan, "y": nan}
    max_abs = np.max(np.abs(values), axis=0) * 1e3
    rms = np.sqrt(np.mean(values**2, axis=0)) * 1e3
    return (
        {"x": float(max_abs[0]), "y": float(max_abs[1])},
        {"x": float(rms[0]), "y": float(rms[1])},
    )


def compute_metrics(
    recording: Recording, lengths: ArrayLike, reference: Trajectory, window: tuple[float, float]
) -> Metrics:
    """Score ``recording`` against ``reference`` over ``window`` [s]."""
    error = tip_error(recording, lengths, reference)
    mask = window_mask(recording.t, window, recording.dt)
    max_abs, rms = _axis_stats(error[mask])
    nq = recording.tau.shape[1]
    if recording.steps:
        peak = np.max(np.abs(recording.tau), axis=0).tolist()
        rms_tau = np.sqrt(np.mean(recording.tau**2, axis=0)).tolist()
    else:
        peak = rms_tau = [float("nan")] * nq
    return Metrics(
        max_abs_error_mm=max_abs,
        rms_error_mm=rms,
        peak_torque_nm=[float(v) for v in peak],
        rms_torque_nm=[float(v) for v in rms_tau],
        window_s=window,
        samples_in_window=int(mask.sum()),
        diverged=recording.diverged,
        status=recording.status,
        reason=recording.reason,
        wall_time_s=recording.wall_time_s,
    )
