r"""The virtual-link controller of Sutar et al. (2013), Section IV, for N >= 2 links.

The controller sees the arm as two links. Distal links are folded, two at a
time from the tip inwards, into "virtual links" (Steps I-III, eqs. 7-12, and
eqs. 13-15 for three links) until two remain (Step IV): one real and one
virtual link (``split=1``, the paper's choice) or two virtual links. A PI on
the tip-velocity error gives a tip effort F (Fig. 8); the virtual 2-link arm's
Jacobian transpose (the moduli mu13-mu16 of eq. 18) turns F into the two
virtual-joint torques, and the chain rule of the virtual joint angles
distributes those to the real joints, holding each virtual link's length
constant as the paper does. For three equal links this is exactly
tau1 = mu13 Fx + mu14 Fy, tau2 = (mu13 - mu15) Fx + (mu14 - mu16) Fy and
tau3 = 0.5 tau2 (the 0.5 modulus at the zeta1 junction, eq. 15).

The reduction maths and the torque map are written in
`vlctrl.control.virtual_link` (pure functions that broadcast over leading
batch axes) and re-exported here; this module adds the registered factory,
`virtual_link`. It imports `vlctrl.control`, never the other way round.
"""

from __future__ import annotations

from vlctrl.control.base import ControllerContext
from vlctrl.control.options import check_options
from vlctrl.control.pi import tip_pi_for
from vlctrl.control.tip_pi import TipPIController
from vlctrl.control.virtual_link import (
    VirtualArm,
    VirtualLinkMap,
    fold_links,
    reduce_chain,
    virtual_angle_jacobian,
    virtual_jacobian,
    virtual_link_torques,
)

__all__ = [
    "VirtualArm",
    "VirtualLinkMap",
    "fold_links",
    "reduce_chain",
    "virtual_angle_jacobian",
    "virtual_jacobian",
    "virtual_link",
    "virtual_link_torques",
]


def virtual_link(context: ControllerContext) -> TipPIController:
    """The paper's controller, registered as ``virtual-link``: Fig. 8's PI, `VirtualLinkMap`."""
    check_options(context.spec.options, {}, "virtual-link")
    torque_map = VirtualLinkMap(
        context.arm.lengths, split=context.spec.resolved_split(context.arm.links)
    )
    return TipPIController(
        "virtual-link", torque_map, context.reference, tip_pi_for(context.spec, context.dt)
    )
