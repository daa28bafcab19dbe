"""Error and effort metrics of a run, from one streaming accumulator.

The paper reports the tip error "after some initial disturbances"; vlctrl
scores the error over a window (by default from 1 s to the end of the run),
per axis, as max-abs and RMS, in mm. Torques are scored over the whole run,
transient included, because an actuator has to deliver those too.

Every metric in vlctrl comes from `MetricsAccumulator`, fed a chunk of steps
at a time for one arm or a batch of arms: a single run's recording
(`compute_metrics`), a batch as it steps (`vlctrl.sim.batch`) and a run log
read back (`vlctrl.results.log_reader`). It keeps per arm a running max |x|
and sum of x^2, so memory does not grow with the run. Fed the same chunks, it
gives the same numbers bit for bit, whichever caller and however many arms.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlctrl.arm.kinematics import tip_position
from vlctrl.results.outputs import json_safe

if TYPE_CHECKING:
    from vlctrl.references.trajectories import Trajectory
    from vlctrl.sim.recording import Recording

__all__ = [
    "CHUNK_STEPS",
    "Metrics",
    "MetricsAccumulator",
    "compute_metrics",
    "tip_error",
    "window_mask",
]

FloatArray = NDArray[np.float64]

CHUNK_STEPS = 1000  # steps per chunk fed to the accumulator, by every caller alike


@dataclass(frozen=True)
class Metrics:
    """Scores of one run. Errors are reference minus actual; NaN where the window holds no sample.

    Attributes:
        max_abs_error_mm: Per-axis max |error| over the window [mm], {"x", "y"}.
        rms_error_mm: Per-axis RMS error over the window [mm], {"x", "y"}.
        peak_torque_nm: Per-joint max |tau| over the run [N*m].
        rms_torque_nm: Per-joint RMS tau over the run [N*m].
        window_s: The window actually scored [s]: the scenario's, its end cut to
            the last step of a run that stopped early.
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
            "window_s": json_safe(list(self.window_s)),
            "samples_in_window": self.samples_in_window,
            "diverged": self.diverged,
            "status": self.status,
            "reason": self.reason,
            "wall_time_s": self.wall_time_s,
        }

    @classmethod
    def from_record(cls, record: dict[str, Any] | None, error: str | None = None) -> Metrics:
        """The metrics of a `vlctrl.results.records.run_record` (None values as NaN).

        A run that raised (``record`` None) becomes status ``"error"`` with the message as reason.
        """
        nan = math.nan
        if record is None:
            return cls(
                max_abs_error_mm={"x": nan, "y": nan},
                rms_error_mm={"x": nan, "y": nan},
                peak_torque_nm=[nan],
                rms_torque_nm=[nan],
                window_s=(nan, nan),
                samples_in_window=0,
                diverged=False,
                status="error",
                reason=error or "",
                wall_time_s=0.0,
            )

        def axes(key: str) -> dict[str, float]:
            return {k: nan if v is None else float(v) for k, v in record[key].items()}

        def joints(key: str) -> list[float]:
            return [nan if v is None else float(v) for v in record[key]]

        start, end = (nan if v is None else float(v) for v in record["window_s"])
        return cls(
            max_abs_error_mm=axes("max_abs_error_mm"),
            rms_error_mm=axes("rms_error_mm"),
            peak_torque_nm=joints("peak_torque_nm"),
            rms_torque_nm=joints("rms_torque_nm"),
            window_s=(start, end),
            samples_in_window=int(record["samples_in_window"]),
            diverged=bool(record["diverged"]),
            status=str(record["status"]),
            reason=str(record["reason"]),
            wall_time_s=float(record["wall_time_s"]),
        )


def window_mask(t: ArrayLike, window: tuple[float, float], dt: float) -> NDArray[np.bool_]:
    """Samples with start <= t <= end (to a tenth of a step, so float times do not drop an end)."""
    t_ = np.asarray(t)
    slack = 0.1 * dt
    return (t_ >= window[0] - slack) & (t_ <= window[1] + slack)


def tip_error(recording: Recording, lengths: ArrayLike, reference: Trajectory) -> FloatArray:
    """Reference minus actual tip position at every recorded step [m], ``(K, 2)``."""
    return reference.position(recording.t) - tip_position(lengths, recording.q)


