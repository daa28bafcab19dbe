r"""``mink``: differential IK by the mink library (QP solver daqp), tracked by a joint servo.

What a MuJoCo user would reach for first, used the way mink's own examples
use it: a `mink.Configuration` holds the commanded joint angles q_c; every IK
period h (``ik_rate_hz``, default 1000 Hz, i.e. every 10 control steps at the
paper's 1e-4 s) a `mink.FrameTask` on the tip site is given the reference
position one period ahead, p_ref(t + h) (position cost 1, orientation cost
0), and `mink.solve_ik` (solver ``daqp``) returns the joint velocity v that
takes the commanded tip there in h. v is held for the period and integrated
into q_c every control step, and a joint servo with velocity feed-forward
tracks it on the simulated arm:

    tau = Kv (v - q') + Kq (q_c - q)

The IK runs on the commanded configuration, not the measured one (mink's
usual loop), so the tip error is the servo's tracking error. The two main
gains (`vlctrl.scenario.gains`) are Kv [N m s/rad] and Kq [N m/rad]. Options:
``ik_rate_hz`` [Hz]; ``posture_cost`` (mink.PostureTask towards the initial
configuration, resolving the redundancy; default 1e-6); ``damping`` (mink's
Levenberg-Marquardt damping, default 1e-12).

mink is an optional extra (``pip install 'vlctrl[mink]'``); without it this
controller is still listed, and asking for it says how to install it.
"""

from __future__ import annotations

from typing import Any, ClassVar

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from vlctrl.control.base import Controller, ControllerContext, FloatArray
from vlctrl.control.options import main_gains, resolved_options
from vlctrl.errors import ConfigError
from vlctrl.references.trajectories import Trajectory

__all__ = ["MinkController", "mink_available", "mink_controller", "mink_version"]

NAME = "mink"
DEFAULTS = {"ik_rate_hz": 1000.0, "posture_cost": 1e-6, "damping": 1e-12}
SOLVER = "daqp"


def mink_available() -> bool:
    """Whether mink and its daqp solver can be imported."""
    try:
        import daqp  # noqa: F401
        import mink  # noqa: F401
    except ImportError:
        return False
    return True


def mink_version() -> str | None:
    """The installed mink version, or None."""
    try:
        from importlib.metadata import version

        return version("mink")
    except Exception:
        return None


class MinkController(Controller):
    """mink's differential IK on the commanded configuration, a joint servo on the arm.

    Args:
        model: The arm's model (mink works on its own MjData of it).
        reference: The tip reference.
        dt: Control step [s].
        servo_gain: Kv [N m s/rad].
        servo_stiffness: Kq [N m/rad].
        ik_rate_hz: IK solves per second [Hz]; 1/(rate dt) must be a whole number.
        posture_cost: Weight of the posture task (0 = none).
        damping: mink's LM damping.
        posture_target: q0 [rad].
    """

    name: ClassVar[str] = NAME

    def __init__(
        self,
        model: mujoco.MjModel,
        reference: Trajectory,
        dt: float,
        *,
        servo_gain: float,
        servo_stiffness: float,
        ik_rate_hz: float,
        posture_cost: float,
        damping: float,
        posture_target: ArrayLike,
    ) -> None:
        import mink

        self._mink = mink
        self.model = model
        self.reference = reference
        self.dt = dt
        self.servo_gain = servo_gain
        self.servo_stiffness = servo_stiffness
        ratio = 1.0 / (ik_rate_hz * dt)
        self.every = round(ratio)
        if self.every < 1 or abs(ratio - self.every) > 1e-6 * ratio:
            raise ConfigError(
                f"controller {NAME}: ik_rate_hz {ik_rate_hz:g} must divide the control rate "
                f"{1.0 / dt:g} Hz into whole steps"
            )
        self.ik_rate_hz = ik_rate_hz
        self.period = self.every * dt
        self.posture_cost = posture_cost
        self.damping = damping
        self.posture_target = np.asarray(posture_target, dtype=float)
        self._configurations: list[Any] = []
        self._tasks: list[list[Any]] = []
        self._velocity = np.zeros(0)
        self._target = np.zeros(0)
        self._last_target = self._target
        self._step = 0

    def reset(self, q: FloatArray, qd: FloatArray) -> None:
        mink = self._mink
        n = np.shape(q)[-1]
        flat = np.reshape(np.asarray(q, dtype=float), (-1, n))
        self._configurations = [mink.Configuration(self.model, q=row.copy()) for row in flat]
        self._tasks = []
        for _ in flat:
            frame = mink.FrameTask(
                frame_name="tip",
                frame_type="site",
                position_cost=np.array([1.0, 1.0, 0.0]),
                orientation_cost=0.0,
            )
            tasks = [frame]
            if self.posture_cost > 0:
                posture = mink.PostureTask(self.model, cost=self.posture_cost)
                posture.set_target(self.posture_target)
                tasks.append(posture)
            self._tasks.append(tasks)
        self._target = np.array(q, dtype=float)
        self._last_target = self._target
        self._velocity = np.zeros_like(self._target)
        self._step = 0

    def _solve(self, t: float) -> None:
        mink = self._mink
        goal = np.zeros(3)
        goal[:2] = self.reference.position(t + self.period)
        flat_target = np.reshape(self._target, (-1, self._target.shape[-1]))
        rows = []
        for configuration, tasks, q_c in zip(
            self._configurations, self._tasks, flat_target, strict=True
        ):
            configuration.update(q_c)
            rotation = configuration.get_transform_frame_to_world("tip", "site").rotation()
            tasks[0].set_target(mink.SE3.from_rotation_and_translation(rotation, goal))
            rows.append(
                mink.solve_ik(
                    configuration, tasks, self.period, SOLVER, damping=self.damping, limits=[]
                )
            )
        self._velocity = np.reshape(np.stack(rows), self._target.shape)

    def torques(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        if self._step % self.every == 0:
            self._solve(t)
        self._step += 1
        tau = self.servo_gain * (self._velocity - qd) + self.servo_stiffness * (self._target - q)
        self._last_target = self._target
        self._target = self._target + self.dt * self._velocity
        return np.asarray(tau, dtype=float)

    def diagnostics(self) -> dict[str, FloatArray]:
        if not self._configurations:
            return {}
        return {"joint_velocity_solution": self._velocity, "joint_target": self._last_target}

    def parameters(self) -> dict[str, Any]:
        return {
            "servo_gain": self.servo_gain,
            "servo_stiffness": self.servo_stiffness,
            "ik_rate_hz": self.ik_rate_hz,
            "ik_period_steps": self.every,
            "posture_cost": self.posture_cost,
            "damping": self.damping,
            "solver": SOLVER,
            "mink_version": mink_version(),
        }


def mink_controller(context: ControllerContext) -> MinkController:
    """The mink differential-IK controller (registered as ``mink``)."""
    if not mink_available():
        raise ConfigError(
            "controller mink needs the optional packages mink and daqp: pip install 'vlctrl[mink]'"
        )
    options = resolved_options(context, DEFAULTS, NAME)
    gains = main_gains(context, NAME)
    if options["ik_rate_hz"] <= 0:
        raise ConfigError(f"controller {NAME}: option ik_rate_hz must be positive")
    return MinkController(
        context.model,
        context.reference,
        context.dt,
        servo_gain=gains.kp,
        servo_stiffness=gains.ki,
        ik_rate_hz=options["ik_rate_hz"],
        posture_cost=options["posture_cost"],
        damping=options["damping"],
        posture_target=context.arm.initial_angles,
    )
