r"""What the reproduction report's analysis measures: linearised loop, drift, gravity, errata.

- `analyse_loop`: the tip-velocity PI of Fig. 8 closed around the arm
  linearised about its initial configuration (`vlctrl.sim.linear.linearize`: the
  plant from finite differences of MuJoCo, both PI forms, the torque map at q0
  as a gain: the virtual-link map of eq. 18, or J^T), and python-control's view
  of it: poles, stability margins, closed-loop bandwidth, step response, and
  the tracking error the linear loop predicts for a trajectory, to compare with
  the simulated one.
- `drift`: how the joint angles move from one period of the reference to the
  next while the tip returns to the same point (the self-motion of a
  redundant arm).
- `gravity_load`: the gravity torques of the vertical plane at q0 and what
  the tip PI would need to hold them.
- `errata_checks`: the numbers behind the paper's errata, computed.

Units are in brackets; all frequencies in rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import control
import mujoco
import numpy as np
from numpy.typing import NDArray

from vlctrl.arm.kinematics import reach, tip_position, tip_velocity
from vlctrl.arm.model import build_model, reset_to_initial
from vlctrl.control.pi import DiscretePI, pi_transfer_function
from vlctrl.references.trajectories import (
    EIGHT_DEFAULT_F0,
    SinusoidTrajectory,
    Trajectory,
    make_trajectory,
)
from vlctrl.scenario import paper
from vlctrl.scenario.specs import ArmParams, Scenario
from vlctrl.sim.linear import LinearArm, linearise_arm, linearize, torque_map

__all__ = [
    "DriftResult",
    "ErrataChecks",
    "GravityLoad",
    "LinearArm",
    "LoopAnalysis",
    "analyse_loop",
    "drift",
    "errata_checks",
    "gravity_load",
    "linearise_arm",
    "predicted_error",
    "reference_for",
    "tidy_zero",
    "torque_map",
]

FloatArray = NDArray[np.float64]


# ---------------------------------------------------------------------------
# The closed loop and python-control (the systems themselves: `vlctrl.sim.linear.linearize`)


def _response(sys: control.StateSpace, omega: float) -> NDArray[np.complex128]:
    """The frequency response matrix at omega [rad/s], continuous or discrete."""
    point = complex(0.0, omega) if sys.dt in (0, None) else np.exp(1j * omega * sys.dt)
    return np.asarray(sys(point), dtype=complex).reshape(sys.noutputs, sys.ninputs)


def _first_crossing(
    value: Callable[[float], float], lo: float, hi: float, points: int = 400
) -> float | None:
    """The lowest omega in [lo, hi] where ``value`` changes sign (log grid, then bisection)."""
    grid = np.geomspace(lo, hi, points)
    values = np.array([value(w) for w in grid])
    sign_change = np.nonzero(np.sign(values[:-1]) != np.sign(values[1:]))[0]
    if sign_change.size == 0:
        return None
    a, b = grid[sign_change[0]], grid[sign_change[0] + 1]
    for _ in range(80):
        mid = math.sqrt(a * b)
        if np.sign(value(mid)) == np.sign(value(a)):
            a = mid
        else:
            b = mid
    return math.sqrt(a * b)


def _bandwidth(response: Callable[[float], complex], hi: float) -> float:
    """-3 dB frequency of a unity-DC-gain response [rad/s] (inf if none below ``hi``)."""
    found = _first_crossing(lambda w: abs(response(w)) - 10 ** (-3 / 20), 1e-4, hi)
    return math.inf if found is None else found


def _loop_margins(loop: Callable[[float], complex], hi: float) -> dict[str, float]:
    """Gain crossover, phase margin [deg], phase crossover and gain margin of a SISO loop."""
    crossover = _first_crossing(lambda w: abs(loop(w)) - 1.0, 1e-4, hi)
    out = {"crossover_rad_s": math.nan, "phase_margin_deg": math.nan}
    if crossover is not None:
        out["crossover_rad_s"] = crossover
        out["phase_margin_deg"] = 180.0 + math.degrees(np.angle(loop(crossover)))
    phase180 = _first_crossing(lambda w: np.imag(loop(w)), 1e-4, hi)
    out["phase_crossover_rad_s"] = math.nan if phase180 is None else phase180
    out["gain_margin"] = (
        math.inf if phase180 is None or np.real(loop(phase180)) > 0 else 1.0 / abs(loop(phase180))
    )
    return out


@dataclass(frozen=True)
class LoopAnalysis:
    """python-control's view of the tip-velocity loop at q0.

    Attributes:
        kp, ki: The PI gains [N s/m], [N/m].
        controller: Whose torque map.
        mobility_eigenvalues: Eigenvalues of K = J M^-1 T [m^2/(kg m^2)], the
            tip acceleration per unit tip effort through the map T in its two
            principal directions; each direction's loop crosses over near Kp * lambda.
        mobility_directions: The unit eigenvectors (columns) [-].
        poles_continuous: Closed-loop poles of the continuous model [rad/s].
        poles_discrete_s: The discrete loop's poles mapped to s = ln(z)/dt [rad/s].
        modal_margins: Per principal direction, python-control's ``margin`` of
            the continuous loop (gain margin, phase margin [deg], crossovers [rad/s]),
            and the same measured on the discrete loop's frequency response.
        bandwidth_rad_s: -3 dB closed-loop bandwidth of v_ref -> v per axis
            (x, y) and per principal direction, continuous (``control.bandwidth``)
            and discrete (from ``control``'s frequency response).
        step: ``control.step_info`` of the continuous loop per axis (step in v_ref).
        singular_values: Of J(q0) [m/rad].
    """

    kp: float
    ki: float
    controller: str
    mobility_eigenvalues: tuple[float, float]
    mobility_directions: FloatArray
    poles_continuous: NDArray[np.complex128]
    poles_discrete_s: NDArray[np.complex128]
    modal_margins: list[dict[str, float]]
    bandwidth_rad_s: dict[str, float]
    step: dict[str, dict[str, float]]
    singular_values: tuple[float, float]
    continuous: control.StateSpace
    discrete: control.StateSpace


def analyse_loop(scenario: Scenario, arm: LinearArm | None = None) -> LoopAnalysis:
    """Close the scenario's tip PI around the linearised arm and analyse it with python-control."""
    arm = arm or linearise_arm(scenario)
    gains = scenario.controller.gains
    tmap = torque_map(scenario, arm.q0)
    pi = DiscretePI.from_gains(gains.kp, gains.ki, scenario.sim.dt)
    cont = linearize(scenario, pi="continuous", arm=arm).closed_loop
    disc = linearize(scenario, pi="tustin", arm=arm).closed_loop
    nyquist = math.pi / arm.dt
    mobility = arm.jacobian @ arm.b_continuous @ tmap
    eigenvalues, directions = np.linalg.eig(mobility)
    order = np.argsort(-np.abs(eigenvalues))
    eigenvalues, directions = np.real(eigenvalues[order]), np.real(directions[:, order])
    inverse = np.linalg.inv(directions)
    plant_d = control.ss(
        arm.a_discrete, arm.b_discrete @ tmap, arm.jacobian, np.zeros((2, 2)), arm.dt
    )
    pi_c = pi_transfer_function(gains.kp, gains.ki)
    margins: list[dict[str, float]] = []
    bandwidth: dict[str, float] = {}
    for i in range(2):
        # the principal direction's plant, v_i / F_i in the eigen-coordinates of K
        modal_plant = control.ss(
            arm.a_continuous,
            arm.b_continuous @ tmap @ directions[:, i : i + 1],
            inverse[i : i + 1] @ arm.jacobian,
            np.zeros((1, 1)),
        )
        gm, pm, wcg, wcp = control.margin(control.tf(modal_plant) * pi_c)

        def loop_d(w: float, i: int = i) -> complex:
            z = np.exp(1j * w * arm.dt)
            plant = inverse[i] @ _response(plant_d, w) @ directions[:, i]
            return complex(plant * (pi.direct + pi.integral_gain * pi.dt / (z - 1.0)))

        discrete = _loop_margins(loop_d, nyquist * 0.999)
        margins.append(
            {
                "gain_margin": float(gm),
                "phase_margin_deg": float(pm),
                "phase_crossover_rad_s": float(wcg),
                "crossover_rad_s": float(wcp),
                "discrete_crossover_rad_s": discrete["crossover_rad_s"],
                "discrete_phase_margin_deg": discrete["phase_margin_deg"],
                "discrete_gain_margin": discrete["gain_margin"],
            }
        )

        def modal_closed(w: float, i: int = i, sys: control.StateSpace = disc) -> complex:
            return complex(inverse[i] @ _response(sys, w) @ directions[:, i])

        def modal_closed_c(w: float, i: int = i) -> complex:
            return modal_closed(w, i, cont)

        bandwidth[f"mode{i + 1}_discrete"] = _bandwidth(modal_closed, nyquist * 0.999)
        bandwidth[f"mode{i + 1}_continuous"] = _bandwidth(modal_closed_c, 1e7)
    step: dict[str, dict[str, float]] = {}
    for k, axis in enumerate("xy"):
        bandwidth[f"{axis}_continuous"] = float(control.bandwidth(cont[k, k]))

        def axis_closed(w: float, k: int = k) -> complex:
            return complex(_response(disc, w)[k, k])

        bandwidth[f"{axis}_discrete"] = _bandwidth(axis_closed, nyquist * 0.999)
        step[axis] = {key: float(v) for key, v in control.step_info(cont[k, k]).items()}
    poles_d = np.asarray(control.poles(disc), dtype=complex)
    singular = np.linalg.svd(arm.jacobian, compute_uv=False)
    return LoopAnalysis(
        kp=gains.kp,
        ki=gains.ki,
        controller=scenario.controller.name,
        mobility_eigenvalues=(float(eigenvalues[0]), float(eigenvalues[1])),
        mobility_directions=directions,
        poles_continuous=np.asarray(control.poles(cont), dtype=complex),
        poles_discrete_s=np.log(poles_d) / arm.dt,
        modal_margins=margins,
        bandwidth_rad_s=bandwidth,
        step=step,
        singular_values=(float(singular[0]), float(singular[1])),
        continuous=cont,
        discrete=disc,
    )


def predicted_error(
    loop: control.StateSpace, reference: Trajectory, window: tuple[float, float]
) -> dict[str, dict[str, float]]:
    """Steady-state tip error the linear loop predicts for a sinusoid reference [mm].

    Each frequency w of the reference's velocity, phasor V(w), leaves a
    position error phasor (I - T(w)) V(w) / (j w); the error is summed over
    the frequencies on the window's time grid and scored as the runs are
    (max |e| and RMS per axis).
    """
    if not isinstance(reference, SinusoidTrajectory):
        raise ValueError("the prediction needs a sinusoid reference")
    phasors: dict[float, NDArray[np.complex128]] = {}
    for axis, terms in enumerate(reference.terms):
        for term in terms:
            v = phasors.setdefault(term.omega, np.zeros(2, dtype=complex))
            v[axis] += term.amplitude * term.omega * np.exp(1j * term.phase)
    dt = loop.dt if loop.dt not in (0, None) else 1e-4
    t = np.arange(window[0], window[1] + 0.5 * dt, dt)
    error = np.zeros((t.shape[0], 2))
    for omega, v in phasors.items():
        ep = (np.eye(2) - _response(loop, omega)) @ v / (1j * omega)
        error += np.real(np.exp(1j * omega * t)[:, None] * ep[None, :])
    mm = error * 1e3
    return {
        "max_abs_error_mm": {
            "x": float(np.abs(mm[:, 0]).max()),
            "y": float(np.abs(mm[:, 1]).max()),
        },
        "rms_error_mm": {
            "x": float(np.sqrt(np.mean(mm[:, 0] ** 2))),
            "y": float(np.sqrt(np.mean(mm[:, 1] ** 2))),
        },
    }


# ---------------------------------------------------------------------------
# Drift of the redundant joint


@dataclass(frozen=True)
class DriftResult:
    """Joint angles at the same phase of a periodic reference, period after period.

    Attributes:
        times: The sample times k T from ``start`` [s].
        angles: q at those times [rad], ``(K, N)``.
        rate_rad_s: Least-squares slope of each joint angle over the samples [rad/s].
        change_rad: q at the last sample minus q at the first [rad].
        tip_spread_mm: Largest distance of the tip at those times from its first
            sample [mm] (small: the tip returns; the joints' motion is self-motion).
    """

    times: FloatArray
    angles: FloatArray
    rate_rad_s: FloatArray
    change_rad: FloatArray
    tip_spread_mm: float


def drift(
    t: FloatArray, q: FloatArray, lengths: FloatArray, period: float, start: float
) -> DriftResult:
    """Sample q every ``period`` [s] from the first multiple of it at or after ``start`` [s]."""
    dt = float(t[1] - t[0])
    first = math.ceil(start / period - 1e-9)
    marks = np.arange(first, math.floor(t[-1] / period + 1e-9) + 1) * period
    index = np.round(marks / dt).astype(int)
    index = index[index < t.shape[0]]
    times, angles = t[index], q[index]
    if times.shape[0] >= 2:
        rate = np.polyfit(times, angles, 1)[0]
    else:
        rate = np.full(q.shape[1], math.nan)
    tips = tip_position(lengths, angles)
    spread = float(np.max(np.linalg.norm(tips - tips[0], axis=-1)) * 1e3) if len(tips) else 0.0
    return DriftResult(times, angles, np.asarray(rate), angles[-1] - angles[0], spread)


# ---------------------------------------------------------------------------
# Gravity


@dataclass(frozen=True)
class GravityLoad:
    """Gravity at the initial configuration in the vertical plane, against the tip PI.

    Attributes:
        torques_nm: Gravity torque on each joint at rest [N m] (MuJoCo's qfrc_bias).
        tip_force_n: The tip effort F [N] whose map T F best matches them (least squares).
        unmatched_nm: Norm of the gravity torque that no tip effort can produce
            through the map [N m] (it acts on the self-motion).
        integral_m: The PI integral state that would hold F, |F| / Ki [m], i.e. the
            velocity-error integral (a position error) the controller needs.
    """

    torques_nm: FloatArray
    tip_force_n: FloatArray
    unmatched_nm: float
    integral_m: float


def gravity_load(scenario: Scenario) -> GravityLoad:
    """Gravity torques of the scenario's arm in the vertical plane, at q0, and the PI's burden."""
    arm = replace(scenario.arm, plane="vertical")
    model = build_model(arm, scenario.sim)
    data = mujoco.MjData(model)
    reset_to_initial(model, data)
    torques = data.qfrc_bias.copy()
    tmap = torque_map(replace(scenario, arm=arm))
    force, *_ = np.linalg.lstsq(tmap, torques, rcond=None)
    unmatched = float(np.linalg.norm(torques - tmap @ force))
    ki = scenario.controller.gains.ki
    return GravityLoad(
        torques_nm=torques,
        tip_force_n=force,
        unmatched_nm=unmatched,
        integral_m=float(np.linalg.norm(force) / ki) if ki > 0 else math.inf,
    )


# ---------------------------------------------------------------------------
# Errata


def tidy_zero(value: float) -> float:
    """``value``, with cos(pi/2)-sized rounding residue (below 1e-12) as the 0 it is."""
    return 0.0 if abs(value) < 1e-12 else float(value)


@dataclass(frozen=True)
class ErrataChecks:
    """The numbers behind the paper's errata (report section 8), from its own equations.

    Attributes:
        reach_m: The Table III arm's reach [m].
        initial_tip_m: Its tip at q0 [m].
        eq21_f0_hz: The f0 vlctrl uses for Case II [Hz] (the paper gives none).
        eq21_start_m: Where eq. 21 as printed starts [m].
        eq21_min_distance_m: The closest eq. 21's path comes to the base [m].
        eq21_x_b_amplitude_m: Amplitude of eq. 21's x_b term [m].
        eq21_dx_b_amplitude_m_s: Amplitude of its dx_b/dt term [m/s].
        eq21_d2x_b_amplitude_m_s2: Amplitude of its d^2x_b/dt^2 term [m/s^2].
        eq22_relative_mismatch: Largest relative difference of eq. 22 from a numerical
            derivative of eq. 21 [-].
        eq23_max_distance_m: Farthest point of eq. 23 with A = B = 1 from its centre [m].
        eq23_min_distance_m: Nearest point of it to its centre [m].
        eq24a_velocity_at_0_m_s: dX/dt at t = 0 by eq. 24a [m/s].
        eq23a_velocity_at_0_m_s: dX/dt at t = 0 by differentiating eq. 23a [m/s].
        eq24a_path_deviation_mm: How far eq. 24a's integrated velocity leaves eq. 23a's path [mm].
        eq17_tip_velocity_m_s: Tip velocity by eq. 17 for theta3' = 1 rad/s at q0 [m/s].
        eq6_tip_velocity_m_s: The real arm's (eq. 6) for the same rates [m/s].
        eq17_virtual_length_m: L_v at q0 [m].
        eq5a_cg1_velocity_mujoco_m: Link 1's CG velocity per rad/s of theta1 at q0, from
            MuJoCo's body Jacobian [m].
        eq5a_cg1_velocity_printed_m: The same by eq. 5a as printed [m].
    """

    reach_m: float
    initial_tip_m: tuple[float, float]
    eq21_f0_hz: float
    eq21_start_m: tuple[float, float]
    eq21_min_distance_m: float
    eq21_x_b_amplitude_m: float
    eq21_dx_b_amplitude_m_s: float
    eq21_d2x_b_amplitude_m_s2: float
    eq22_relative_mismatch: float
    eq23_max_distance_m: float
    eq23_min_distance_m: float
    eq24a_velocity_at_0_m_s: float
    eq23a_velocity_at_0_m_s: float
    eq24a_path_deviation_mm: float
    eq17_tip_velocity_m_s: tuple[float, float]
    eq6_tip_velocity_m_s: tuple[float, float]
    eq17_virtual_length_m: float
    eq5a_cg1_velocity_mujoco_m: tuple[float, float]
    eq5a_cg1_velocity_printed_m: tuple[float, float]

    def to_json(self) -> dict[str, object]:
        """The checks as ``analysis.json`` holds them (``errata``)."""
        return {
            "reach_m": self.reach_m,
            "initial_tip_m": list(self.initial_tip_m),
            "eq21_f0_hz": self.eq21_f0_hz,
            "eq21_start_m": list(self.eq21_start_m),
            "eq21_min_distance_m": self.eq21_min_distance_m,
            "eq21_term_amplitudes": {
                "x_b [m]": self.eq21_x_b_amplitude_m,
                "dx_b/dt [m/s]": self.eq21_dx_b_amplitude_m_s,
                "d2x_b/dt2 [m/s^2]": self.eq21_d2x_b_amplitude_m_s2,
            },
            "eq22_relative_mismatch": self.eq22_relative_mismatch,
            "eq23_max_distance_m": self.eq23_max_distance_m,
            "eq23_min_distance_m": self.eq23_min_distance_m,
            "eq24a_velocity_at_0_m_s": self.eq24a_velocity_at_0_m_s,
            "eq23a_velocity_at_0_m_s": self.eq23a_velocity_at_0_m_s,
            "eq24a_path_deviation_mm": self.eq24a_path_deviation_mm,
            "eq17_tip_velocity_m_s": list(self.eq17_tip_velocity_m_s),
            "eq6_tip_velocity_m_s": list(self.eq6_tip_velocity_m_s),
            "eq17_virtual_length_m": self.eq17_virtual_length_m,
            "eq5a_cg1_velocity_mujoco_m": list(self.eq5a_cg1_velocity_mujoco_m),
            "eq5a_cg1_velocity_printed_m": list(self.eq5a_cg1_velocity_printed_m),
        }


def _pair(values: FloatArray) -> tuple[float, float]:
    first, second = values.tolist()
    return float(first), float(second)


def errata_checks() -> ErrataChecks:
    """The numbers behind the errata, computed from the paper's own equations and Table III."""
    lengths = np.full(3, paper.LINK_LENGTH)
    q0 = np.full(3, paper.INITIAL_JOINT_ANGLE)
    outer = reach(lengths)[1]
    f0 = EIGHT_DEFAULT_F0
    t = np.linspace(0.0, 1.0 / f0, 20001)

    def eq21(tt: FloatArray) -> FloatArray:
        x = (
            1
            + 0.1 * np.sin(4 * np.pi * f0 * tt)
            + 0.4 * np.pi * f0 * np.cos(4 * np.pi * f0 * tt)
            - 1.6 * np.pi**2 * f0**2 * np.sin(4 * np.pi * f0 * tt)
        )
        y = (
            0.1 * np.cos(2 * np.pi * f0 * tt)
            - 0.2 * np.pi * f0 * np.sin(2 * np.pi * f0 * tt)
            - 0.4 * np.pi**2 * f0**2 * np.cos(2 * np.pi * f0 * tt)
        )
        return np.stack([x, y], axis=-1)

    def eq22(tt: FloatArray) -> FloatArray:
        w = np.pi * f0
        x = (
            0.4 * w * np.cos(4 * w * tt)
            - 1.6 * w**2 * np.sin(4 * w * tt)
            - 6.4 * w**3 * np.cos(4 * w * tt)
        )
        y = (
            -0.2 * w * np.sin(2 * w * tt)
            - 0.4 * w**2 * np.cos(2 * w * tt)
            + 0.8 * w**3 * np.sin(2 * w * tt)
        )
        return np.stack([x, y], axis=-1)

    xy21 = eq21(t)
    derivative = np.gradient(xy21, t, axis=0, edge_order=2)
    eq22_mismatch = float(np.max(np.abs(derivative - eq22(t))) / np.max(np.abs(eq22(t))))
    # Eq. (23) with Table III's A = B = 1 and the knot's a = 5, b = 10 rad/s.
    a, b, delta = 0.5 * paper.CIRCLE_OMEGA, paper.CIRCLE_OMEGA, paper.LISSAJOUS_DELTA
    tk = np.linspace(0.0, 2 * np.pi / a, 20001)
    knot_printed = np.stack([np.sin(a * tk + delta), np.sin(b * tk)], axis=-1)
    # Eq. (24a) drops delta: integrate it and compare with eq. (23a) (amplitude A = 0.01 m).
    amplitude = paper.CIRCLE_AMPLITUDE
    x23 = amplitude * np.sin(a * tk + delta)
    x24 = amplitude * np.sin(delta) + amplitude * np.sin(a * tk)  # integral of A a cos(a t)
    # Eq. (17) holds L_v constant; the true tip velocity (eq. 6) for theta3' = 1 rad/s at q0.
    rates = np.array([0.0, 0.0, 1.0])
    true_velocity = tip_velocity(lengths, q0, rates)
    phi = np.cumsum(q0)
    lv = math.sqrt(2 * paper.LINK_LENGTH**2 * (1 + math.cos(q0[2])))
    psi = phi[0] + q0[1] + q0[2] / 2  # theta1 + theta2 + zeta1, zeta1 = theta3/2 (eq. 15)
    eq17 = lv * 0.5 * np.array([-math.sin(psi), math.cos(psi)])
    # Eq. (5a): link 1's CG velocity per unit theta1', from MuJoCo's body Jacobian at the CG.
    model = build_model(ArmParams())
    data = mujoco.MjData(model)
    reset_to_initial(model, data)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "link1")
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jac(model, data, jacp, None, data.xipos[body], body)
    cg1 = jacp[:2, 0]
    printed_5a = 0.5 * paper.LINK_LENGTH * np.array([-math.sin(q0[0]), -math.cos(q0[0])])
    return ErrataChecks(
        reach_m=float(outer),
        initial_tip_m=_pair(tip_position(lengths, q0)),
        eq21_f0_hz=f0,
        eq21_start_m=_pair(xy21[0]),
        eq21_min_distance_m=float(np.min(np.linalg.norm(xy21, axis=-1))),
        eq21_x_b_amplitude_m=0.1,
        eq21_dx_b_amplitude_m_s=0.4 * np.pi * f0,
        eq21_d2x_b_amplitude_m_s2=1.6 * np.pi**2 * f0**2,
        eq22_relative_mismatch=eq22_mismatch,
        eq23_max_distance_m=float(np.max(np.linalg.norm(knot_printed, axis=-1))),
        eq23_min_distance_m=float(np.min(np.linalg.norm(knot_printed, axis=-1))),
        eq24a_velocity_at_0_m_s=float(amplitude * a),
        eq23a_velocity_at_0_m_s=tidy_zero(amplitude * a * math.cos(delta)),
        eq24a_path_deviation_mm=float(np.max(np.abs(x24 - x23)) * 1e3),
        eq17_tip_velocity_m_s=_pair(eq17),
        eq6_tip_velocity_m_s=_pair(true_velocity),
        eq17_virtual_length_m=lv,
        eq5a_cg1_velocity_mujoco_m=_pair(cg1),
        eq5a_cg1_velocity_printed_m=_pair(printed_5a),
    )


def reference_for(scenario: Scenario) -> Trajectory:
    """The scenario's reference trajectory (starting at its arm's initial tip)."""
    lengths = np.asarray(scenario.arm.lengths)
    start = tip_position(lengths, np.asarray(scenario.arm.initial_angles))
    return make_trajectory(scenario.trajectory.name, scenario.trajectory.params, start)
