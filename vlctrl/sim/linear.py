r"""The tip-velocity loop linearised about the start pose, as python-control systems.

`linearize` returns the loop of Fig. 8 about the scenario's initial configuration
at rest, in four named pieces that python-control's functions take directly
(``control.bode_plot``, ``margin``, ``step_response``, ``feedback``):

- ``plant``: joint torques tau [N m] -> tip velocity v [m/s], the arm's
  joint-velocity dynamics (states qd [rad/s]);
- ``torque_map``: tip effort F [N] -> tau [N m], the controller's map at q0 as a
  static gain (the virtual-link map of eq. 18, or J^T);
- ``controller``: tip-velocity error e [m/s] -> F [N], the PI (its state the
  integral of e [m]);
- ``open_loop``: e -> v, controller, map and plant in series; ``closed_loop``:
  v_ref -> v, the loop closed by e = v_ref - v.

Signals are named: ``tau[i]``, ``v[0]`` and ``v[1]`` (tip velocity x, y),
``F[0]``, ``F[1]``, ``e[0]``, ``e[1]``, ``v_ref[0]``, ``v_ref[1]``.

The PI form decides the kind of system. ``"continuous"``: continuous-time
systems, the plant from central finite differences of MuJoCo's forward dynamics
(``mj_forward``'s qacc). ``"tustin"`` (the digital controller): discrete-time
systems at the control step, the plant from central finite differences of one
control step of ``mj_step`` with the torque held (what the digital controller
sees), the PI as `vlctrl.control.pi.DiscretePI` runs it. MuJoCo's own
``mjd_transitionFD`` does not support RK4, hence our own differences.

In the horizontal plane the joint angles do not enter the velocity dynamics at
rest (no gravity work, no Coriolis at zero velocity), so the velocity states are
the whole plant; `LinearArm.position_coupling` says how far that holds (it is
not zero in the vertical plane, where gravity couples the angles in).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import control

    from vlctrl.scenario.specs import Scenario

__all__ = ["LinearArm", "LinearLoop", "linearise_arm", "linearize", "torque_map"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LinearArm:
    """The arm's joint-velocity dynamics about (q0, q' = 0, tau = 0).

    Attributes:
        q0: Initial joint angles [rad].
        jacobian: Tip Jacobian J(q0) [m/rad], ``(2, N)``.
        a_continuous: d(q'')/d(q') [1/s], ``(N, N)``.
        b_continuous: d(q'')/d(tau) [1/(kg m^2)], ``(N, N)`` (= M^-1).
        a_discrete: d(q'[k+1])/d(q'[k]) over one control step [-].
        b_discrete: d(q'[k+1])/d(tau[k]) [s/(kg m^2)].
        position_coupling: max |d(q'[k+1])/d(q[k])| [1/s] (0 if the angles do not matter).
        dt: Control step [s].
    """

    q0: FloatArray
    jacobian: FloatArray
    a_continuous: FloatArray
    b_continuous: FloatArray
    a_discrete: FloatArray
    b_discrete: FloatArray
    position_coupling: float
    dt: float


def linearise_arm(scenario: Scenario, *, eps: float = 1e-6) -> LinearArm:
    """Linearise the scenario's arm about its initial configuration at rest (both ways)."""
    import mujoco

    from vlctrl.arm.kinematics import tip_jacobian
    from vlctrl.arm.model import build_model, reset_to_initial

    model = build_model(scenario.arm, scenario.sim)
    data = mujoco.MjData(model)
    reset_to_initial(model, data)
    n = model.nv
    q0 = data.qpos.copy()
    zero = np.zeros(n)
    substeps = scenario.sim.substeps

    def acceleration(q: FloatArray, qd: FloatArray, tau: FloatArray) -> FloatArray:
        data.qpos[:], data.qvel[:], data.ctrl[:] = q, qd, tau
        mujoco.mj_forward(model, data)
        return data.qacc.copy()

    def step(q: FloatArray, qd: FloatArray, tau: FloatArray) -> FloatArray:
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:], data.ctrl[:] = q, qd, tau
        mujoco.mj_step(model, data, substeps)
        return data.qvel.copy()

    a_c, b_c = np.zeros((n, n)), np.zeros((n, n))
    a_d, b_d, coupling = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = eps
        a_c[:, i] = (acceleration(q0, e, zero) - acceleration(q0, -e, zero)) / (2 * eps)
        b_c[:, i] = (acceleration(q0, zero, e) - acceleration(q0, zero, -e)) / (2 * eps)
        a_d[:, i] = (step(q0, e, zero) - step(q0, -e, zero)) / (2 * eps)
        b_d[:, i] = (step(q0, zero, e) - step(q0, zero, -e)) / (2 * eps)
        coupling[:, i] = (step(q0 + e, zero, zero) - step(q0 - e, zero, zero)) / (2 * eps)
    lengths = np.asarray(scenario.arm.lengths)
    return LinearArm(
        q0=q0,
        jacobian=tip_jacobian(lengths, q0),
        a_continuous=a_c,
        b_continuous=b_c,
        a_discrete=a_d,
        b_discrete=b_d,
        position_coupling=float(np.max(np.abs(coupling))),
        dt=scenario.sim.dt,
    )


def torque_map(scenario: Scenario, q: FloatArray | None = None) -> FloatArray:
    """d(tau)/dF [m], ``(N, 2)``: the tip-PI controller's map from tip effort to torques at q.

    The very map the scenario's controller runs (`TipPIController.torque_map`:
    for ``virtual-link`` and ``virtual-link-posture`` S^T J_v^T, eq. 18; for
    ``jacobian-transpose`` J^T), linearised by `TorqueMap.matrix`.

    Raises:
        ConfigError: the scenario's controller is not a tip-PI controller.
    """
    from vlctrl.control.tip_pi import TipPIController
    from vlctrl.errors import ConfigError
    from vlctrl.sim.runner import prepare

    controller = prepare(scenario).controller
    if not isinstance(controller, TipPIController):
        raise ConfigError(
            f"controller {scenario.controller.name!r} has no tip-PI torque map to linearise "
            "(virtual-link, virtual-link-posture and jacobian-transpose have one)"
        )
    q_ = np.asarray(scenario.arm.initial_angles if q is None else q, dtype=float)
    return controller.torque_map.matrix(q_)


@dataclass(frozen=True)
class LinearLoop:
    """The tip-velocity loop of Fig. 8 about q0, in named python-control pieces.

    Attributes:
        plant: tau (``tau[i]``) -> v (``v[0]``, ``v[1]``) [m/s], states ``qd[i]``.
        torque_map: F (``F[0]``, ``F[1]``) -> tau, a static gain [m].
        controller: e (``e[0]``, ``e[1]``) -> F, the PI [N s/m, N/m], states ``z[0]``, ``z[1]``
            (the integral of e [m]).
        open_loop: e -> v, controller, map and plant in series.
        closed_loop: v_ref (``v_ref[0]``, ``v_ref[1]``) -> v, with e = v_ref - v.
        pi: ``"continuous"`` (continuous-time systems) or ``"tustin"`` (discrete, at ``dt``).
        dt: The control step [s].
        arm: The linearised arm the systems are built from.
    """

    plant: control.StateSpace
    torque_map: control.StateSpace
    controller: control.StateSpace
    open_loop: control.StateSpace
    closed_loop: control.StateSpace
    pi: str
    dt: float
    arm: LinearArm


def _names(stem: str, count: int) -> list[str]:
    return [f"{stem}[{i}]" for i in range(count)]


def linearize(
    scenario: Scenario,
    *,
    pi: Literal["continuous", "tustin"] | None = None,
    arm: LinearArm | None = None,
) -> LinearLoop:
    """The scenario's tip-velocity loop linearised about its start pose, at rest.

    Args:
        scenario: The arm, the tip-PI controller (``virtual-link``,
            ``virtual-link-posture`` without its posture term, or ``jacobian-transpose``),
            its gains and control step.
        pi: The PI form (default: the scenario's). ``"continuous"`` gives
            continuous-time systems; ``"tustin"`` discrete ones at the control step.
        arm: A linearisation of the scenario's arm to reuse (`linearise_arm`).

    Returns:
        The named systems (`LinearLoop`).

    Raises:
        ConfigError: the controller has no tip-PI torque map, or ``pi`` is unknown.
    """
    import control

    from vlctrl.control.pi import DiscretePI
    from vlctrl.errors import ConfigError

    form = scenario.controller.pi if pi is None else pi
    if form not in ("continuous", "tustin"):
        raise ConfigError(f"linearize: pi must be 'continuous' or 'tustin', got {form!r}")
    arm = arm or linearise_arm(scenario)
    tmap = torque_map(scenario, arm.q0)
    n = tmap.shape[0]
    gains = scenario.controller.gains
    kp, ki = gains.kp, gains.ki
    j = arm.jacobian
    tau, v, force, e, z, qd = (
        _names("tau", n), _names("v", 2), _names("F", 2), _names("e", 2), _names("z", 2),
        _names("qd", n),
    )  # fmt: skip
    eye, zeros = np.eye(2), np.zeros((2, 2))
    if form == "continuous":
        dt: float | None = None  # python-control's continuous time (0)
        a, b = arm.a_continuous, arm.b_continuous @ tmap
        plant_b = arm.b_continuous
        # PI: z' = e, F = Kp e + Ki z
        pi_a, pi_b, pi_c, pi_d = zeros, eye, ki * eye, kp * eye
        a_ol = np.block([[a, ki * b], [np.zeros((2, n)), zeros]])
        b_ol = np.vstack([kp * b, eye])
        a_cl = np.block([[a - kp * b @ j, ki * b], [-j, zeros]])
        b_cl = np.vstack([kp * b, eye])
    else:
        discrete = DiscretePI.from_gains(kp, ki, scenario.sim.dt)
        d, g, dt = discrete.direct, discrete.integral_gain, discrete.dt
        a, b = arm.a_discrete, arm.b_discrete @ tmap
        plant_b = arm.b_discrete
        # PI: z[k+1] = z[k] + dt e[k], F[k] = d e[k] + g z[k]
        pi_a, pi_b, pi_c, pi_d = eye, dt * eye, g * eye, d * eye
        a_ol = np.block([[a, g * b], [np.zeros((2, n)), eye]])
        b_ol = np.vstack([d * b, dt * eye])
        a_cl = np.block([[a - d * b @ j, g * b], [-dt * j, eye]])
        b_cl = np.vstack([d * b, dt * eye])
    c_loop = np.hstack([j, zeros])
    time = {} if dt is None else {"dt": dt}
    plant = control.ss(
        a, plant_b, j, np.zeros((2, n)), **time, inputs=tau, outputs=v, states=qd, name="plant"
    )
    gain = control.ss(
        np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((n, 0)), tmap, **time,
        inputs=force, outputs=tau, name="torque_map",
    )  # fmt: skip
    pi_system = control.ss(
        pi_a, pi_b, pi_c, pi_d, **time, inputs=e, outputs=force, states=z, name="controller"
    )
    open_loop = control.ss(
        a_ol, b_ol, c_loop, zeros, **time, inputs=e, outputs=v, states=[*qd, *z],
        name="open_loop",
    )  # fmt: skip
    closed_loop = control.ss(
        a_cl, b_cl, c_loop, zeros, **time, inputs=_names("v_ref", 2), outputs=v,
        states=[*qd, *z], name="closed_loop",
    )  # fmt: skip
    return LinearLoop(
        plant=plant,
        torque_map=gain,
        controller=pi_system,
        open_loop=open_loop,
        closed_loop=closed_loop,
        pi=form,
        dt=scenario.sim.dt,
        arm=arm,
    )
