"""Error and effort metrics of a run, from one streaming accumulator.

The paper reports the tip error "after some initial disturbances"; vlctrl
scores the error over a window (by default from 1 s to the end of the run),
per axis, as max-abs and RMS, in mm. Torques are scored over the whole run,
transient included, because an actuator has to deliver those too.

Every metric in vlctrl comes from `MetricsAccumulator`, fed a chunk of steps
at a time for one arm or a batch of arms: a single run's recording
(`compute_metrics`), a batch as it steps (`vlctrl.pipeline` hands it the
chunks `vlctrl.sim.batch` records) and a run log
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
from vlctrl.recording import CHUNK_STEPS
from vlctrl.results.outputs import json_safe

if TYPE_CHECKING:
    from vlctrl.recording import Recording
    from vlctrl.references.trajectories import Trajectory

__all__ = [
    "CHUNK_STEPS",
    "PRE_PUSH_S",
    "Metrics",
    "MetricsAccumulator",
    "PushMetrics",
    "compute_metrics",
    "tip_error",
    "window_mask",
]

FloatArray = NDArray[np.float64]

PRE_PUSH_S = 0.5  # the error before a push is scored over this long before it [s]
RECOVERY_FACTOR = 2.0  # recovered: back within this many times the error before the push


@dataclass(frozen=True)
class PushMetrics:
    """How a run took a push at the tip (`vlctrl.scenario.specs.Conditions.tip_force_n`).

    Errors are the norm of the tip error (reference minus actual) [mm].

    Attributes:
        window_s: The push [s], (start, end).
        baseline_error_mm: Max error over the `PRE_PUSH_S` before the push (from
            the metric window's start at the earliest, so without the start-up).
        peak_error_mm: Max error during the push.
        recovery_s: Time from the end of the push until the error is back, for
            good, within `RECOVERY_FACTOR` times the baseline [s]; None if it
            never is before the run ends.
    """

    window_s: tuple[float, float]
    baseline_error_mm: float
    peak_error_mm: float
    recovery_s: float | None

    def to_json(self) -> dict[str, Any]:
        """Plain values (NaN as None)."""
        return json_safe(
            {
                "window_s": list(self.window_s),
                "baseline_error_mm": self.baseline_error_mm,
                "peak_error_mm": self.peak_error_mm,
                "recovery_s": self.recovery_s,
            }
        )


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
    push: PushMetrics | None = None

    def to_json(self) -> dict[str, Any]:
        """Plain values, with NaN as None (JSON has no NaN; `vlctrl.results.outputs.json_safe`)."""
        push = {} if self.push is None else {"push": self.push.to_json()}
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
            **push,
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
        push = record.get("push")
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
            push=None
            if push is None
            else PushMetrics(
                window_s=(float(push["window_s"][0]), float(push["window_s"][1])),
                baseline_error_mm=nan
                if push["baseline_error_mm"] is None
                else float(push["baseline_error_mm"]),
                peak_error_mm=nan
                if push["peak_error_mm"] is None
                else float(push["peak_error_mm"]),
                recovery_s=None if push["recovery_s"] is None else float(push["recovery_s"]),
            ),
        )


def window_mask(t: ArrayLike, window: tuple[float, float], dt: float) -> NDArray[np.bool_]:
    """Samples with start <= t <= end (to a tenth of a step, so float times do not drop an end)."""
    t_ = np.asarray(t)
    slack = 0.1 * dt
    return (t_ >= window[0] - slack) & (t_ <= window[1] + slack)


def tip_error(recording: Recording, lengths: ArrayLike, reference: Trajectory) -> FloatArray:
    """Reference minus actual tip position at every recorded step [m], ``(K, 2)``."""
    return reference.position(recording.t) - tip_position(lengths, recording.q)


def _add_max_and_squares(
    peak: FloatArray, sumsq: FloatArray, values: FloatArray, counted: NDArray[np.bool_]
) -> tuple[FloatArray, FloatArray]:
    """``peak`` = max(peak, |x|) and ``sumsq`` += x^2 over the counted steps of each arm.

    ``values`` ``(B, K, C)``, ``counted`` ``(K, B, 1)``; ``peak``, ``sumsq`` ``(B, C)``.
    """
    steps_first = np.ascontiguousarray(np.moveaxis(values, 1, 0))  # (K, B, C)
    with np.errstate(over="ignore", invalid="ignore"):  # in steps no arm counts
        magnitude = np.abs(steps_first)
        square = steps_first * steps_first
        if not counted.all():  # (every step of every arm counts in most chunks)
            magnitude = np.where(counted, magnitude, 0.0)
            square = np.where(counted, square, 0.0)
    # np.maximum keeps a NaN once seen, as a max over the whole run would
    return np.maximum(peak, magnitude.max(axis=0)), sumsq + square.sum(axis=0)


class MetricsAccumulator:
    """Running per-arm scores, fed a chunk of steps at a time.

    Args:
        windows: Each arm's metric window [s], (start, end).
        links: Joints per arm (torques are scored per joint).
        dt: Control step [s] (the tolerance on the window's ends).
        pushes: Each arm's push window [s], or None for an arm not pushed
            (default: none is); its scores need the error from `PRE_PUSH_S`
            before the push to the end of the run (`error_span`).
    """

    def __init__(
        self,
        windows: Sequence[tuple[float, float]],
        links: int,
        dt: float,
        pushes: Sequence[tuple[float, float] | None] = (),
    ) -> None:
        arms = len(windows)
        self.pushes = list(pushes) or [None] * arms
        self.push_baseline = np.zeros(arms)
        self.push_peak = np.zeros(arms)
        self.push_exceeded = np.full(arms, -np.inf)  # last time after the push beyond 2x baseline
        self.windows = [(float(a), float(b)) for a, b in windows]
        # each distinct window is evaluated once per chunk (a batch's arms mostly share one)
        self._distinct = sorted(set(self.windows))
        position = {window: i for i, window in enumerate(self._distinct)}
        self._window_of = np.array([position[w] for w in self.windows], dtype=np.intp)
        self.dt = dt
        self.error_max = np.zeros((arms, 2))
        self.error_sumsq = np.zeros((arms, 2))
        self.window_count = np.zeros(arms, dtype=np.int64)
        self.tau_max = np.zeros((arms, links))
        self.tau_sumsq = np.zeros((arms, links))
        self.steps = np.zeros(arms, dtype=np.int64)

    def in_window(self, t: ArrayLike) -> NDArray[np.bool_]:
        """Which of the times t [s] each arm scores, ``(B, K)``."""
        masks = np.stack([window_mask(t, window, self.dt) for window in self._distinct])
        return masks[self._window_of]

    def error_span(self, t: ArrayLike) -> NDArray[np.bool_]:
        """Which of the times t [s] any arm needs the tip error at, ``(K,)``."""
        t_ = np.asarray(t)
        needed = np.asarray(self.in_window(t_).any(axis=0))
        for push in self.pushes:
            if push is not None:
                needed |= t_ >= push[0] - PRE_PUSH_S - 0.1 * self.dt
        return needed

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
        counts = np.asarray(rows, dtype=np.int64)
        t_ = np.asarray(t)
        # All arms at once, steps first: ``(K, B, .)`` arrays, reduced over the steps in order
        # (numpy sums along the outer axis term by term), a step outside an arm's valid rows
        # or its window counting as 0, which leaves a running max of |x| and a sum of squares
        # exactly as they were: an arm's scores are those of its own steps alone.
        valid = np.arange(t_.shape[0])[:, None] < counts  # (K, B)
        self.steps += np.maximum(counts, 0)
        if error is not None:
            error_ = np.asarray(error)
            for b in np.flatnonzero(counts > 0).tolist():
                push = self.pushes[b]
                if push is not None:
                    count = int(counts[b])
                    self._add_push(b, t_[:count], error_[b, :count], push)
            scored = (self.in_window(t_).T & valid)[..., None]  # (K, B, 1)
            if scored.any():
                self.error_max, self.error_sumsq = _add_max_and_squares(
                    self.error_max, self.error_sumsq, error_, scored
                )
                self.window_count += scored[..., 0].sum(axis=0)
        if tau is not None and valid.any():
            self.tau_max, self.tau_sumsq = _add_max_and_squares(
                self.tau_max, self.tau_sumsq, np.asarray(tau), valid[..., None]
            )

    def _add_push(
        self, b: int, t: FloatArray, error: FloatArray, push: tuple[float, float]
    ) -> None:
        start, end = push
        slack = 0.1 * self.dt
        norm = np.hypot(error[:, 0], error[:, 1])
        # the error before the push: over PRE_PUSH_S before it, the start-up transient left out
        since = max(start - PRE_PUSH_S, self.windows[b][0])
        before = (t >= since - slack) & (t < start - slack)
        during = (t >= start - slack) & (t <= end + slack)
        if before.any():
            self.push_baseline[b] = max(self.push_baseline[b], float(np.max(norm[before])))
        if during.any():
            self.push_peak[b] = max(self.push_peak[b], float(np.max(norm[during])))
        after = t > end + slack
        beyond = after & (norm > RECOVERY_FACTOR * self.push_baseline[b])
        if beyond.any():
            self.push_exceeded[b] = float(t[beyond][-1])

    def push_metrics(self, b: int, end_of_run: float) -> PushMetrics | None:
        """Arm ``b``'s push scores, if it was pushed; the run's data end at ``end_of_run`` [s]."""
        push = self.pushes[b]
        if push is None:
            return None
        last = float(self.push_exceeded[b])
        if last >= end_of_run - 1.5 * self.dt:
            recovery: float | None = None  # still beyond when the run ended
        else:
            recovery = max(0.0, last + self.dt - push[1]) if math.isfinite(last) else 0.0
        return PushMetrics(
            window_s=push,
            baseline_error_mm=float(self.push_baseline[b]) * 1e3,
            peak_error_mm=float(self.push_peak[b]) * 1e3,
            recovery_s=recovery,
        )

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
            push=self.push_metrics(b, steps * self.dt),
        )


def compute_metrics(
    recording: Recording,
    lengths: ArrayLike,
    reference: Trajectory,
    window: tuple[float, float],
    *,
    push: tuple[float, float] | None = None,
) -> Metrics:
    """Score ``recording`` against ``reference`` over ``window`` [s] (and a push, if any)."""
    accumulator = MetricsAccumulator([window], recording.q.shape[1], recording.dt, [push])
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
