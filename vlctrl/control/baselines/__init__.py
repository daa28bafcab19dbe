"""The baseline controllers vlctrl compares the paper's with, one module each.

Each module defines its controller and a factory that builds it from a
`vlctrl.control.base.ControllerContext`; `vlctrl.control.registry` names the
factories (and imports a module only when its controller is made):

- `jacobian_transpose`: ``jacobian-transpose``, the paper's tip PI mapped by J^T;
- `virtual_link_posture`: ``virtual-link-posture``, the paper's law plus a
  null-space posture term;
- `resolved_rate`: ``resolved-rate``, pseudoinverse joint-velocity reference, joint servo;
- `damped_least_squares`: ``damped-least-squares``, the same with a damped inverse;
- `operational_space`: ``operational-space``, task-space inverse dynamics from MuJoCo's model;
- `mink_ik`: ``mink``, the mink differential-IK library, joint servo (optional extra).

`common` holds what they share. Their two main gains are named in `vlctrl.scenario.gains`.
"""

__all__ = [
    "common",
    "damped_least_squares",
    "jacobian_transpose",
    "mink_ik",
    "operational_space",
    "resolved_rate",
    "virtual_link_posture",
]
