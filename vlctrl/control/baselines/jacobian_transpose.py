r"""``jacobian-transpose``: the paper's PI on tip-velocity error, mapped by the real arm's J^T.

F = Kp e + Ki \int e dt exactly as in the virtual-link controller (Fig. 8,
`vlctrl.control.pi`), then tau = J(q)^T F with J the real N-link tip
Jacobian (the moduli of eq. 6): a `vlctrl.control.tip_pi.TipPIController`
with the `JacobianTransposeMap`. This is what the virtual-link map would be if
each virtual link's length were not held constant; the two differ only in
how F is distributed over the joints.

Options ``posture_stiffness`` [N m/rad] / ``posture_damping`` [N m s/rad]:
a null-space term holding the initial configuration (0 = off, the default).
"""

from __future__ import annotations

import numpy as np

from vlctrl.control.base import ControllerContext
from vlctrl.control.null_space import Posture
from vlctrl.control.options import main_gains, resolved_options
from vlctrl.control.pi import tip_pi_for
from vlctrl.control.tip_pi import JacobianTransposeMap, TipPIController

__all__ = ["DEFAULTS", "NAME", "jacobian_transpose"]

NAME = "jacobian-transpose"
DEFAULTS = {"posture_stiffness": 0.0, "posture_damping": 0.0}


def jacobian_transpose(context: ControllerContext) -> TipPIController:
    """The tip PI with tau = J^T F (registered as ``jacobian-transpose``)."""
    options = resolved_options(context, DEFAULTS, NAME)
    main_gains(context, NAME)
    posture = Posture(
        options["posture_stiffness"],
        options["posture_damping"],
        np.asarray(context.arm.initial_angles, dtype=float),
    )
    return TipPIController(
        NAME,
        JacobianTransposeMap(context.arm.lengths),
        context.reference,
        tip_pi_for(context.spec, context.dt),
        posture=posture,
    )
