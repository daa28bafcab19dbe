r"""Pieces the baseline controllers share: the tip's acceleration terms and the joint servo.

All functions are pure and broadcast over leading batch axes: ``q`` is
``(..., N)``, a Jacobian ``(..., 2, N)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlctrl.arm.kinematics import absolute_angles
from vlctrl.references.trajectories import SinusoidTrajectory, Trajectory

__all__ = ["JointServo", "reference_acceleration", "tip_acceleration_bias"]

FloatArray = NDArray[np.float64]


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
