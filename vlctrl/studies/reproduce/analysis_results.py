"""What the analysis of a reproduction found, as typed values: the linearised loop, gravity, errata.

- `LoopSummary` (with `ModeSummary`, `ModalMargins`, `AxisResponse`,
  `StepInfo`): python-control's view of the tip-velocity loop at q0;
- `PredictedError`: the error the linear loop predicts for a case;
- `GravitySummary`: gravity at q0 against the tip PI;
- `AnalysisResult`: all of it, with the errata checks (``analysis.json``'s ``analysis``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from vlctrl.studies.reproduce.analysis import ErrataChecks, GravityLoad, LoopAnalysis
from vlctrl.studies.reproduce.cases import CaseKey
from vlctrl.studies.reproduce.results import AXES, XY

__all__ = [
    "AnalysisResult",
    "AxisResponse",
    "GravitySummary",
    "LoopSummary",
    "ModalMargins",
    "ModeSummary",
    "PredictedError",
    "StepInfo",
]


@dataclass(frozen=True)
class ModalMargins:
    """Stability margins of the loop along one principal direction.

    Attributes:
        gain_margin: python-control's ``margin`` of the continuous loop [-] (inf: none).
        phase_margin_deg: Its phase margin [deg].
        phase_crossover_rad_s: Its phase crossover [rad/s].
        crossover_rad_s: Its gain crossover [rad/s].
        discrete_crossover_rad_s: Gain crossover of the digital loop [rad/s].
        discrete_phase_margin_deg: Its phase margin [deg].
        discrete_gain_margin: Its gain margin [-].
    """

    gain_margin: float
    phase_margin_deg: float
    phase_crossover_rad_s: float
    crossover_rad_s: float
    discrete_crossover_rad_s: float
    discrete_phase_margin_deg: float
    discrete_gain_margin: float

    def to_json(self) -> dict[str, float]:
        """By field name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class ModeSummary:
    """The tip-velocity loop along one principal direction of K = J M^-1 T.

    Attributes:
        eigenvalue: lambda [1/kg]: tip acceleration per unit tip effort along it.
        direction: Its unit vector (x, y) [-].
        margins: Its stability margins.
        bandwidth_continuous_rad_s: -3 dB closed-loop bandwidth, continuous model [rad/s].
        bandwidth_discrete_rad_s: The same, digital loop [rad/s].
    """

    eigenvalue: float
    direction: tuple[float, float]
    margins: ModalMargins
    bandwidth_continuous_rad_s: float
    bandwidth_discrete_rad_s: float


# python-control's step_info keys, in its order, and the `StepInfo` fields they fill.
_STEP_INFO_KEYS = (
    ("RiseTime", "rise_time_s"),
    ("SettlingTime", "settling_time_s"),
    ("SettlingMin", "settling_min"),
    ("SettlingMax", "settling_max"),
    ("Overshoot", "overshoot_percent"),
    ("Undershoot", "undershoot_percent"),
    ("Peak", "peak"),
    ("PeakTime", "peak_time_s"),
    ("SteadyStateValue", "steady_state_value"),
)


@dataclass(frozen=True)
class StepInfo:
    """python-control's ``step_info`` of a unit step in v_ref on one axis.

    Attributes:
        rise_time_s: 10 % to 90 % rise time [s].
        settling_time_s: Time to stay within 2 % [s] (NaN: not within the horizon).
        settling_min: Smallest value after the rise [-].
        settling_max: Largest value after the rise [-].
        overshoot_percent: Overshoot [%].
        undershoot_percent: Undershoot [%].
        peak: Peak value [-].
        peak_time_s: Time of the peak [s].
        steady_state_value: Final value [-].
    """

    rise_time_s: float
    settling_time_s: float
    settling_min: float
    settling_max: float
    overshoot_percent: float
    undershoot_percent: float
    peak: float
    peak_time_s: float
    steady_state_value: float

    @classmethod
    def from_step_info(cls, info: Mapping[str, float]) -> StepInfo:
        """From ``control.step_info``'s dictionary."""
        return cls(**{name: float(info[key]) for key, name in _STEP_INFO_KEYS})

    def to_json(self) -> dict[str, float]:
        """With python-control's key names."""
        return {key: getattr(self, name) for key, name in _STEP_INFO_KEYS}


