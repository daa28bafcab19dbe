r"""The tip-velocity PI controller of Fig. 8, with the torque map as a strategy object.

Every controller built on the paper's PI on tip-velocity error is one
`TipPIController`:

    e = v_ref(t) - v_tip(q, q')                    (Fig. 8, the "error")
    F = Kp e + Ki \int e dt                        (the PI, `vlctrl.control.pi`)
    tau = M(q) F  [+ a null-space posture term]    (the torque map)

What varies between them is the map M(q) from the tip effort F [N] to joint
torques [N m], a `TorqueMap`: the paper's virtual 2-link arm
(`vlctrl.controller.VirtualLinkMap`, eq. 18) or the real arm's Jacobian
transpose (`JacobianTransposeMap`, eq. 6). A map owns every form of its
maths: the readable numpy form (`TorqueMap.torques`), its linearisation
(`TorqueMap.matrix`, d tau / dF, which the reproduction's loop analysis uses)
and its compiled law (`TorqueMap.kernel`, the ``cfunc`` the compiled loops
call, built on `vlctrl.control.kernels.tip_pi_step`). Single runs, batches,
diagnostics and the analysis all go through the same map object.
"""

from __future__ import annotations

import abc
import importlib
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from vlctrl.arm.kinematics import tip_jacobian, tip_velocity
from vlctrl.control.base import Controller, FloatArray
from vlctrl.control.law import Law, kernel_address
from vlctrl.control.null_space import Posture, null_space_posture_torque
from vlctrl.control.pi import PI
from vlctrl.references.trajectories import Trajectory

__all__ = [
    "PARAMS_HEADER",
    "STATE_HEADER",
    "JacobianTransposeMap",
    "TipPIController",
    "TorqueMap",
    "tip_pi_compiled_law",
]

# The layouts of the tip-PI law's arrays (`vlctrl.control.kernels` has them); only this
# module and the kernels read them.
PARAMS_HEADER = 6  # map constants' count, d, g, step, Kn, Dn; then lengths, posture, map's
STATE_HEADER = 4  # integral (2), last error (2); then the joint positions
_BASE_DIAGNOSTICS = (("force", 2), ("integral", 2))


class TorqueMap(abc.ABC):
    """How a tip-PI controller turns the tip effort F [N] into joint torques [N m].

    A map's compiled law is `kernel`: its tip-PI law (a ``cfunc``, see
    `vlctrl.control.kernels`), or ``"module:attribute"`` naming one, imported
    when a run asks for it (numba is loaded only then); None: the map has none,
    and its controllers run in Python. `kernel_params` are the constants the
    map's kernel reads.

    Args:
        lengths: Link lengths [m], ``(N,)``.
    """

    name: ClassVar[str]
    kernel: ClassVar[object] = None
    diagnostic_sizes: ClassVar[tuple[tuple[str, int], ...]] = ()

    def __init__(self, lengths: ArrayLike) -> None:
        self.lengths = np.asarray(lengths, dtype=float)

    @property
    def split(self) -> int:
        """Real links in the first of the two virtual links (1 where it does not apply)."""
        return 1

    def kernel_params(self) -> FloatArray:
        """The constants the map's kernel reads (its ``map_params``), float64."""
        return np.zeros(0)

    def compiled_law(self) -> Any:
        """The map's tip-PI law as a cfunc (`kernel`, imported if named), or None."""
        kernel = type(self).kernel
        if isinstance(kernel, str):
            module, _, attribute = kernel.partition(":")
            kernel = getattr(importlib.import_module(module), attribute)
        return kernel

    @abc.abstractmethod
    def torques(self, q: ArrayLike, force: ArrayLike) -> FloatArray:
        """tau = M(q) F [N m], ``(..., N)``, for F [N] ``(..., 2)`` at joint angles q."""

    def matrix(self, q: ArrayLike) -> FloatArray:
        """M(q) = d tau / dF [m], ``(..., N, 2)``: the map's linearisation in F at q.

        The map is linear in F, so its columns are the torques for unit efforts.
        """
        q_ = np.asarray(q, dtype=float)
        unit = np.broadcast_to(np.eye(2), (*q_.shape[:-1], 2, 2))
        return np.stack([self.torques(q_, unit[..., i, :]) for i in range(2)], axis=-1)

    def diagnostics(self, q: ArrayLike) -> dict[str, FloatArray]:
        """What the map can tell a recorder about its state at q (e.g. the virtual arm)."""
        return {}

    def parameters(self) -> dict[str, Any]:
        """The map's settings as plain values, for results files."""
        return {"torque_map": self.name}


class JacobianTransposeMap(TorqueMap):
    r"""tau = J(q)^T F with J the real N-link tip Jacobian (the moduli of eq. 6).

    What the virtual-link map would be if each virtual link's length were not
    held constant (the paper drops d L_v / d theta_3, eq. 17).
    """

    name: ClassVar[str] = "J^T"
    kernel: ClassVar[object] = "vlctrl.control.kernels:jacobian_transpose_law"

    def torques(self, q: ArrayLike, force: ArrayLike) -> FloatArray:
        jacobian = tip_jacobian(self.lengths, q)
        return np.einsum("...ji,...j->...i", jacobian, np.asarray(force, dtype=float))


