r"""``virtual-link-posture``: the paper's controller plus a null-space posture term.

An improvement on, not a change to, ``virtual-link``: the tip PI and the
virtual 2-link torque map are the paper's (Section IV, eq. 18, Fig. 8), and
to them is added

    tau_posture = (I - J^T J^{+T}) (-Kn (q - q0) - Dn q')

which pulls the arm's self-motion (the redundant direction the tip PI does
not see) back to the initial configuration q0, so that the redundant joint
does not drift over a long run (see the drift analysis of ``vlctrl
reproduce``). The projection uses the real arm's tip Jacobian J (eq. 6):
(J^+)^T tau_posture = 0, so the term exerts no static tip force.

Options: ``posture_stiffness`` Kn [N m/rad] (default 1) and ``posture_damping``
Dn [N m s/rad] (default 0.06, about critical, 2 sqrt(Kn I_j), for the Table III
joint inertia I_j = 0.001 kg m^2). The virtual-link map itself has a
null-space component, so the self-motion settles at a small offset from q0
(inversely proportional to Kn) instead of drifting.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from vlctrl.arm.kinematics import tip_jacobian
from vlctrl.control.baselines.common import (
    FloatArray,
    Posture,
    main_gains,
    null_space_posture_torque,
    resolved_options,
)
from vlctrl.control.pi import DiscretePI
from vlctrl.control.registry import CONTROLLERS, ControllerContext
from vlctrl.controller import VirtualLinkController
from vlctrl.references.trajectories import Trajectory
from vlctrl.sim.compiled import CompiledLaw

__all__ = ["VirtualLinkPostureController"]

NAME = "virtual-link-posture"
DEFAULTS = {"posture_stiffness": 1.0, "posture_damping": 0.06}


class VirtualLinkPostureController(VirtualLinkController):
    """The paper's virtual-link law plus a null-space posture torque.

    Args:
        lengths: Link lengths [m], ``(N,)``.
        reference: The tip reference.
        pi: The discretised PI (the paper's structure).
        posture: The null-space posture term.
        split: See `vlctrl.controller.reduce_chain`.
    """

    name: ClassVar[str] = NAME

    def __init__(
        self,
        lengths: ArrayLike,
        reference: Trajectory,
        pi: DiscretePI,
        posture: Posture,
        split: int = 1,
    ) -> None:
        super().__init__(lengths, reference, pi, split=split)
        self.posture = posture

    def torques(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        tau = super().torques(t, q, qd)
        return tau + null_space_posture_torque(tip_jacobian(self.lengths, q), q, qd, self.posture)

    def parameters(self) -> dict[str, Any]:
        return {
            **super().parameters(),
            "posture_stiffness": self.posture.stiffness,
            "posture_damping": self.posture.damping,
        }

    def compiled(self) -> CompiledLaw | None:
        return None  # the compiled kernel has no posture term


@CONTROLLERS.register(
    NAME, "the paper's virtual-link law plus a null-space posture term (stops the drift)"
)
def _factory(context: ControllerContext) -> VirtualLinkPostureController:
    options = resolved_options(context, DEFAULTS, NAME)
    gains = main_gains(context, NAME)
    return VirtualLinkPostureController(
        context.arm.lengths,
        context.reference,
        DiscretePI.from_gains(gains.kp, gains.ki, context.dt),
        Posture(
            options["posture_stiffness"],
            options["posture_damping"],
            np.asarray(context.arm.initial_angles, dtype=float),
        ),
        split=context.spec.resolved_split(context.arm.links),
    )
