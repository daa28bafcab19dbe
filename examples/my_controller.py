"""A controller written outside vlctrl: a tip PD mapped to the joints by the Jacobian transpose.

    F = Kp (p_ref - p_tip) + Kd (v_ref - v_tip)        tip force [N]
    tau = J(q)^T F                                      joint torques [N m]

Nothing here is registered or installed: vlctrl finds it by its path, with
this folder on PYTHONPATH::

    PYTHONPATH=examples vlctrl run --controller my_controller:MyController --gains tuned
    PYTHONPATH=examples vlctrl bench --quick --controller my_controller:MyController --out b
    PYTHONPATH=examples vlctrl tune my_controller:MyController

or from Python, ``vlctrl.run(scenario, controller=MyController)``
(examples/custom_controller.py).

What vlctrl reads off the class:

- ``MyController(context)`` builds it for a run (`vlctrl.ControllerContext`:
  the scenario's controller spec with its two gains, the arm, the reference,
  the control step);
- ``gain_space`` names its two gains for ``vlctrl tune`` and the tables, and
  ``tuned_gains`` is its ``tuned`` set (what ``vlctrl tune`` found);
- ``stack`` (optional) lets a batch ask one object for every arm's torques at
  once, which is what makes sweeps of a Python controller fast.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

import vlctrl
from vlctrl.references.trajectories import StackedReferences
from vlctrl.scenario.gains import GainSpace

FloatArray = NDArray[np.float64]


def tip_and_jacobian(lengths: FloatArray, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Tip position [m] ``(..., 2)`` and tip Jacobian [m/rad] ``(..., 2, N)`` (eqs. 2 and 6)."""
    phi = np.cumsum(q, axis=-1)  # absolute link angles
    x = lengths * np.cos(phi)
    y = lengths * np.sin(phi)
    # column i: joint i to the tip, turned by 90 degrees
    reverse = (slice(None),) * (q.ndim - 1) + (slice(None, None, -1),)
    to_tip_x = np.cumsum(x[reverse], axis=-1)[reverse]
    to_tip_y = np.cumsum(y[reverse], axis=-1)[reverse]
    tip = np.stack([to_tip_x[..., 0], to_tip_y[..., 0]], axis=-1)
    return tip, np.stack([-to_tip_y, to_tip_x], axis=-2)


class MyController(vlctrl.Controller):
    """Tip PD through J^T. Gains: ``kp`` = Kp [N/m], ``ki`` = Kd [N s/m] (the second gain)."""

    name = "my-tip-pd"
    gain_space: ClassVar[GainSpace] = GainSpace(
        first="Kp",
        first_unit="N/m",
        second="Kd",
        second_unit="N s/m",
        first_grid=(1e3, 1e4, 1e5),
        second_grid=(3.0, 10.0, 30.0),
        second_per_first=False,
        ratio_unit="",
        paper_applies=False,  # Table III's gains are the tip PI's, not these
        parameter_names=("stiffness", "damping"),
    )
    # what `vlctrl tune my_controller:MyController` chose
    tuned_gains: ClassVar[vlctrl.Gains] = vlctrl.Gains(kp=1e5, ki=30.0, name="tuned")

    def __init__(self, context: vlctrl.ControllerContext) -> None:
        self.lengths = np.asarray(context.arm.lengths, dtype=float)
        self.reference = context.reference
        self.stiffness = context.spec.gains.kp
        self.damping = context.spec.gains.ki

    def reset(self, q: FloatArray, qd: FloatArray) -> None:
        pass  # no state of its own

    def torques(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        tip, jacobian = tip_and_jacobian(self.lengths, q)
        tip_velocity = jacobian @ qd
        force = self.stiffness * (self.reference.position(t) - tip) + self.damping * (
            self.reference.velocity(t) - tip_velocity
        )
        return force @ jacobian  # J^T F

    def parameters(self) -> dict[str, Any]:
        return {"stiffness": self.stiffness, "damping": self.damping}

    @classmethod
    def stack(cls, controllers: Sequence[MyController]) -> StackedController:
        """One controller for a batch of arms: row b of its torques is ``controllers[b]``'s."""
        return StackedController(controllers)


class StackedController(vlctrl.Controller):
    """Many `MyController` s as one over a leading batch axis: ``q`` is ``(B, N)``."""

    name = "my-tip-pd"

    def __init__(self, controllers: Sequence[MyController]) -> None:
        self.lengths = np.stack([c.lengths for c in controllers])
        self.references = StackedReferences([c.reference for c in controllers])
        self.stiffness = np.array([c.stiffness for c in controllers])[:, None]
        self.damping = np.array([c.damping for c in controllers])[:, None]

    def reset(self, q: FloatArray, qd: FloatArray) -> None:
        pass

    def torques(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        tip, jacobian = tip_and_jacobian(self.lengths, q)
        tip_velocity = np.einsum("bij,bj->bi", jacobian, qd)
        position, velocity = self.references.position(t), self.references.velocity(t)
        force = self.stiffness * (position - tip) + self.damping * (velocity - tip_velocity)
        return np.einsum("bij,bi->bj", jacobian, force)
