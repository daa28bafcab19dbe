r"""``operational-space``: Khatib's task-space inverse dynamics, with the model from MuJoCo.

    a*    = a_ref + Kd (v_ref - v) + Kx (p_ref - p) - J' q'
    F     = Lambda a*,               Lambda = (J M^-1 J^T)^-1
    tau   = J^T F + c(q, q') - tau_passive(q') + N^T (-Kn (q - q0) - Dn q')
    N^T   = I - J^T Lambda J M^-1    (dynamically consistent null space)

M is MuJoCo's joint-space inertia (armature included), M^-1 applied with
``mj_solveM``; c = ``qfrc_bias`` (Coriolis, centrifugal and gravity) and
tau_passive = ``qfrc_passive`` (the joint resistance of Table III), all
computed on a private MjData of the run's own model, so the controller has
the exact model. J is the tip site's Jacobian from ``mj_jacSite`` and J' q'
is written out (`common.tip_acceleration_bias`). Kd = 2 zeta sqrt(Kx).

Main gains (`vlctrl.scenario.gains`): Kx [1/s^2] and zeta [-]. Options:
``null_damping`` Dn [N m s/rad] (default 0.001, the joint resistance again,
so self-motion is damped), ``posture_stiffness`` Kn [N m/rad] (default 0),
``model_scale`` (default 1: multiplies M and c, for model-error studies).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from vlctrl.control.base import Controller, ControllerContext, FloatArray
from vlctrl.control.baselines.common import reference_acceleration, tip_acceleration_bias
from vlctrl.control.options import main_gains, resolved_options
from vlctrl.errors import ConfigError, ModelError
from vlctrl.references.trajectories import Trajectory

__all__ = ["OperationalSpaceController", "model_terms", "operational_space"]

NAME = "operational-space"
DEFAULTS = {
    "null_damping": 0.001,
    "posture_stiffness": 0.0,
    "model_scale": 1.0,
}


def model_terms(
    model: mujoco.MjModel, data: mujoco.MjData, site: int, q: FloatArray, qd: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Tip J [m/rad] ``(2, N)``, J M^-1 ``(2, N)``, bias minus passive force [N m] and tip [m].

    Runs ``mj_forward`` on ``data`` at (q, qd); ``data`` is the controller's own.
    """
    data.qpos[:] = q
    data.qvel[:] = qd
    mujoco.mj_forward(model, data)
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, None, site)
    jacobian = np.ascontiguousarray(jacp[:2])
    jm = np.zeros((2, model.nv))
    mujoco.mj_solveM(model, data, jm, jacobian)
    bias = data.qfrc_bias - data.qfrc_passive
    return jacobian, jm, bias.copy(), data.site_xpos[site, :2].copy()


class OperationalSpaceController(Controller):
    """Task-space PD plus feed-forward through MuJoCo's inertia and bias forces.

    Args:
        model: The arm's compiled model (the controller keeps its own MjData on it).
        lengths: Link lengths [m] (for J' q').
        reference: The tip reference.
        stiffness: Kx [1/s^2].
        damping_ratio: zeta [-].
        null_damping: Dn [N m s/rad].
        posture_stiffness: Kn [N m/rad].
        posture_target: q0 [rad].
        model_scale: Factor on M and the bias forces (1: exact).
    """

    name: ClassVar[str] = NAME

    def __init__(
        self,
        model: mujoco.MjModel,
        lengths: ArrayLike,
        reference: Trajectory,
        *,
        stiffness: float,
        damping_ratio: float,
        null_damping: float,
        posture_stiffness: float,
        posture_target: ArrayLike,
        model_scale: float = 1.0,
    ) -> None:
        self.model = model
        self.lengths = np.asarray(lengths, dtype=float)
        self.reference = reference
        self.stiffness = stiffness
        self.damping_ratio = damping_ratio
        self.damping = 2.0 * damping_ratio * math.sqrt(stiffness)
        self.null_damping = null_damping
        self.posture_stiffness = posture_stiffness
        self.posture_target = np.asarray(posture_target, dtype=float)
        self.model_scale = model_scale
        self.site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")
        if self.site < 0:
            raise ModelError("operational-space needs a site named 'tip' in the model")
        self._data: list[mujoco.MjData] = []
        self._last: dict[str, FloatArray] = {}

    def reset(self, q: FloatArray, qd: FloatArray) -> None:
        arms = int(np.prod(np.shape(q)[:-1], dtype=int))
        self._data = [mujoco.MjData(self.model) for _ in range(arms)]
        self._last = {}

    def _terms(self, q: FloatArray, qd: FloatArray) -> tuple[FloatArray, ...]:
        batch = np.shape(q)[:-1]
        n = np.shape(q)[-1]
        flat_q = np.reshape(q, (-1, n))
        flat_qd = np.reshape(qd, (-1, n))
        if len(self._data) != flat_q.shape[0]:
            self.reset(q, qd)
        parts = [
            model_terms(self.model, data, self.site, flat_q[i], flat_qd[i])
            for i, data in enumerate(self._data)
        ]
        return tuple(
            np.reshape(np.stack([p[k] for p in parts]), (*batch, *parts[0][k].shape))
            for k in range(4)
        )

    def torques(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        jacobian, jm, bias, tip = self._terms(q, qd)
        velocity = np.einsum("...in,...n->...i", jacobian, qd)
        command = (
            reference_acceleration(self.reference, t)
            + self.damping * (self.reference.velocity(t) - velocity)
            + self.stiffness * (self.reference.position(t) - tip)
            - tip_acceleration_bias(self.lengths, q, qd)
        )
        # Lambda = (J M^-1 J^T)^-1; M and c scaled together by model_scale.
        inverse_inertia = np.einsum("...in,...jn->...ij", jm, jacobian) / self.model_scale
        task_inertia = np.linalg.inv(inverse_inertia)
        force = np.einsum("...ij,...j->...i", task_inertia, command)
        tau = np.einsum("...in,...i->...n", jacobian, force) + self.model_scale * bias
        wanted = -self.null_damping * qd - self.posture_stiffness * (q - self.posture_target)
        # N^T w = w - J^T Lambda (J M^-1) w
        tip_part = np.einsum("...ij,...jn,...n->...i", task_inertia, jm / self.model_scale, wanted)
        tau = tau + wanted - np.einsum("...in,...i->...n", jacobian, tip_part)
        self._last = {"task_force": force, "task_acceleration": command}
        return tau

    def diagnostics(self) -> dict[str, FloatArray]:
        return dict(self._last)

    def parameters(self) -> dict[str, Any]:
        return {
            "stiffness": self.stiffness,
            "damping_ratio": self.damping_ratio,
            "task_damping": self.damping,
            "null_damping": self.null_damping,
            "posture_stiffness": self.posture_stiffness,
            "model_scale": self.model_scale,
            "model": "MuJoCo mass matrix (mj_solveM), qfrc_bias, qfrc_passive",
        }


def operational_space(context: ControllerContext) -> OperationalSpaceController:
    """Khatib's operational-space controller (registered as ``operational-space``)."""
    options = resolved_options(context, DEFAULTS, NAME)
    gains = main_gains(context, NAME)
    if options["model_scale"] <= 0:
        raise ConfigError(f"controller {NAME}: option model_scale must be positive")
    return OperationalSpaceController(
        context.model,
        context.arm.lengths,
        context.reference,
        stiffness=gains.kp,
        damping_ratio=gains.ki,
        null_damping=options["null_damping"],
        posture_stiffness=options["posture_stiffness"],
        posture_target=context.arm.initial_angles,
        model_scale=options["model_scale"],
    )
