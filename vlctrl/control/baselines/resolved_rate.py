r"""``resolved-rate``: joint-velocity reference from the Jacobian pseudoinverse, and a joint servo.

The textbook kinematic controller (Whitney's resolved-motion rate control
with closed-loop position feedback):

    q'_r = J^+ (v_ref + Kx (p_ref - p)) + (I - J^+ J) Kn (q0 - q)
    tau  = Kv (q'_r - q') + Kq (q_r - q),   q_r = integral of q'_r

with J the real arm's tip Jacobian (eq. 6), J^+ = J^T (J J^T)^-1, p the
measured tip and q_r the integrated joint target (`JointServo`). The two
main gains are Kx [1/s] and Kv [N m s/rad] (`vlctrl.scenario.gains`); options:
``servo_corner`` Kq/Kv [rad/s], ``posture_gain`` Kn [1/s] (0 = no null-space
posture term, the default) and, for ``damped-least-squares``, ``damping``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from vlctrl.arm.kinematics import tip_jacobian, tip_position
from vlctrl.control.base import Controller, ControllerContext, FloatArray
from vlctrl.control.baselines.common import JointServo
from vlctrl.control.null_space import damped_inverse
from vlctrl.control.options import main_gains, resolved_options
from vlctrl.references.trajectories import Trajectory

__all__ = ["ResolvedRateController", "make_resolved_rate", "resolved_rate"]

NAME = "resolved-rate"
DEFAULTS = {"servo_corner": 100.0, "posture_gain": 0.0}


class ResolvedRateController(Controller):
    """Inverse-Jacobian joint-velocity reference tracked by a joint PI (PD on the target).

    Args:
        lengths: Link lengths [m], ``(N,)``.
        reference: The tip reference.
        dt: Control step [s].
        position_gain: Kx [1/s].
        servo_gain: Kv [N m s/rad].
        servo_corner: Kq/Kv [rad/s].
        damping: lambda [m] of the damped inverse (0: the pseudoinverse).
        posture_gain: Kn [1/s] of the null-space pull towards ``posture_target``.
        posture_target: q0 [rad], ``(N,)``.
    """

    name: ClassVar[str] = NAME

    def __init__(
        self,
        lengths: ArrayLike,
        reference: Trajectory,
        dt: float,
        *,
        position_gain: float,
        servo_gain: float,
        servo_corner: float,
        damping: float = 0.0,
        posture_gain: float = 0.0,
        posture_target: ArrayLike | None = None,
    ) -> None:
        self.lengths = np.asarray(lengths, dtype=float)
        self.reference = reference
        self.position_gain = position_gain
        self.damping = damping
        self.posture_gain = posture_gain
        self.posture_target = (
            np.zeros_like(self.lengths)
            if posture_target is None
            else np.asarray(posture_target, dtype=float)
        )
        self.servo = JointServo(servo_gain, servo_gain * servo_corner, dt)
        self.servo_corner = servo_corner
        self._last: dict[str, FloatArray] = {}

    def reset(self, q: FloatArray, qd: FloatArray) -> None:
        self.servo.reset(q)
        self._last = {}

    def velocity_reference(self, t: float, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """q'_r [rad/s], ``(..., N)``, and the tip position error [m], ``(..., 2)``."""
        jacobian = tip_jacobian(self.lengths, q)
        inverse = damped_inverse(jacobian, self.damping)
        tip_error = self.reference.position(t) - tip_position(self.lengths, q)
        task = self.reference.velocity(t) + self.position_gain * tip_error
        rates = (inverse @ task[..., None])[..., 0]
        if self.posture_gain:
            pull = self.posture_gain * (self.posture_target - q)
            rates = rates + pull - (inverse @ (jacobian @ pull[..., None]))[..., 0]
        return rates, tip_error

    def torques(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        rates, tip_error = self.velocity_reference(t, q)
        self._last = {
            "joint_velocity_reference": rates,
            "joint_target": self.servo.target,
            "tip_error": tip_error,
        }
        return self.servo.torques(rates, q, qd)

    def diagnostics(self) -> dict[str, FloatArray]:
        return dict(self._last)

    def parameters(self) -> dict[str, Any]:
        return {
            "position_gain": self.position_gain,
            "servo_gain": self.servo.velocity_gain,
            "servo_stiffness": self.servo.stiffness,
            "servo_corner": self.servo_corner,
            "damping": self.damping,
            "posture_gain": self.posture_gain,
            "inverse": "damped least squares" if self.damping else "pseudoinverse",
        }


def make_resolved_rate(
    context: ControllerContext,
    defaults: dict[str, float],
    cls: type[ResolvedRateController] = ResolvedRateController,
) -> ResolvedRateController:
    """Build ``cls`` (pseudoinverse or damped) from ``context``."""
    options = resolved_options(context, defaults, cls.name)
    gains = main_gains(context, cls.name)
    return cls(
        context.arm.lengths,
        context.reference,
        context.dt,
        position_gain=gains.kp,
        servo_gain=gains.ki,
        servo_corner=options["servo_corner"],
        damping=options.get("damping", 0.0),
        posture_gain=options["posture_gain"],
        posture_target=context.arm.initial_angles,
    )


def resolved_rate(context: ControllerContext) -> ResolvedRateController:
    """The resolved-rate controller (registered as ``resolved-rate``)."""
    return make_resolved_rate(context, DEFAULTS)
