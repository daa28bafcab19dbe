r"""``jacobian-transpose``: the paper's PI on tip-velocity error, mapped by the real arm's J^T.

F = Kp e + Ki \int e dt exactly as in the virtual-link controller (Fig. 8,
`vlctrl.control.pi.DiscretePI`), then tau = J(q)^T F with J the real N-link tip
Jacobian (the moduli of eq. 6). This is what the virtual-link map would be if
each virtual link's length were not held constant; the two differ only in
how F is distributed over the joints. Without the posture option it runs in
the compiled loop (`vlctrl.control.kernels`, ``JACOBIAN_TRANSPOSE_MAP``).

Option ``posture_stiffness`` [N m/rad] / ``posture_damping`` [N m s/rad]:
a null-space term holding the initial configuration (0 = off, the default).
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
from vlctrl.control.kernels import JACOBIAN_TRANSPOSE_MAP
from vlctrl.control.pi import DiscretePI
from vlctrl.control.registry import CONTROLLERS, ControllerContext
from vlctrl.controller import VirtualLinkController, tip_pi_compiled_law
from vlctrl.references.trajectories import Trajectory
from vlctrl.sim.compiled import CompiledLaw

__all__ = ["JacobianTransposeController"]

NAME = "jacobian-transpose"
DEFAULTS = {"posture_stiffness": 0.0, "posture_damping": 0.0}


class JacobianTransposeController(VirtualLinkController):
    """Tip PI (the paper's) with tau = J^T F.

    Args:
        lengths: Link lengths [m], ``(N,)``.
        reference: The tip reference.
        pi: The discretised PI.
        posture: Optional null-space posture term.
    """

    name: ClassVar[str] = NAME

    def __init__(
        self,
        lengths: ArrayLike,
        reference: Trajectory,
        pi: DiscretePI,
        posture: Posture | None = None,
    ) -> None:
        super().__init__(lengths, reference, pi, split=1)
        self.posture = posture

    def torques(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        force = self.tip_force(t, q, qd)
        jacobian = tip_jacobian(self.lengths, q)
        tau = np.einsum("...ji,...j->...i", jacobian, force)
        if self.posture is not None and self.posture.active:
            tau = tau + null_space_posture_torque(jacobian, q, qd, self.posture)
        return tau

    def diagnostics(self) -> dict[str, FloatArray]:
        if self._last is None:
            return {}
        return {"force": self._last.force, "integral": self._last.integral}

    def parameters(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kp": self.pi.kp,
            "ki": self.pi.ki,
            "torque_map": "J^T",
            "pi_discretisation": "tustin",
        }
        if self.posture is not None:
            out["posture_stiffness"] = self.posture.stiffness
            out["posture_damping"] = self.posture.damping
        return out

    def compiled(self) -> CompiledLaw | None:
        if self._integral.shape != (2,) or (self.posture is not None and self.posture.active):
            return None
        return tip_pi_compiled_law(JACOBIAN_TRANSPOSE_MAP, self.lengths, self.pi, self._integral)


@CONTROLLERS.register(NAME, "the paper's tip PI mapped by the real arm's Jacobian transpose")
def _factory(context: ControllerContext) -> JacobianTransposeController:
    options = resolved_options(context, DEFAULTS, NAME)
    gains = main_gains(context, NAME)
    posture = Posture(
        options["posture_stiffness"],
        options["posture_damping"],
        np.asarray(context.arm.initial_angles, dtype=float),
    )
    return JacobianTransposeController(
        context.arm.lengths,
        context.reference,
        DiscretePI.from_gains(gains.kp, gains.ki, context.dt),
        posture=posture if posture.active else None,
    )
