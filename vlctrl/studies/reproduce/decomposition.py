r"""The digital PI's tracking error split into what each of its differences from Fig. 8 adds.

The paper simulates Fig. 8 as one continuous system; a 10 kHz digital
controller differs from it in two ways, and the loop's finite bandwidth
leaves an error either way. Three runs of one case with the same gains, on
the same time grid, separate them:

- ``continuous`` (`vlctrl.control.pi.ContinuousPI`): no sampling, no hold,
  no start-up error; what is left is the loop's finite bandwidth, the error
  the paper's method itself leaves;
- ``tustin-cancelled``: the digital PI (`vlctrl.control.pi.DiscretePI`) with
  its integral started at -(dt/2) v_ref(0) (`start_up_cancelling_integral`),
  which cancels its start-up error: bandwidth + sampling and hold;
- ``tustin``: the digital PI as it runs: bandwidth + sampling and hold + the
  start-up error.

Why -(dt/2) v_ref(0): the Tustin PI's output is F[k] = Kp e[k] + Ki (x[k] +
(dt/2) e[k]) with x[k] = dt (e[0] + ... + e[k-1]), whose integral estimate
x[k] + (dt/2) e[k] is the trapezoid rule plus (dt/2) e[0]. Every reference
starts at the tip with the arm at rest, so e[0] = v_ref(0): the estimate
runs (dt/2) v_ref(0) ahead of the true integral, which for a PI on tip
velocity is the tip-position error (nothing feeds position back, so the
offset stays for good).

Differences of the error series give the components (`decompose`):
start-up = tustin - tustin-cancelled, sampling and hold = tustin-cancelled -
continuous, bandwidth = continuous; they sum to the digital PI's error
sample by sample. The runs at dt/2 show the start-up offset halving with the
step while the continuous PI does not change.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vlctrl.references.trajectories import Trajectory
from vlctrl.results.metrics import Metrics
from vlctrl.scenario.specs import Gains
from vlctrl.studies.reproduce.cases import DecompositionKey
from vlctrl.studies.reproduce.results import AXES, XY, ratio

__all__ = [
    "COMPONENTS",
    "HALF_DT_VARIANTS",
    "VARIANTS",
    "Decomposition",
    "ErrorStats",
    "VariantRun",
    "decompose",
    "start_up_cancelling_integral",
]

FloatArray = NDArray[np.float64]

# The runs of a decomposition at the case's step, and at half of it.
VARIANTS = ("tustin", "tustin-cancelled", "continuous")
HALF_DT_VARIANTS = ("tustin-half-dt", "continuous-half-dt")
# The components, in the order they add up to the digital PI's error ("total").
COMPONENTS = ("bandwidth", "hold", "start_up", "total")


def start_up_cancelling_integral(reference: Trajectory, dt: float) -> FloatArray:
    """-(dt/2) v_ref(0) [m], ``(2,)``: the initial integral that cancels the start-up error.

    Set as `vlctrl.control.tip_pi.TipPIController.initial_integral` before the run.

    Args:
        reference: The tip reference (its velocity at t = 0 [m/s]).
        dt: The control step [s].
    """
    return -(dt / 2) * np.asarray(reference.velocity(0.0), dtype=float).reshape(2)


@dataclass(frozen=True)
class ErrorStats:
    """One error series over the metric window, per axis [mm].

    Attributes:
        max_abs_mm: max |e|.
        mean_mm: Its mean.
        rms_mm: Its RMS.
    """

    max_abs_mm: XY
    mean_mm: XY
    rms_mm: XY

    @classmethod
    def of(cls, error_mm: FloatArray) -> ErrorStats:
        """The statistics of ``error_mm`` [mm], ``(T, 2)`` (NaN if T is 0)."""
        series = np.asarray(error_mm, dtype=float).reshape(-1, 2)
        if not series.shape[0]:
            nan = XY(math.nan, math.nan)
            return cls(nan, nan, nan)

        def per_axis(values: FloatArray) -> XY:
            return XY(float(values[0]), float(values[1]))

        return cls(
            max_abs_mm=per_axis(np.abs(series).max(axis=0)),
            mean_mm=per_axis(series.mean(axis=0)),
            rms_mm=per_axis(np.sqrt(np.mean(series**2, axis=0))),
        )

    def to_json(self) -> dict[str, Any]:
        """``{max_abs_mm, mean_mm, rms_mm}``, each ``{x, y}``."""
        return {
            "max_abs_mm": self.max_abs_mm.to_json(),
            "mean_mm": self.mean_mm.to_json(),
            "rms_mm": self.rms_mm.to_json(),
        }


def decompose(
    digital_mm: FloatArray, cancelled_mm: FloatArray, continuous_mm: FloatArray
) -> dict[str, ErrorStats]:
    """The components of the digital PI's error, each over the window, by `COMPONENTS` name.

    Args:
        digital_mm: The digital PI's tip error [mm], ``(T, 2)``.
        cancelled_mm: The same with its start-up error cancelled [mm], ``(T, 2)``.
        continuous_mm: The continuous PI's [mm], ``(T, 2)``, on the same time grid.

    Returns:
        ``bandwidth`` (the continuous error), ``hold`` (cancelled - continuous),
        ``start_up`` (digital - cancelled) and ``total`` (the digital error),
        which is their sum sample by sample.

    Raises:
        ValueError: the series are not on one grid.
    """
    digital, cancelled, continuous = (
        np.asarray(a, dtype=float) for a in (digital_mm, cancelled_mm, continuous_mm)
    )
    if not digital.shape == cancelled.shape == continuous.shape:
        raise ValueError(
            f"the error series differ in shape: {digital.shape}, {cancelled.shape}, "
            f"{continuous.shape}"
        )
    return {
        "bandwidth": ErrorStats.of(continuous),
        "hold": ErrorStats.of(cancelled - continuous),
        "start_up": ErrorStats.of(digital - cancelled),
        "total": ErrorStats.of(digital),
    }


@dataclass(frozen=True)
class VariantRun:
    """One run of a decomposition.

    Attributes:
        status: ``completed``, ``diverged``, ...
        dt_s: Its control step [s].
        error: Its tip error over the window [mm].
        peak_torque_nm: The largest peak joint torque over the run [N m] (None: none).
        wall_time_s: Its closed loop's wall time [s].
    """

    status: str
    dt_s: float
    error: ErrorStats
    peak_torque_nm: float | None
    wall_time_s: float

    @classmethod
    def from_run(cls, metrics: Metrics, dt: float, error_mm: FloatArray) -> VariantRun:
        """From a run's metrics and its error series over the window [mm]."""
        peaks = [float(v) for v in metrics.peak_torque_nm if v is not None and math.isfinite(v)]
        return cls(
            status=metrics.status,
            dt_s=dt,
            error=ErrorStats.of(error_mm),
            peak_torque_nm=max(peaks, default=None),
            wall_time_s=metrics.wall_time_s,
        )

    @property
    def completed(self) -> bool:
        """Whether the run ran to its end."""
        return self.status == "completed"

    def to_json(self) -> dict[str, Any]:
        """As ``analysis.json``'s ``decompositions`` hold it."""
        return {
            "status": self.status,
            "dt_s": self.dt_s,
            **self.error.to_json(),
            "peak_torque_nm": self.peak_torque_nm,
            "wall_time_s": self.wall_time_s,
        }