@dataclass(frozen=True)
class AxisResponse:
    """The closed loop v_ref -> v on one tip axis.

    Attributes:
        bandwidth_continuous_rad_s: -3 dB bandwidth, continuous (``control.bandwidth``) [rad/s].
        bandwidth_discrete_rad_s: The same, digital loop [rad/s].
        step: Its step response.
    """

    bandwidth_continuous_rad_s: float
    bandwidth_discrete_rad_s: float
    step: StepInfo


@dataclass(frozen=True)
class LoopSummary:
    """python-control's view of the tip-velocity loop at q0 with one gain set.

    Attributes:
        kp: Kp [N s/m].
        ki: Ki [N/m].
        modes: The two principal directions, the stiffer first.
        axes: The response per tip axis (x, y).
        poles_continuous: Closed-loop poles of the continuous model [rad/s].
        poles_discrete_s: The digital loop's poles as s = ln(z) / dt [rad/s].
        jacobian_singular_values_m: Of J(q0) [m/rad].
    """

    kp: float
    ki: float
    modes: tuple[ModeSummary, ModeSummary]
    axes: Mapping[str, AxisResponse]
    poles_continuous: tuple[complex, ...]
    poles_discrete_s: tuple[complex, ...]
    jacobian_singular_values_m: tuple[float, float]

    @classmethod
    def from_analysis(cls, loop: LoopAnalysis) -> LoopSummary:
        """From `analysis.analyse_loop`."""
        bandwidth = loop.bandwidth_rad_s
        modes = tuple(
            ModeSummary(
                eigenvalue=loop.mobility_eigenvalues[i],
                direction=(
                    float(loop.mobility_directions[0, i]),
                    float(loop.mobility_directions[1, i]),
                ),
                margins=ModalMargins(**loop.modal_margins[i]),
                bandwidth_continuous_rad_s=bandwidth[f"mode{i + 1}_continuous"],
                bandwidth_discrete_rad_s=bandwidth[f"mode{i + 1}_discrete"],
            )
            for i in range(2)
        )
        axes = {
            axis: AxisResponse(
                bandwidth_continuous_rad_s=bandwidth[f"{axis}_continuous"],
                bandwidth_discrete_rad_s=bandwidth[f"{axis}_discrete"],
                step=StepInfo.from_step_info(loop.step[axis]),
            )
            for axis in AXES
        }
        return cls(
            kp=loop.kp,
            ki=loop.ki,
            modes=(modes[0], modes[1]),
            axes=axes,
            poles_continuous=tuple(complex(p) for p in loop.poles_continuous),
            poles_discrete_s=tuple(complex(p) for p in loop.poles_discrete_s),
            jacobian_singular_values_m=loop.singular_values,
        )

    @property
    def pole_magnitudes_rad_s(self) -> list[float]:
        """|p| of the continuous closed-loop poles, slowest first [rad/s]."""
        return sorted(abs(p) for p in self.poles_continuous)

    def to_json(self) -> dict[str, Any]:
        """The loop as ``analysis.json`` holds it (``analysis.loops``)."""
        bandwidth: dict[str, float] = {}
        for i, mode in enumerate(self.modes, start=1):
            bandwidth[f"mode{i}_discrete"] = mode.bandwidth_discrete_rad_s
            bandwidth[f"mode{i}_continuous"] = mode.bandwidth_continuous_rad_s
        for axis, response in self.axes.items():
            bandwidth[f"{axis}_continuous"] = response.bandwidth_continuous_rad_s
            bandwidth[f"{axis}_discrete"] = response.bandwidth_discrete_rad_s
        return {
            "kp": self.kp,
            "ki": self.ki,
            "mobility_eigenvalues": [mode.eigenvalue for mode in self.modes],
            "mobility_directions": [list(mode.direction) for mode in self.modes],
            "modal_margins": [mode.margins.to_json() for mode in self.modes],
            "bandwidth_rad_s": bandwidth,
            "step": {axis: response.step.to_json() for axis, response in self.axes.items()},
            "poles_continuous": list(self.poles_continuous),
            "poles_discrete_s": list(self.poles_discrete_s),
            "jacobian_singular_values_m": list(self.jacobian_singular_values_m),
        }


