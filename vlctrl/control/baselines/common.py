r"""Pieces the baseline controllers share: inverses, null-space terms, the joint servo, options.

All functions are pure and broadcast over leading batch axes: ``q`` is
``(..., N)``, a Jacobian ``(..., 2, N)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlctrl.arm.kinematics import absolute_angles
from vlctrl.control.registry import ControllerContext, check_options
from vlctrl.errors import ConfigError
from vlctrl.references.trajectories import SinusoidTrajectory, Trajectory
from vlctrl.scenario.gains import gain_space
from vlctrl.scenario.specs import Gains, is_finite_number

__all__ = [
    "JointServo",
    "Posture",
    "damped_inverse",
    "main_gains",
    "null_space_posture_torque",
    "number_option",
    "reference_acceleration",
    "resolved_options",
    "tip_acceleration_bias",
]

FloatArray = NDArray[np.float64]


def damped_inverse(jacobian: ArrayLike, damping: float = 0.0) -> FloatArray:
    r"""J^T (J J^T + lambda^2 I)^-1 [rad/m], ``(..., N, 2)``; the pseudoinverse J^+ for lambda = 0.

    Args:
        jacobian: Tip Jacobian J [m/rad], ``(..., 2, N)``.
        damping: lambda [m].
    """
    jac = np.asarray(jacobian, dtype=float)
    transpose = jac.swapaxes(-1, -2)
    gram = jac @ transpose
    if damping:
        gram = gram + damping**2 * np.eye(2)
    return transpose @ np.linalg.inv(gram)


def tip_acceleration_bias(lengths: ArrayLike, q: ArrayLike, qd: ArrayLike) -> FloatArray:
    r"""dJ/dt q' [m/s^2], ``(..., 2)``: the tip acceleration at zero joint acceleration.

    With phi_i the absolute link angles (eq. 2), the tip is sum L_i (cos phi_i, sin phi_i),
    so d^2 tip/dt^2 = J q'' - sum L_i phi_i'^2 (cos phi_i, sin phi_i).
    """
    lengths_ = np.asarray(lengths, dtype=float)
    phi = absolute_angles(q)
    rate = np.cumsum(np.asarray(qd, dtype=float), axis=-1)
    weight = lengths_ * rate**2
    return -np.stack(
        [np.sum(weight * np.cos(phi), axis=-1), np.sum(weight * np.sin(phi), axis=-1)], axis=-1
    )


def reference_acceleration(reference: Trajectory, t: float) -> FloatArray:
    """Reference tip acceleration [m/s^2], ``(2,)``.

    Exact for the sinusoid trajectories (circle, eight, knot); a central
    difference of the velocity (step 1e-5 s) for the others.
    """
    if isinstance(reference, SinusoidTrajectory):
        out = np.zeros(2)
        for axis, terms in enumerate(reference.terms):
            for term in terms:
                out[axis] -= term.amplitude * term.omega**2 * math.sin(term.omega * t + term.phase)
        return out
    h = 1e-5
    later = np.asarray(reference.velocity(t + h), dtype=float)
    earlier = np.asarray(reference.velocity(max(t - h, 0.0)), dtype=float)
    return (later - earlier) / (t + h - max(t - h, 0.0))


@dataclass(frozen=True)
class Posture:
    """A joint-space posture term: stiffness towards ``target`` and damping, in the null space.

    Attributes:
        stiffness: [N m/rad] (for torque-level controllers) or [1/s] (velocity level).
        damping: [N m s/rad]; torque level only.
        target: Joint angles held [rad], ``(N,)``: the initial configuration.
    """

    stiffness: float
    damping: float
    target: FloatArray

    @property
    def active(self) -> bool:
        """Whether the term does anything."""
        return self.stiffness != 0.0 or self.damping != 0.0


def null_space_posture_torque(
    jacobian: FloatArray, q: FloatArray, qd: FloatArray, posture: Posture
) -> FloatArray:
    r"""(I - J^T J^{+T}) (-k (q - q0) - d q') [N m], ``(..., N)``.

    The projection removes the part of the posture torque that a static tip
    force would balance, (J^+)^T tau = 0, so the term acts on the arm's
    self-motion (the redundant direction) and not, statically, on the tip.
    """
    wanted = -posture.stiffness * (q - posture.target) - posture.damping * qd
    pinv = damped_inverse(jacobian)  # (..., N, 2)
    tip_part = (wanted[..., None, :] @ pinv)[..., 0, :]  # (J^+)^T tau, (..., 2)
    return wanted - (tip_part[..., None, :] @ jacobian)[..., 0, :]


class JointServo:
    r"""A joint-level PI on joint-velocity error, i.e. a PD on the integrated joint target.

    tau = Kv (q'_r - q') + Kq (q_r - q), with q_r[k+1] = q_r[k] + dt q'_r[k]
    starting from the measured q at reset: velocity feed-forward plus a
    stiffness on the integrated target.

    Args:
        velocity_gain: Kv [N m s/rad].
        stiffness: Kq [N m/rad].
        dt: Control step [s].
    """

    def __init__(self, velocity_gain: float, stiffness: float, dt: float) -> None:
        self.velocity_gain = velocity_gain
        self.stiffness = stiffness
        self.dt = dt
        self.target = np.zeros(0)

    def reset(self, q: FloatArray) -> None:
        """Start the target at the measured joint angles."""
        self.target = np.array(q, dtype=float)

    def torques(self, velocity_reference: FloatArray, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Servo torques [N m] for this step, then advance the target by dt q'_r."""
        tau = self.velocity_gain * (velocity_reference - qd) + self.stiffness * (self.target - q)
        self.target = self.target + self.dt * velocity_reference
        return np.asarray(tau, dtype=float)


def number_option(
    options: Mapping[str, Any], key: str, name: str, *, minimum: float = 0.0
) -> float:
    """A finite number option >= ``minimum``; ConfigError naming it otherwise."""
    value = options[key]
    if not is_finite_number(value):
        raise ConfigError(f"controller {name}: option {key} must be a finite number, got {value!r}")
    if value < minimum:
        raise ConfigError(f"controller {name}: option {key} must be >= {minimum:g}, got {value!r}")
    return float(value)


def resolved_options(
    context: ControllerContext, defaults: Mapping[str, Any], name: str
) -> dict[str, float]:
    """The controller's options with defaults filled in, each checked to be a number >= 0."""
    options = check_options(context.spec.options, defaults, name)
    return {key: number_option(options, key, name) for key in options}


def main_gains(context: ControllerContext, name: str) -> Gains:
    """The controller's two main gains (``Gains.kp``, ``Gains.ki``), checked for its gain space.

    A controller without the paper's tip PI has no Table III gains; a scenario
    built without `vlctrl.scenario.gains.named_gains` (which refuses them) is refused here.
    """
    gains = context.spec.gains
    space = gain_space(name)
    if gains.name == "paper" and not space.paper_applies:
        raise ConfigError(
            f"controller {name} has no 'paper' gains (Table III gives only the tip PI's); "
            "use the tuned set or give kp and ki"
        )
    for value, label in ((gains.kp, space.first), (gains.ki, space.second)):
        if not math.isfinite(value) or value < 0:
            raise ConfigError(f"controller {name}: {label} must be finite and >= 0, got {value}")
    return gains
