"""What the closed loop needs of a controller, and what a controller factory is given.

`Controller` is the one interface every controller implements (the paper's,
the baselines, and a user's own): `reset`, then `torques` each control step.
`ControllerContext` is what a registered factory receives to build one.
`Controller.compiled` may give the controller's law as a `vlctrl.control.law.Law`,
which the compiled loops (`vlctrl.sim.step`) run without returning to Python.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from vlctrl.control.law import Law

if TYPE_CHECKING:
    import mujoco

    from vlctrl.references.trajectories import Trajectory
    from vlctrl.scenario.specs import ArmParams, ControllerSpec

__all__ = ["CompiledLaw", "Controller", "ControllerContext", "FloatArray"]

CompiledLaw = Law  # the name a controller's `compiled` returns

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ControllerContext:
    """What a controller factory may use to build its controller.

    Attributes:
        spec: The controller's name, gains, reduction and options.
        arm: The arm it controls (lengths, masses, ...).
        reference: The tip reference trajectory.
        dt: Control step [s].
        model: The compiled MuJoCo model, for model-based controllers.
    """

    spec: ControllerSpec
    arm: ArmParams
    reference: Trajectory
    dt: float
    model: mujoco.MjModel


class Controller(abc.ABC):
    """What the closed loop needs of a controller: reset, then torques each step.

    ``q`` and ``qd`` are ``(N,)`` for one arm or ``(B, N)`` for a batch of B
    identical arms; ``torques`` returns an array of the same shape. A
    controller holds its own state (integrators) and knows nothing of logging:
    recorders read `diagnostics` if they want its internals.
    """

    name: ClassVar[str] = "controller"

    @abc.abstractmethod
    def reset(self, q: FloatArray, qd: FloatArray) -> None:
        """Clear internal state before a run starting at joint state (q, qd)."""

    @abc.abstractmethod
    def torques(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Joint torques [N*m] to apply over the step starting at time ``t`` [s]."""

    def diagnostics(self) -> dict[str, FloatArray]:
        """Internals of the last `torques` call, for recorders (may be empty)."""
        return {}

    @property
    def continuous_states(self) -> int:
        """How many states of its own the controller has in continuous time (0: none).

        Such states (the continuous PI's integral) are integrated by MuJoCo with
        the arm, as actuator activations, and the law is evaluated at every
        evaluation of the dynamics (`derivatives`), not once per control step.
        """
        return 0

    def derivatives(
        self, t: float, q: FloatArray, qd: FloatArray, z: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Torques [N*m] and dz/dt at time ``t`` [s] and state (q, qd, z); pure.

        Only for a controller with `continuous_states` > 0.
        """
        raise NotImplementedError(f"{self.name} has no continuous-time states")

    def set_continuous_state(self, z: FloatArray) -> None:
        """Take the continuous states z (as MuJoCo integrated them) before `torques` is asked."""
        raise NotImplementedError(f"{self.name} has no continuous-time states")

    def compiled(self) -> Law | None:
        """The same law for the compiled loop (`vlctrl.sim.step`), or None if it has none.

        Called after `reset`; the returned state continues from the controller's.
        """
        return None

    def parameters(self) -> dict[str, Any]:
        """The controller's settings as plain values, for results files."""
        return {}