@dataclass(frozen=True)
class PredictedError:
    """The steady-state tip error the linear digital loop predicts for a case.

    Attributes:
        key: The table's run it is set beside (horizontal plane).
        max_abs_error_mm: Max |error| over the window [mm].
        rms_error_mm: RMS error over the window [mm].
    """

    key: CaseKey
    max_abs_error_mm: XY
    rms_error_mm: XY

    @classmethod
    def from_prediction(
        cls, key: CaseKey, predicted: Mapping[str, Mapping[str, float]]
    ) -> PredictedError:
        """From `analysis.predicted_error`."""
        max_abs, rms = predicted["max_abs_error_mm"], predicted["rms_error_mm"]
        return cls(key, XY.from_json(max_abs), XY.from_json(rms))

    def to_json(self) -> dict[str, Any]:
        """As ``analysis.json`` holds it (``analysis.predicted_error``)."""
        return {
            "max_abs_error_mm": self.max_abs_error_mm.to_json(),
            "rms_error_mm": self.rms_error_mm.to_json(),
        }


@dataclass(frozen=True)
class GravitySummary:
    """Gravity at q0 in the vertical plane against the tip PI of one gain set.

    Attributes:
        torques_nm: Gravity torque on each joint at rest [N m].
        tip_force_n: The tip effort F whose map best matches them [N].
        unmatched_nm: The part no tip effort can produce [N m].
        integral_m: The PI integral state that holds F, |F| / Ki [m].
    """

    torques_nm: tuple[float, ...]
    tip_force_n: tuple[float, float]
    unmatched_nm: float
    integral_m: float

    @classmethod
    def from_load(cls, load: GravityLoad) -> GravitySummary:
        """From `analysis.gravity_load`."""
        fx, fy = load.tip_force_n.tolist()
        return cls(tuple(load.torques_nm.tolist()), (fx, fy), load.unmatched_nm, load.integral_m)

    def to_json(self) -> dict[str, Any]:
        """As ``analysis.json`` holds it (``analysis.gravity``)."""
        return {
            "torques_nm": list(self.torques_nm),
            "tip_force_n": list(self.tip_force_n),
            "unmatched_nm": self.unmatched_nm,
            "integral_m": self.integral_m,
        }


@dataclass(frozen=True)
class AnalysisResult:
    """The linearised loop, the linear prediction, gravity and the errata.

    Attributes:
        position_coupling_per_s: Largest d(q'[k+1])/d(q[k]) at rest [1/s].
        mass_matrix_inverse_diagonal: diag(M^-1) at q0 [1/(kg m^2)].
        loops: The loop analysis per gain set (``paper``, ``tuned``).
        predicted: The linear loop's predicted error per case and gain set.
        gravity: Gravity against the PI, per gain set.
        reference_velocity_at_0_m_s: v_ref(0) per case (x, y) [m/s].
        errata: The numbers behind the paper's errata.
    """

    position_coupling_per_s: float
    mass_matrix_inverse_diagonal: tuple[float, ...]
    loops: Mapping[str, LoopSummary]
    predicted: tuple[PredictedError, ...]
    gravity: Mapping[str, GravitySummary]
    reference_velocity_at_0_m_s: Mapping[str, tuple[float, float]]
    errata: ErrataChecks

    def prediction(self, key: CaseKey) -> PredictedError:
        """The prediction set beside the table's run ``key``."""
        for predicted in self.predicted:
            if predicted.key == key:
                return predicted
        raise KeyError(key)

    def to_json(self) -> dict[str, Any]:
        """``analysis.json``'s ``analysis``."""
        return {
            "position_coupling_per_s": self.position_coupling_per_s,
            "mass_matrix_inverse_diagonal": list(self.mass_matrix_inverse_diagonal),
            "loops": {name: loop.to_json() for name, loop in self.loops.items()},
            "predicted_error": {
                f"{p.key.case}-{p.key.gain_set}": p.to_json() for p in self.predicted
            },
            "gravity": {name: load.to_json() for name, load in self.gravity.items()},
            "reference_velocity_at_0_m_s": {
                name: list(v) for name, v in self.reference_velocity_at_0_m_s.items()
            },
            "errata": self.errata.to_json(),
        }