@dataclass(frozen=True)
class Decomposition:
    """The digital PI's error on one case with one gain set, split by its causes.

    Attributes:
        key: Its case and gain set.
        gains: The gains of all its runs (Kp [N s/m], Ki [N/m]).
        dt_s: The case's control step [s].
        window_s: The metric window [s].
        reference_velocity_m_s: v_ref(0) (x, y) [m/s].
        runs: Each run by `VARIANTS` / `HALF_DT_VARIANTS` name.
        components: By `COMPONENTS` name; empty if a run at dt did not complete.
        error: What stopped it, if something did.
        wall_time_s: All its runs [s].
    """

    key: DecompositionKey
    gains: Gains
    dt_s: float
    window_s: tuple[float, float]
    reference_velocity_m_s: tuple[float, float]
    runs: Mapping[str, VariantRun] = field(default_factory=dict)
    components: Mapping[str, ErrorStats] = field(default_factory=dict)
    error: str | None = None
    wall_time_s: float | None = None

    @property
    def complete(self) -> bool:
        """Whether the three runs at dt completed and were decomposed."""
        return bool(self.components)

    @property
    def predicted_start_up_mm(self) -> XY:
        """-(dt/2) v_ref(0) per axis [mm]: the start-up component's predicted mean."""
        vx, vy = self.reference_velocity_m_s
        return XY(-self.dt_s / 2 * vx * 1e3 + 0.0, -self.dt_s / 2 * vy * 1e3 + 0.0)

    def component(self, name: str) -> ErrorStats | None:
        """The component ``name`` (None: not decomposed)."""
        return self.components.get(name)

    def share(self, name: str, axis: str) -> float:
        """max |component| over max |digital error| on ``axis`` [-] (NaN: not measured)."""
        part, total = self.components.get(name), self.components.get("total")
        if part is None or total is None:
            return math.nan
        return ratio(part.max_abs_mm[axis], total.max_abs_mm[axis])

    def offset_mm(self, *, half_dt: bool = False) -> XY | None:
        """Mean digital minus mean continuous error, at dt or dt/2 [mm] (None: not run)."""
        names = HALF_DT_VARIANTS if half_dt else ("tustin", "continuous")
        digital, continuous = (self.runs.get(name) for name in names)
        if digital is None or continuous is None:
            return None
        if not (digital.completed and continuous.completed):
            return None
        return XY(
            *(
                _difference(digital.error.mean_mm[axis], continuous.error.mean_mm[axis])
                for axis in AXES
            )
        )

    def offset_halving_ratio(self, axis: str) -> float:
        """The offset at dt over the offset at dt/2 on ``axis`` [-] (2 for an O(dt) offset)."""
        full, half = self.offset_mm(), self.offset_mm(half_dt=True)
        if full is None or half is None:
            return math.nan
        return ratio(full[axis], half[axis])

    def continuous_step_change(self, axis: str) -> float:
        """|max |e| at dt/2 - at dt| / max |e| at dt of the continuous PI on ``axis`` [-]."""
        full, half = self.runs.get("continuous"), self.runs.get("continuous-half-dt")
        if full is None or half is None or not (full.completed and half.completed):
            return math.nan
        a, b = full.error.max_abs_mm[axis], half.error.max_abs_mm[axis]
        if a is None or b is None or not a:
            return math.nan
        return abs(b - a) / abs(a)

    def to_json(self) -> dict[str, Any]:
        """As ``analysis.json``'s ``decompositions`` hold it."""
        return {
            **self.key.to_json(),
            "gains": {"kp": self.gains.kp, "ki": self.gains.ki},
            "dt_s": self.dt_s,
            "window_s": list(self.window_s),
            "reference_velocity_at_0_m_s": list(self.reference_velocity_m_s),
            "predicted_start_up_mm": self.predicted_start_up_mm.to_json(),
            "runs": {name: run.to_json() for name, run in self.runs.items()},
            "components": {name: part.to_json() for name, part in self.components.items()},
            "offset_mm": _optional(self.offset_mm()),
            "offset_half_dt_mm": _optional(self.offset_mm(half_dt=True)),
            "error": self.error,
            "wall_time_s": self.wall_time_s,
        }


def _difference(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else a - b


def _optional(value: XY | None) -> dict[str, float | None] | None:
    return None if value is None else value.to_json()