class _LastStep(NamedTuple):  # a NamedTuple: made every step, and cheaper than a dataclass
    q: FloatArray
    force: FloatArray
    integral: FloatArray


class TipPIController(Controller):
    r"""PI on the tip-velocity error (Fig. 8), mapped to joint torques by a `TorqueMap`.

    Args:
        name: The registered name (``virtual-link``, ``jacobian-transpose``, ...).
        torque_map: F -> tau.
        reference: The tip reference; its velocity is what the PI tracks.
        pi: The PI (gains and control step).
        posture: An optional null-space posture term (see `vlctrl.control.null_space`).
    """

    def __init__(
        self,
        name: str,
        torque_map: TorqueMap,
        reference: Trajectory,
        pi: PI,
        posture: Posture | None = None,
    ) -> None:
        self.name = name  # type: ignore[misc]  # the instance names its registered kind
        self.torque_map = torque_map
        self.lengths = torque_map.lengths
        self.reference = reference
        self.pi = pi
        self.posture = posture if posture is not None and posture.active else None
        self.initial_integral = np.zeros(2)
        self._integral = np.zeros(2)
        self._last: _LastStep | None = None

    def reset(self, q: FloatArray, qd: FloatArray) -> None:
        """Start the PI's integral at `initial_integral` (zero unless an analysis sets it) [m]."""
        self._integral = np.broadcast_to(self.initial_integral, (*np.shape(q)[:-1], 2)).copy()
        self._last = None

    def tip_force(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Advance the PI one step and return its output F [N], ``(..., 2)``."""
        tip_velocity_error = self.reference.velocity(t) - tip_velocity(self.lengths, q, qd)
        force = self.pi.output(tip_velocity_error, self._integral)
        self._last = _LastStep(q=np.array(q, dtype=float), force=force, integral=self._integral)
        self._integral = self.pi.advance(self._integral, tip_velocity_error)
        return force

    def torques(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        return self._torques(q, qd, self.tip_force(t, q, qd))

    def _torques(self, q: FloatArray, qd: FloatArray, force: FloatArray) -> FloatArray:
        tau = self.torque_map.torques(q, force)
        if self.posture is not None:
            jacobian = tip_jacobian(self.lengths, q)
            tau = tau + null_space_posture_torque(jacobian, q, qd, self.posture)
        return tau

    @property
    def continuous_states(self) -> int:
        """2 (the integral of the tip-velocity error in x and y) for the continuous PI."""
        return 2 if self.pi.continuous else 0

    def derivatives(
        self, t: float, q: FloatArray, qd: FloatArray, z: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Fig. 8 in continuous time: tau = M(q) (Kp e + Ki z), z' = e [m/s]."""
        tip_velocity_error = self.reference.velocity(t) - tip_velocity(self.lengths, q, qd)
        return self._torques(q, qd, self.pi.output(tip_velocity_error, z)), tip_velocity_error

    def set_continuous_state(self, z: FloatArray) -> None:
        self._integral = np.array(z, dtype=float)

    def diagnostics(self) -> dict[str, FloatArray]:
        if self._last is None:
            return {}
        return {
            "force": self._last.force,
            "integral": self._last.integral,
            **self.torque_map.diagnostics(self._last.q),
        }

    def parameters(self) -> dict[str, Any]:
        out: dict[str, Any] = {**self.pi.parameters(), **self.torque_map.parameters()}
        if self.posture is not None:
            out["posture_stiffness"] = self.posture.stiffness
            out["posture_damping"] = self.posture.damping
        return out

    def compiled(self) -> Law | None:
        if self._integral.shape != (2,) or self.torque_map.kernel is None:
            return None  # a stacked batch of arms, or a map without a kernel: the numpy law
        return tip_pi_compiled_law(self.torque_map, self.pi, self.posture, self._integral)


def tip_pi_compiled_law(
    torque_map: TorqueMap, pi: PI, posture: Posture | None, integral: FloatArray
) -> Law:
    """One arm's tip-PI law from its map, PI and posture (layouts: `vlctrl.control.kernels`).

    Args:
        torque_map: The controller's map (its compiled law, constants and lengths).
        pi: Its PI (direct and integral gains, integral step).
        posture: Its null-space posture term, or None.
        integral: The PI's integral state to continue from [m], ``(2,)``.
    """
    lengths = torque_map.lengths
    n = lengths.shape[0]
    stiffness, damping = (posture.stiffness, posture.damping) if posture else (0.0, 0.0)
    target = posture.target if posture else np.zeros(n)
    map_params = np.asarray(torque_map.kernel_params(), dtype=float).reshape(-1)
    header = [
        map_params.shape[0],
        pi.direct,
        pi.integral_gain,
        pi.integral_step,
        stiffness,
        damping,
    ]
    params = np.concatenate([np.asarray(header, dtype=float), lengths, target, map_params])
    state = np.zeros(STATE_HEADER + 2 * (n + 1))
    state[:2] = integral
    return Law(
        params=params,
        state=state,
        kernel=kernel_address(torque_map.compiled_law()),
        diagnostics=_BASE_DIAGNOSTICS + torque_map.diagnostic_sizes,
        link_lengths=lengths.copy(),
        tip_dim=2,
        continuous_states=2 if pi.continuous else 0,
    )