class MetricsAccumulator:
    """Running per-arm scores, fed a chunk of steps at a time.

    Args:
        windows: Each arm's metric window [s], (start, end).
        links: Joints per arm (torques are scored per joint).
        dt: Control step [s] (the tolerance on the window's ends).
    """

    def __init__(self, windows: Sequence[tuple[float, float]], links: int, dt: float) -> None:
        arms = len(windows)
        self.windows = [(float(a), float(b)) for a, b in windows]
        self.dt = dt
        self.error_max = np.zeros((arms, 2))
        self.error_sumsq = np.zeros((arms, 2))
        self.window_count = np.zeros(arms, dtype=np.int64)
        self.tau_max = np.zeros((arms, links))
        self.tau_sumsq = np.zeros((arms, links))
        self.steps = np.zeros(arms, dtype=np.int64)

    def in_window(self, t: ArrayLike) -> NDArray[np.bool_]:
        """Which of the times t [s] each arm scores, ``(B, K)``."""
        return np.stack([window_mask(t, window, self.dt) for window in self.windows])

    def add(
        self,
        t: ArrayLike,
        error: ArrayLike | None,
        tau: ArrayLike | None,
        rows: ArrayLike,
    ) -> None:
        """Score the first ``rows[b]`` steps of the chunk for each arm b.

        Args:
            t: The chunk's times [s], ``(K,)``.
            error: Reference minus actual tip [m], ``(B, K, 2)`` (None: no step of
                the chunk is in any arm's window).
            tau: Applied torques [N m], ``(B, K, N)``, or None (a log without them).
            rows: Valid steps of the chunk per arm, ``(B,)``.
        """
        in_window = self.in_window(t)
        for b, count in enumerate(np.asarray(rows, dtype=np.int64).tolist()):
            if count <= 0:
                continue
            self.steps[b] += count
            mask = in_window[b, :count]
            if error is not None and mask.any():
                scored = np.asarray(error)[b, :count][mask]  # (M, 2), contiguous
                # np.maximum keeps a NaN once seen, as a max over the whole run would
                self.error_max[b] = np.maximum(self.error_max[b], np.max(np.abs(scored), axis=0))
                self.error_sumsq[b] += np.sum(scored * scored, axis=0)
                self.window_count[b] += scored.shape[0]
            if tau is not None:
                applied = np.asarray(tau)[b, :count]
                self.tau_max[b] = np.maximum(self.tau_max[b], np.max(np.abs(applied), axis=0))
                self.tau_sumsq[b] += np.sum(applied * applied, axis=0)

    def metrics(
        self,
        b: int,
        *,
        steps_planned: int,
        status: str = "completed",
        reason: str = "",
        wall_time_s: float = 0.0,
    ) -> Metrics:
        """Arm ``b``'s scores so far, for a run of ``steps_planned`` steps."""
        nan = math.nan
        steps = int(self.steps[b])
        count = int(self.window_count[b])
        max_abs = self.error_max[b] * 1e3 if count else np.full(2, nan)
        rms = np.sqrt(self.error_sumsq[b] / count) * 1e3 if count else np.full(2, nan)
        links = self.tau_max.shape[1]
        peak = self.tau_max[b] if steps else np.full(links, nan)
        rms_tau = np.sqrt(self.tau_sumsq[b] / steps) if steps else np.full(links, nan)
        start, end = self.windows[b]
        if steps < steps_planned:  # a run that stopped early scores its window up to its end
            end = min(end, steps * self.dt)
        return Metrics(
            max_abs_error_mm={"x": float(max_abs[0]), "y": float(max_abs[1])},
            rms_error_mm={"x": float(rms[0]), "y": float(rms[1])},
            peak_torque_nm=[float(v) for v in peak],
            rms_torque_nm=[float(v) for v in rms_tau],
            window_s=(start, end),
            samples_in_window=count,
            diverged=status == "diverged",
            status=status,
            reason=reason,
            wall_time_s=wall_time_s,
        )


def compute_metrics(
    recording: Recording, lengths: ArrayLike, reference: Trajectory, window: tuple[float, float]
) -> Metrics:
    """Score ``recording`` against ``reference`` over ``window`` [s]."""
    accumulator = MetricsAccumulator([window], recording.q.shape[1], recording.dt)
    for first in range(0, recording.steps, CHUNK_STEPS):
        chunk = slice(first, min(recording.steps, first + CHUNK_STEPS))
        t = recording.t[chunk]
        error = reference.position(t) - tip_position(lengths, recording.q[chunk])
        accumulator.add(t, error[None], recording.tau[chunk][None], [t.shape[0]])
    return accumulator.metrics(
        0,
        steps_planned=recording.steps_planned,
        status=recording.status,
        reason=recording.reason,
        wall_time_s=recording.wall_time_s,
    )
