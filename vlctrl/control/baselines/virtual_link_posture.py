r"""``virtual-link-posture``: the paper's controller plus a null-space posture term.

An improvement on, not a change to, ``virtual-link``: the tip PI and the
virtual 2-link torque map are the paper's (Section IV, eq. 18, Fig. 8;
`vlctrl.controller.VirtualLinkMap`), and to them is added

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

import numpy as np

from vlctrl.control.base import ControllerContext
from vlctrl.control.null_space import Posture
from vlctrl.control.options import main_gains, resolved_options
from vlctrl.control.pi import tip_pi_for
from vlctrl.control.tip_pi import TipPIController
from vlctrl.control.virtual_link import VirtualLinkMap

__all__ = ["DEFAULTS", "NAME", "virtual_link_posture"]

NAME = "virtual-link-posture"
DEFAULTS = {"posture_stiffness": 1.0, "posture_damping": 0.06}


def virtual_link_posture(context: ControllerContext) -> TipPIController:
    """The paper's law plus the posture term (registered as ``virtual-link-posture``)."""
    options = resolved_options(context, DEFAULTS, NAME)
    main_gains(context, NAME)
    return TipPIController(
        NAME,
        VirtualLinkMap(context.arm.lengths, split=context.spec.resolved_split(context.arm.links)),
        context.reference,
        tip_pi_for(context.spec, context.dt),
        posture=Posture(
            options["posture_stiffness"],
            options["posture_damping"],
            np.asarray(context.arm.initial_angles, dtype=float),
        ),
    )
