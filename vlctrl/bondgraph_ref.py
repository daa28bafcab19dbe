r"""The reference integrator: the paper's arm and controller as bond graphs (Figs. 2 and 8).

This is the independent model the MuJoCo arm is validated against. It shares
no dynamics code with the MuJoCo path: the plant is built from bond-graph
elements (`vlctrl.bondgraph`) whose MTF moduli are computed here, and
integrated by scipy. What it shares with the MuJoCo run is the input, not
the physics: the `ArmParams` (lengths, masses, rod inertias, armature,
damping, plane, gravity, initial angles), the reference trajectory
(`vlctrl.references.trajectories`) and, for the digital controller only, the
discrete PI (`vlctrl.control.pi.DiscretePI`); the continuous PI is its own
bond graph here (`pi_graph`), not `vlctrl.control.pi.ContinuousPI`.

The plant (Fig. 2, Table II, for N links). Per joint i: a 1-junction of the
relative joint rate theta_i' carrying the joint torque Se, the joint inertia
I (armature) and the joint resistance R, and an integrator giving theta_i.
Per link k: x and y CG-velocity 1-junctions with the link mass I (and the
gravity Se -m g on y when the plane is vertical), fed by 0-junctions that
sum MTF-transformed joint rates, and an angular-velocity 1-junction with the
rod inertia m L^2/12 fed by a 0-junction summing the joint rates. The tip
velocity is summed the same way and integrated to Xtip_act, Ytip_act. The MTF
from joint i to point P has modulus

    mu_x = -(y_P - y_i),   mu_y = x_P - x_i      (P a CG or the tip, i <= P's link)

which for three links are Table II's mu1-mu12: the joint-1 column is the
table (mu9 = -0.5 L1 s1, mu5 = -L1 s1 - 0.5 L2 s12, ...), the other columns
the differences the paper's junction structure forms (e.g. mu1 - mu10).

Two formulations of the dependent CG inertias, which the SCAP puts in
derivative causality once the joint inertias take integral causality:

* ``"pads"``: the paper's soft pads (Section III): a stiff C and an R in
  parallel between each summing 0-junction and its CG inertia (and rod
  inertia), so that every I is integral; a stiffness artefact remains (the
  pads start relaxed, so a link's weight reaches the joints only after the
  pad's time constant, and the masses lag the kinematics by about F/K);
* ``"exact"``: no pads; the dependent inertias and the joint inertias form
  one I-field whose mass matrix M = M_joint + T^T M_link T is assembled from
  the MTF moduli (`vlctrl.bondgraph.ifield`), so there is no artefact.

The controller (Fig. 8). The virtual 2-link arm as a bond graph: flow
sources carry the measured joint rates into joint 1-junctions; 0-junctions
form the virtual joint rates phi_a' through the chain rule of the virtual
angles (the MTF ``mu_zeta1`` at the 1-junction ``zeta1`` is the paper's 0.5
for three equal links, eq. 15; for other lengths it is the chain-rule rate
of `vlctrl.controller.virtual_angle_jacobian`); the MTFs mu13, mu13 - mu15,
mu14, mu14 - mu16 (eq. 18) lead to the virtual tip, where the PI output
(Fx, Fy) is an effort source. The joint torques are the efforts the graph
returns to the rate sources, tau = S^T J_v^T F.

The PI (Fig. 8), by the scenario's ``controller.pi``:

* ``"tustin"``, the digital controller, is a zero-order hold, as in the
  MuJoCo loop: at each control step t_k the torques are computed from the
  state at t_k (the PI's force by `vlctrl.control.pi.DiscretePI`) and held
  while the solver integrates the plant across [t_k, t_k + dt] at tight
  tolerance, restarting at every step.
* ``"continuous"``, the paper's controller as its bond-graph tool simulates
  it: no sampling and no hold. The PI is a bond graph of its own
  (`pi_graph`): per axis, a 0-junction forms the flow e = v_ref - v_tip
  from two flow sources (the reference velocity at t and the plant graph's
  own tip flow), and on e's 1-junction sit a C of compliance 1/Ki and an R
  of resistance Kp, so the PI's effort is Kp e + Ki \int e dt: Kp + Ki/s is
  the impedance of a damper and a spring. The C in integral causality *is*
  Fig. 8's integrator, a state of the graph (its displacement, in metres).
  The plant's states and the PI graph's are integrated together in one
  `solve_ivp` over the whole run (`_ContinuousLoop`): at every evaluation
  of the right-hand side the plant's flows, the PI graph and the controller
  graph (`controller_graph` through `_TorqueReader`) give the torques at
  that very (t, x).

  Why a C, and not an integrator of the error junction's flow
  (`BondGraph.integrate_flow`, as the joint angles are) or a state appended
  to the ODE by hand: an integrate_flow state can only modulate MTFs, it
  cannot put an effort Ki \int e on a bond, so the PI's output would have
  to be formed outside the graph; the C gives the integral and its effort
  with the core as it is, and its displacement is the state the SCAP and
  the equations already know. The three graphs (plant, PI, controller) are
  coupled by signals, the measured rates and tip flows in and the torques
  out, as Fig. 8 draws the PI between the tip measurement and the virtual
  tip's effort sources: joining the PI to the plant's tip junction by a
  power bond would apply F at the real tip (the Jacobian-transpose law), not
  through the virtual arm.

A run's conditions (`vlctrl.scenario.specs.Conditions`) that the reference
models, each in the graph or the loop where Figs. 2 and 8 put it:

* the payload, a point mass at the tip: an I on each of the tip's velocity
  1-junctions (Fig. 2 puts each link's mass on its CG velocity junctions;
  the tip's are drawn at the top), its weight an Se on the y junction in the
  vertical plane, its rotational inertia on the last link's angular
  velocity; with pads it hangs from the tip through a pad of its own;
* the push: the effort sources ``load_x``/``load_y`` on the same junctions
  (zero: the free tip), held over each control step on which
  t0 <= t_k < t1, as MuJoCo's loop switches xfrc_applied; the solver
  restarts where it switches;
* torque limits: the joint torque Se saturated, as MuJoCo's ctrlrange does;
* delay: the digital controller at t_k sees the reference's own state of
  t_{k-K} (the initial state before that);
* speed: the reference trajectory's rate.

It refuses joint friction (MuJoCo's frictionloss is a regularised
constraint, not the ideal Coulomb friction a bond graph's R would be: the
comparison would measure MuJoCo's softening) and sensor noise (it would
need MuJoCo's own samples); see `check_modelled_conditions` and
docs/validation.md for the measurements behind both.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlctrl.bondgraph import (
    BondGraph,
    JacobianCache,
    Modulus,
    ModulusTable,
    SolverSettings,
    System,
    compile_graph,
    integrate,
    integrate_rhs,
)
from vlctrl.control.pi import DiscretePI
from vlctrl.errors import ConfigError
from vlctrl.references.trajectories import (
    Trajectory,
    check_reachable,
    make_trajectory,
    speed_parameters,
)
from vlctrl.scenario.specs import ArmParams, Conditions, Scenario

__all__ = [
    "DEFAULT_PAD_STIFFNESS",
    "FORMULATIONS",
    "PAYLOAD_ROTATIONAL_INERTIA",
    "ArmModuli",
    "PIReader",
    "ReferenceResult",
    "VirtualArmModuli",
    "arm_graph",
    "arm_system",
    "check_modelled_conditions",
    "check_modelled_controller",
    "controller_graph",
    "controller_system",
    "controller_torques",
    "held_spans",
    "pi_graph",
    "pi_system",
    "push_schedule",
    "simulate_reference",
    "tip_from_angles",
    "torque_limits",
]

FloatArray = NDArray[np.float64]

FORMULATIONS = ("exact", "pads")
DEFAULT_PAD_STIFFNESS = 1e5  # [N/m]
DEFAULT_RTOL = 1e-12
DEFAULT_ATOL = 1e-14
# The payload's rotational inertia about the tip [kg m^2]: MuJoCo's plant gives its point mass
# this much (vlctrl.arm.model.PAYLOAD_INERTIA, which a test holds this to); not imported, so
# that the reference loads no MuJoCo code.
PAYLOAD_ROTATIONAL_INERTIA = 1e-10


def _theta_names(links: int) -> tuple[str, ...]:
    return tuple(f"theta{i + 1}" for i in range(links))


def _joint_positions(lengths: FloatArray, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Link vectors [m] ``(N, 2)`` and joint positions [m] ``(N+1, 2)`` (row N the tip)."""
    phi = np.cumsum(theta)
    steps = np.stack([lengths * np.cos(phi), lengths * np.sin(phi)], axis=-1)
    positions = np.zeros((lengths.shape[0] + 1, 2))
    np.cumsum(steps, axis=0, out=positions[1:])
    return steps, positions


def tip_from_angles(lengths: ArrayLike, theta: ArrayLike) -> FloatArray:
    """Tip position [m] of the arm at joint angles ``theta`` [rad] (this module's own geometry)."""
    _, positions = _joint_positions(np.asarray(lengths, float), np.asarray(theta, float))
    return positions[-1].copy()


class ArmModuli(ModulusTable):
    r"""The plant's MTF moduli (Table II for N links): CG and tip velocities per joint rate [m/rad].

    Points are the N link CGs and the tip; point P on link k responds to
    joints i <= k with mu_x = -(y_P - y_i), mu_y = x_P - x_i. The rates
    follow by replacing each link vector L_j (cos, sin)(phi_j) with its rate
    Omega_j L_j (-sin, cos)(phi_j), Omega_j = theta_1' + ... + theta_j'. Both
    are generated as straight-line code for the given N: they run in every
    right-hand side, where numpy's per-call overhead would dominate.

    Args:
        lengths: Link lengths [m].
    """

    def __init__(self, lengths: ArrayLike) -> None:
        self.lengths = tuple(float(v) for v in np.asarray(lengths, dtype=float))
        n = len(self.lengths)
        self.states = _theta_names(n)
        # points: CG of link k (fraction 0.5 along it) for k < n, then the tip (end of link n-1)
        self._points = (*((k, 0.5) for k in range(n)), (n - 1, 1.0))
        # ordered point by point, x then y, joint by joint: the order arm_graph makes its MTFs
        entries: list[tuple[int, str, int]] = []
        for point, (link, _) in enumerate(self._points):
            for axis in ("x", "y"):
                for joint in range(link + 1):
                    entries.append((point, axis, joint))
        self.entries = tuple(entries)
        self.size = len(entries)
        self._index = {key: i for i, key in enumerate(entries)}
        self.source = self._generate()
        namespace: dict[str, object] = {"_cos": math.cos, "_sin": math.sin}
        exec(compile(self.source, f"<arm moduli N={n}>", "exec"), namespace)
        self._values: Callable[..., list[float]] = namespace["_values"]  # type: ignore[assignment]
        self._rates: Callable[..., list[float]] = namespace["_rates"]  # type: ignore[assignment]

    def index(self, point: int, joint: int, axis: str) -> int:
        """Table index of the modulus of ``point`` (0..N-1 CGs, N tip) from ``joint``, axis x/y."""
        return self._index[(point, axis, joint)]

    def _generate(self) -> str:
        n = len(self.lengths)
        head = ["    a0 = x[0]"] + [f"    a{j} = a{j - 1} + x[{j}]" for j in range(1, n)]
        head += [f"    c{j} = {self.lengths[j]!r}*_cos(a{j})" for j in range(n)]
        head += [f"    s{j} = {self.lengths[j]!r}*_sin(a{j})" for j in range(n)]

        def body(vx: str, vy: str) -> list[str]:
            # (x, y) of P minus joint i, as sums of (fractions of) link vectors j = i .. link
            out = []
            for point, axis, joint in self.entries:
                link, fraction = self._points[point]
                last = "" if fraction == 1.0 else f"{fraction!r}*"
                if axis == "x":  # mu_x = -(y_P - y_i)
                    terms = [f"{vy}{j}" for j in range(joint, link)] + [f"{last}{vy}{link}"]
                    out.append(f"-({' + '.join(terms)})")
                else:  # mu_y = x_P - x_i
                    terms = [f"{vx}{j}" for j in range(joint, link)] + [f"{last}{vx}{link}"]
                    out.append(" + ".join(terms))
            return out

        values = ["def _values(x):", *head, f"    return [{', '.join(body('c', 's'))}]"]
        rates = ["def _rates(x, xd):", *head]
        rates += ["    w0 = xd[0]"] + [f"    w{j} = w{j - 1} + xd[{j}]" for j in range(1, n)]
        rates += [f"    dc{j} = -w{j}*s{j}" for j in range(n)]
        rates += [f"    ds{j} = w{j}*c{j}" for j in range(n)]
        rates.append(f"    return [{', '.join(body('dc', 'ds'))}]")
        return "\n".join(values) + "\n\n" + "\n".join(rates) + "\n"

    def values(self, x: Sequence[float]) -> list[float]:
        return self._values(x)

    def rates(self, x: Sequence[float], xdot: Sequence[float]) -> list[float]:
        return self._rates(x, xdot)


@dataclass(frozen=True)
class _PadSettings:
    stiffness: float
    damping: float | None


def arm_graph(
    arm: ArmParams,
    formulation: str = "exact",
    *,
    pad_stiffness: float = DEFAULT_PAD_STIFFNESS,
    pad_damping: float | None = None,
    payload_kg: float = 0.0,
    payload_inertia: float = PAYLOAD_ROTATIONAL_INERTIA,
) -> BondGraph:
    """The bond graph of the planar N-link arm (Fig. 2 generalised), with a payload and a push.

    Args:
        arm: Physical parameters (the same object the MJCF is rendered from).
        formulation: ``"exact"`` (no pads) or ``"pads"``.
        pad_stiffness: Translational pad stiffness K [N/m] (pads only).
            Rotational pads get K J/m [N*m/rad], the same natural frequency.
        pad_damping: Translational pad damping [N*s/m]; None for critical
            damping of each link mass, 2 sqrt(K m). Rotational pads get it
            scaled by J/m likewise.
        payload_kg: A point mass rigidly fixed at the tip [kg] (0: none). It
            is an I of that mass on each of the tip's velocity 1-junctions
            ``v_tip_x``/``v_tip_y``, as Fig. 2 puts each link's mass on its CG
            velocity junctions (with its weight, an Se of -m g on ``v_tip_y``,
            in the vertical plane); with pads it hangs from them through a pad
            of its own, as the CG masses do. Its rotational inertia turns at
            link N's rate, so it is added to ``J{N}``.
        payload_inertia: The payload's rotational inertia about the tip
            [kg m^2] (only with a payload).

    The push is the effort source ``load_x``/``load_y`` on the tip's velocity
    junctions, inputs ``push_x``/``push_y`` [N] (zero: the free tip); the
    graph's inputs are ``tau1`` .. ``tauN`` [N m], then those two.

    Element names: joints ``tau{i}``, ``joint{i}``, ``armature{i}``,
    ``damping{i}`` and integrator ``theta{i}``; link k's ``cg{k}_x``/``cg{k}_y``
    (summing 0-junctions), ``v_cg{k}_x``/``v_cg{k}_y`` (velocity 1-junctions),
    ``m{k}_x``/``m{k}_y`` (mass), ``gravity{k}``, ``rot{k}``, ``w{k}``, ``J{k}``,
    MTFs ``mu_cg{k}_x_{i}``; the tip's ``tip_x``, ``v_tip_x``, ``load_x`` and
    integrators ``x_tip``, ``y_tip``; the payload's ``payload_x``/``payload_y``
    and ``gravity_payload`` (with pads, on ``v_payload_x``/``v_payload_y``
    behind the 0-junctions ``payload_mount_x``/``payload_mount_y``); pads
    ``pad_*``. Indices are 1-based.
    """
    if formulation not in FORMULATIONS:
        raise ConfigError(
            f"formulation must be one of {', '.join(FORMULATIONS)}, got {formulation!r}"
        )
    pads = None
    if formulation == "pads":
        if not (math.isfinite(pad_stiffness) and pad_stiffness > 0):
            raise ConfigError(f"pad stiffness must be positive, got {pad_stiffness!r}")
        if pad_damping is not None and not (math.isfinite(pad_damping) and pad_damping >= 0):
            raise ConfigError(f"pad damping must be non-negative, got {pad_damping!r}")
        pads = _PadSettings(pad_stiffness, pad_damping)
    for name, value in (("payload_kg", payload_kg), ("payload_inertia", payload_inertia)):
        if not (math.isfinite(value) and value >= 0):
            raise ConfigError(f"{name} must be finite and non-negative, got {value!r}")
    n = arm.links
    table = ArmModuli(arm.lengths)
    g = BondGraph(f"planar{n}-{formulation}")
    for i in range(1, n + 1):
        g.se(f"tau{i}", input=f"tau{i}")
        g.one(f"joint{i}")
        g.inertia(f"armature{i}", arm.joint_inertia)
        g.resistance(f"damping{i}", arm.joint_damping)
        g.connect(f"tau{i}", f"joint{i}")
        g.connect(f"joint{i}", f"armature{i}")
        g.connect(f"joint{i}", f"damping{i}")
        g.integrate_flow(f"theta{i}", f"joint{i}")
    rod = list(arm.rod_inertias)
    if payload_kg > 0:
        rod[-1] += payload_inertia  # a body rigidly on link N turns at link N's rate
    for k in range(1, n + 1):
        mass = arm.masses[k - 1]
        for axis in ("x", "y"):
            point = f"cg{k}_{axis}"
            g.zero(point)
            for i in range(1, k + 1):
                mtf = g.mtf(f"mu_{point}_{i}", Modulus(table, table.index(k - 1, i - 1, axis)))
                g.connect(f"joint{i}", mtf)
                g.connect(mtf, point)
            _inertia_point(g, point, f"v_{point}", f"m{k}_{axis}", mass, pads, mass)
            if axis == "y" and arm.plane == "vertical":
                g.se(f"gravity{k}", -mass * arm.gravity)
                g.connect(f"gravity{k}", f"v_{point}")
        g.zero(f"rot{k}")
        for i in range(1, k + 1):
            g.connect(f"joint{i}", f"rot{k}")
        _inertia_point(g, f"rot{k}", f"w{k}", f"J{k}", rod[k - 1], pads, mass)
    for axis in ("x", "y"):
        point = f"tip_{axis}"
        g.zero(point)
        for i in range(1, n + 1):
            mtf = g.mtf(f"mu_{point}_{i}", Modulus(table, table.index(n, i - 1, axis)))
            g.connect(f"joint{i}", mtf)
            g.connect(mtf, point)
        velocity = g.one(f"v_{point}")  # the tip's velocity, J(q) q' (Xtip_act' in Fig. 2)
        g.connect(point, velocity)
        g.se(f"load_{axis}", input=f"push_{axis}")  # the push; zero: the free tip
        g.connect(f"load_{axis}", velocity)
        g.integrate_flow(f"{axis}_tip", velocity)
        if payload_kg > 0:
            _payload(g, arm, axis, velocity, payload_kg, pads)
    return g


def _payload(
    g: BondGraph,
    arm: ArmParams,
    axis: str,
    velocity: str,
    mass: float,
    pads: _PadSettings | None,
) -> None:
    """The payload's mass [kg] on the tip's velocity junction (exact), or behind a pad (pads)."""
    if pads is None:
        g.connect(velocity, g.inertia(f"payload_{axis}", mass))
        carrier = velocity
    else:
        mount = g.zero(f"payload_mount_{axis}")
        g.connect(velocity, mount)
        carrier = f"v_payload_{axis}"
        _inertia_point(g, mount, carrier, f"payload_{axis}", mass, pads, mass)
    if axis == "y" and arm.plane == "vertical":
        g.se("gravity_payload", -mass * arm.gravity)
        g.connect("gravity_payload", carrier)


def _inertia_point(
    g: BondGraph,
    summing: str,
    velocity: str,
    inertia: str,
    value: float,
    pads: _PadSettings | None,
    link_mass: float,
) -> None:
    """An I on its own velocity 1-junction fed by ``summing``, through a soft pad if asked."""
    g.one(velocity)
    g.inertia(inertia, value)
    g.connect(summing, velocity)
    g.connect(velocity, inertia)
    if pads is None:
        return
    # translational pads have stiffness K; rotational ones K*J/m, the same natural frequency
    ratio = value / link_mass
    stiffness = pads.stiffness * ratio
    damping = (
        2.0 * math.sqrt(pads.stiffness * link_mass) * ratio
        if pads.damping is None
        else pads.damping * ratio
    )
    pad = g.one(f"pad_{inertia}")
    g.connect(summing, pad)
    g.connect(pad, g.compliance(f"pad_C_{inertia}", 1.0 / stiffness))
    g.connect(pad, g.resistance(f"pad_R_{inertia}", damping))


def arm_system(
    arm: ArmParams,
    formulation: str = "exact",
    *,
    pad_stiffness: float = DEFAULT_PAD_STIFFNESS,
    pad_damping: float | None = None,
    payload_kg: float = 0.0,
    payload_inertia: float = PAYLOAD_ROTATIONAL_INERTIA,
) -> System:
    """The compiled arm (`arm_graph`): SCAP, equations (the I-field for ``exact``), code."""
    graph = arm_graph(
        arm,
        formulation,
        pad_stiffness=pad_stiffness,
        pad_damping=pad_damping,
        payload_kg=payload_kg,
        payload_inertia=payload_inertia,
    )
    return compile_graph(graph, ifield=formulation == "exact")


# ---------------------------------------------------------------------------
# The controller of Fig. 8


class VirtualArmModuli(ModulusTable):
    r"""The controller's MTF moduli: chain-rule rates of the virtual angles and eq. (18).

    The virtual arm's first link runs from the base to joint ``split``, the
    second from there to the tip; psi_a is each one's absolute angle, and
    phi1 = psi1, phi2 = psi2 - psi1 (the paper's theta1 and theta2 + zeta1 for
    three links). A joint i inside a virtual link's run turns it at rate
    w . (p_end - p_i) / |w|^2 (w the link's vector); joints before the run turn
    it at rate 1. Entries: the ``lever`` rates listed in `levers`, then
    mu13, mu13 - mu15, mu14, mu14 - mu16 with

        mu13 = -Lv1 sin(phi1) - Lv2 sin(phi1 + phi2)    mu15 = -Lv1 sin(phi1)
        mu14 =  Lv1 cos(phi1) + Lv2 cos(phi1 + phi2)    mu16 =  Lv1 cos(phi1)

    Args:
        lengths: Real link lengths [m].
        split: Real links in the first virtual link (1: the paper's real-virtual arm).
    """

    def __init__(self, lengths: ArrayLike, split: int = 1) -> None:
        self.lengths = tuple(float(v) for v in np.asarray(lengths, dtype=float))
        n = len(self.lengths)
        if not 1 <= split <= n - 1:
            raise ConfigError(f"split must be in 1..{n - 1} for {n} links, got {split}")
        self.split = split
        self.states = _theta_names(n)
        # (virtual joint a, real joint i, kind): "lever" = rate inside a run,
        # "one-minus" = 1 - first run's lever (joints inside run 1 seen by phi2)
        levers: list[tuple[int, int, str]] = []
        for i in range(1, split):
            levers.append((0, i, "lever"))
        for i in range(1, split):
            levers.append((1, i, "one-minus"))
        for i in range(split + 1, n):
            levers.append((1, i, "lever"))
        self.levers = tuple(levers)
        self.size = len(levers) + 4

    def values(self, x: Sequence[float]) -> list[float]:
        n, split = len(self.lengths), self.split
        px, py, phi = [0.0], [0.0], 0.0
        for length, theta in zip(self.lengths, x, strict=True):
            phi += theta
            px.append(px[-1] + length * math.cos(phi))
            py.append(py[-1] + length * math.sin(phi))

        def run_rate(start: int, stop: int, i: int) -> float:
            wx, wy = px[stop] - px[start], py[stop] - py[start]
            return ((px[stop] - px[i]) * wx + (py[stop] - py[i]) * wy) / (wx * wx + wy * wy)

        out: list[float] = []
        for a, i, kind in self.levers:
            if kind == "one-minus":
                out.append(1.0 - run_rate(0, split, i))
            else:
                out.append(run_rate(0, split, i) if a == 0 else run_rate(split, n, i))
        w1 = (px[split], py[split])
        w2 = (px[n] - px[split], py[n] - py[split])
        lv1, lv2 = math.hypot(*w1), math.hypot(*w2)
        psi1, psi2 = math.atan2(w1[1], w1[0]), math.atan2(w2[1], w2[0])
        phi1, phi2 = psi1, psi2 - psi1
        mu13 = -lv1 * math.sin(phi1) - lv2 * math.sin(phi1 + phi2)  # eq. (18a)
        mu14 = lv1 * math.cos(phi1) + lv2 * math.cos(phi1 + phi2)  # eq. (18b)
        mu15 = -lv1 * math.sin(phi1)  # eq. (18c)
        mu16 = lv1 * math.cos(phi1)  # eq. (18d)
        out.extend((mu13, mu13 - mu15, mu14, mu14 - mu16))
        return out


def controller_graph(lengths: ArrayLike, split: int = 1) -> BondGraph:
    """The virtual-link controller of Fig. 8 for an N-link arm, as a bond graph.

    Inputs: ``qd{i}`` (measured joint rates [rad/s], flow sources ``rate{i}``),
    ``Fx``, ``Fy`` (the PI output [N], effort sources at the virtual tip).
    States: ``theta{i}`` (integrators on the joint junctions; set them to the
    measured angles). The torque on joint i is minus the effort on ``rate{i}``'s
    bond (`controller_torques`).
    """
    lengths_ = np.asarray(lengths, dtype=float)
    n = lengths_.shape[0]
    table = VirtualArmModuli(lengths_, split)
    g = BondGraph(f"virtual-link-{n}")
    for i in range(1, n + 1):
        g.sf(f"rate{i}", input=f"qd{i}")
        g.one(f"joint{i}")
        g.connect(f"rate{i}", f"joint{i}")
        g.integrate_flow(f"theta{i}", f"joint{i}")
    for a in (1, 2):
        g.zero(f"phi{a}")
        g.one(f"vjoint{a}")
    # joints that turn a virtual link rigidly enter its angle with modulus 1
    g.connect("joint1", "phi1")
    g.connect(f"joint{split + 1}", "phi2")
    for k, (a, i, _kind) in enumerate(table.levers):
        zeta = g.one(f"zeta{k + 1}")
        mtf = g.mtf(f"mu_zeta{k + 1}", Modulus(table, k))
        g.connect(f"joint{i + 1}", mtf)
        g.connect(mtf, zeta)
        g.connect(zeta, f"phi{a + 1}")
    for a in (1, 2):
        g.connect(f"phi{a}", f"vjoint{a}")
    base = len(table.levers)
    for axis, moduli in (("x", ("mu13", "mu13_mu15")), ("y", ("mu14", "mu14_mu16"))):
        tip = g.zero(f"vtip_{axis}")
        for a, name in enumerate(moduli, start=1):
            index = base + (0 if axis == "x" else 2) + (a - 1)
            g.mtf(name, Modulus(table, index))
            g.connect(f"vjoint{a}", name)
            g.connect(name, tip)
        g.one(f"force_{axis}")
        g.se(f"F{axis}", input=f"F{axis}")
        g.connect(tip, f"force_{axis}")
        g.connect(f"F{axis}", f"force_{axis}")
    return g


def controller_system(lengths: ArrayLike, split: int = 1) -> System:
    """The compiled controller graph."""
    return compile_graph(controller_graph(lengths, split))


def controller_torques(system: System, q: ArrayLike, qd: ArrayLike, force: ArrayLike) -> FloatArray:
    """Joint torques [N*m] of the controller graph at angles ``q``, rates ``qd``, tip force [N]."""
    return _TorqueReader(system)(q, qd, force)


class _TorqueReader:
    """Evaluates the controller graph with the bond indices looked up once."""

    def __init__(self, system: System) -> None:
        self.system = system
        names = system.input_names
        self.n = sum(name.startswith("qd") for name in names)
        self._rate_inputs = [names.index(f"qd{i + 1}") for i in range(self.n)]
        self._force_inputs = [names.index("Fx"), names.index("Fy")]
        self._bonds = [system.graph.bonds_of(f"rate{i + 1}")[0].index for i in range(self.n)]

    def __call__(self, q: ArrayLike, qd: ArrayLike, force: ArrayLike) -> FloatArray:
        u = np.empty(len(self.system.input_names))
        u[self._rate_inputs] = np.asarray(qd, dtype=float)
        u[self._force_inputs] = np.asarray(force, dtype=float)
        values = self.system.bond_values(np.asarray(q, dtype=float), u)
        return -values.effort[self._bonds]


def pi_graph(kp: float, ki: float) -> BondGraph:
    r"""The PI of Fig. 8 in continuous time, as a bond graph: Kp + Ki/s as an impedance.

    Per axis a (x, y): the flow sources ``v_ref_a`` (input ``vref_a``, the
    reference tip velocity [m/s]) and ``v_tip_a`` (input ``vtip_a``, the
    plant's tip flow [m/s], through the 1-junction ``tip_a``) meet at the
    0-junction ``error_sum_a``, whose third bond carries the error
    e = v_ref - v_tip to the 1-junction ``error_a``. On it sit the C
    ``integral_a`` of compliance 1/Ki [m/N] and the R ``proportional_a`` of
    resistance Kp [N s/m]: the C in integral causality is Fig. 8's integrator
    (its displacement, state ``q:integral_a``, is the integral of e [m], and
    its effort Ki times it), the R the proportional path, and the common
    effort of ``error_sum_a`` is the PI output F_a = Kp e + Ki \int e dt [N]
    (`PIReader`). With Ki = 0 there is no integrator and no C.

    Args:
        kp: Proportional gain Kp [N s/m] (>= 0).
        ki: Integral gain Ki [N/m] (>= 0).
    """
    for name, value in (("kp", kp), ("ki", ki)):
        if not (math.isfinite(value) and value >= 0):
            raise ConfigError(f"PI gain {name} must be finite and non-negative, got {value!r}")
    g = BondGraph("pi")
    for axis in ("x", "y"):
        g.sf(f"v_ref_{axis}", input=f"vref_{axis}")
        g.sf(f"v_tip_{axis}", input=f"vtip_{axis}")
        g.zero(f"error_sum_{axis}")
        g.one(f"tip_{axis}")
        g.one(f"error_{axis}")
        g.connect(f"v_ref_{axis}", f"error_sum_{axis}")
        g.connect(f"v_tip_{axis}", f"tip_{axis}")
        g.connect(f"error_sum_{axis}", f"tip_{axis}")
        g.connect(f"error_sum_{axis}", f"error_{axis}")
        if ki > 0:
            g.connect(f"error_{axis}", g.compliance(f"integral_{axis}", 1.0 / ki))
        g.connect(f"error_{axis}", g.resistance(f"proportional_{axis}", kp))
    return g


def pi_system(kp: float, ki: float) -> System:
    """The compiled PI graph (`pi_graph`); its states are the integrals ``q:integral_x/y`` [m]."""
    return compile_graph(pi_graph(kp, ki))


class PIReader:
    """Evaluates the PI graph: force and integral rates from the integrals and the velocities.

    Args:
        system: The compiled `pi_graph`.

    Attributes:
        n_states: The graph's integrator states: 2, or 0 with Ki = 0.
    """

    def __init__(self, system: System) -> None:
        self.system = system
        graph, names = system.graph, system.input_names
        self.n_states = len(system.state_names)
        self._inputs = [names.index(f"{kind}_{axis}") for kind in ("vref", "vtip") for axis in "xy"]
        self._force_bonds = [
            _bond_between(graph, f"error_sum_{axis}", f"error_{axis}") for axis in "xy"
        ]
        # the integrators' rates, in state order: the flow into each C
        self._rate_bonds = [
            graph.bonds_of(name.removeprefix("q:"))[0].index for name in system.state_names
        ]

    def __call__(
        self, integral: ArrayLike, v_ref: ArrayLike, v_tip: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """(F [N] ``(2,)``, integral rates [m/s]) at the integrals [m] and velocities [m/s]."""
        u = np.empty(4)
        u[self._inputs] = np.concatenate([np.asarray(v_ref, float), np.asarray(v_tip, float)])
        values = self.system.bond_values(np.asarray(integral, dtype=float), u)
        return values.effort[self._force_bonds], values.flow[self._rate_bonds]


def _bond_between(graph: BondGraph, tail: str, head: str) -> int:
    (bond,) = [b for b in graph.bonds_of(tail) if b.head == head]
    return bond.index


# ---------------------------------------------------------------------------
# The reference run


@dataclass(frozen=True)
class ReferenceResult:
    """A reference run, sampled at the control steps like `vlctrl.sim.loop.Recording`.

    Row k holds the state at t[k] = k dt and the torque of the law at that
    state: held over [t[k], t[k] + dt] by the digital PI, the instantaneous
    torque of the continuous one.

    Attributes:
        t: Times [s], ``(K,)``.
        q: Joint angles [rad], ``(K, N)``.
        qd: Joint rates [rad/s], ``(K, N)``.
        tip: Tip position [m], ``(K, 2)`` (the integrated tip velocity, Xtip_act/Ytip_act).
        tau: Joint torques [N*m], ``(K, N)``.
        wall_time_s: Wall-clock time of the integration [s].
        formulation: ``"exact"`` or ``"pads"``.
        controller: True for the closed loop, False for free motion.
        settings: The solver settings used.
        nfev: Right-hand-side evaluations in total.
        pad_stiffness: [N/m] (None for exact).
        pad_damping: [N*s/m] as given (None: critical).
        pi: The PI that ran, ``"tustin"`` or ``"continuous"`` (None: free motion).
        integral: The PI's integral of the tip-velocity error at t[k] [m],
            ``(K, 2)`` (None: free motion): the digital PI's running sum, or
            the continuous PI graph's C displacements.
        tip_force: The push held over [t[k], t[k] + dt] [N], ``(K, 2)``
            (zeros: none; `push_schedule`).
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    tip: FloatArray
    tau: FloatArray
    wall_time_s: float
    formulation: str
    controller: bool
    settings: SolverSettings
    nfev: int
    pad_stiffness: float | None = None
    pad_damping: float | None = None
    pi: str | None = None
    integral: FloatArray | None = None
    tip_force: FloatArray | None = None


class _ContinuousLoop:
    r"""The closed loop of Figs. 2 and 8 in continuous time: one ODE, no sampling, no hold.

    Its state is the plant graph's states followed by the PI graph's
    integrals. At every evaluation of the right-hand side at (t, x): the
    plant's flows give the joint rates and the tip flows v_tip (the graph's
    own, ``v_tip_x``/``v_tip_y``); the PI graph gives F from v_ref(t) - v_tip
    and its integrals, and the integrals' rates; the controller graph turns
    F into joint torques at the plant's angles and rates, saturated at the
    torque limits; the plant graph gives its state derivative under those
    torques and the push. The three graphs are coupled by signals (measured
    rates and tip flows in, torques out), as Fig. 8 draws its PI block
    between the tip measurement and the virtual tip's effort sources.
    """

    def __init__(
        self,
        plant: System,
        pi: PIReader,
        torques: _TorqueReader,
        reference: Trajectory,
        limits: FloatArray,
    ) -> None:
        self.plant, self.pi, self.torques, self.reference = plant, pi, torques, reference
        self.limits = limits
        graph, names, n = plant.graph, plant.state_names, torques.n
        self.size = len(names)
        self.theta = [names.index(f"theta{i + 1}") for i in range(n)]
        self.joint_bonds = [graph.bonds_of(f"armature{i + 1}")[0].index for i in range(n)]
        self.tip_bonds = [graph.bonds_of(f"load_{axis}")[0].index for axis in ("x", "y")]
        self.torque_inputs = [plant.input_names.index(f"tau{i + 1}") for i in range(n)]
        self.push_inputs = [plant.input_names.index(f"push_{axis}") for axis in ("x", "y")]
        self._u = np.zeros(len(plant.input_names))

    def law(self, t: float, y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(joint rates [rad/s], torques [N m], F [N], integral rates [m/s]) at (t, y)."""
        x, integral = y[: self.size], y[self.size :]
        flows = self.plant.flows(x)
        rates = flows[self.joint_bonds]
        force, integral_rates = self.pi(integral, self.reference.velocity(t), flows[self.tip_bonds])
        tau = np.clip(self.torques(x[self.theta], rates, force), -self.limits, self.limits)
        return rates, tau, force, integral_rates

    def rhs(self, t: float, y: FloatArray) -> FloatArray:
        """dy/dt: the law evaluated at this very (t, y), then the plant under its torques."""
        _, tau, _, integral_rates = self.law(t, y)
        self._u[self.torque_inputs] = tau
        return np.concatenate([self.plant.derivative(y[: self.size], self._u), integral_rates])

    def run(
        self, x0: FloatArray, t_grid: FloatArray, settings: SolverSettings, tip_force: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, int]:
        """Integrate from plant state ``x0`` with zero integrals over ``t_grid``.

        One solve, or one per span of a constant push (``tip_force`` ``(K, 2)``
        [N], held over each control step): the solver restarts where the push
        switches, so that it never steps across the jump.

        Returns the plant states ``(K, n_x)``, joint rates and torques ``(K, N)``
        and integrals ``(K, 2)`` [m] at the grid times, and the evaluations used.
        """
        y0 = np.concatenate([x0, np.zeros(self.pi.n_states)])
        steps, links = t_grid.shape[0], len(self.theta)
        ys = np.empty((steps, y0.shape[0]))
        ys[0] = y0
        nfev = 0
        for a, b in held_spans(tip_force):
            self._u[self.push_inputs] = tip_force[a]
            run = integrate_rhs(
                self.rhs,
                ys[a],
                (float(t_grid[a]), float(t_grid[b])),
                settings,
                t_eval=t_grid[a : b + 1],
                label=f"{self.plant.graph.name} + Fig. 8 (continuous PI)",
            )
            ys[a : b + 1], nfev = run.x, nfev + run.nfev
        rates, tau = np.empty((steps, links)), np.empty((steps, links))
        for k in range(steps):
            rates[k], tau[k], _, _ = self.law(float(t_grid[k]), ys[k])
        integral = np.zeros((steps, 2))
        if self.pi.n_states:
            integral[:] = ys[:, self.size :]
        return ys[:, : self.size], rates, tau, integral, nfev


def held_spans(held: ArrayLike) -> list[tuple[int, int]]:
    """The grid spans over which a held input is constant, ``[(a, b), ...]`` with a < b.

    ``held[k]`` acts over [t_k, t_{k+1}); span (a, b) is [t_a, t_b], over
    which ``held[a]`` acts, ending where the input next changes (or at the
    last grid point). One span for a constant input; none for one point.
    """
    rows = np.asarray(held, dtype=float)
    steps = rows.shape[0]
    cuts = [0, *(k for k in range(1, steps - 1) if np.any(rows[k] != rows[k - 1])), steps - 1]
    return [(a, b) for a, b in itertools.pairwise(cuts) if b > a]


def push_schedule(conditions: Conditions, t: ArrayLike) -> FloatArray:
    """The push [N] held over each control step [t_k, t_k + dt), ``(K, 2)``.

    (Fx, Fy) on the steps with t0 <= t_k < t1 (``tip_force_window_s``), zero
    on the others: the push switches at the control steps, as MuJoCo's loop
    switches its xfrc_applied (`vlctrl.sim.loop.ArmSet`).
    """
    times = np.asarray(t, dtype=float)
    out = np.zeros((times.shape[0], 2))
    if conditions.pushes:
        start, end = conditions.tip_force_window_s
        out[(start <= times) & (times < end)] = conditions.tip_force_n
    return out


def torque_limits(conditions: Conditions, links: int) -> FloatArray:
    """Per-joint actuator saturation [N m], ``(N,)``: the limit, or infinite where there is none."""
    limits = conditions.torque_limit_nm
    return np.full(links, np.inf) if not limits else np.broadcast_to(limits, (links,)).copy()


def check_modelled_controller(scenario: Scenario) -> None:
    """ConfigError unless ``scenario``'s controller is the one the reference models (Fig. 8)."""
    if scenario.controller.name != "virtual-link":
        raise ConfigError(
            f"the bond-graph reference models the virtual-link controller (Fig. 8) only, not "
            f"{scenario.controller.name!r}; validate the arm with --controller none (free motion)"
        )


def check_modelled_conditions(scenario: Scenario, *, controller: bool = True) -> None:
    """ConfigError naming the first of ``scenario``'s conditions the reference does not model.

    Modelled: the payload, the push, the torque limits, the delay (with the
    digital PI; the scenario refuses it with the continuous one) and the
    speed. Refused: joint friction (MuJoCo's frictionloss is a regularised
    constraint, not ideal Coulomb friction: an ideal Coulomb element here
    would measure that softening, not an error of either model; see
    docs/validation.md) and, in the closed loop, sensor noise (the
    comparison would need MuJoCo's own samples, replayed step by step).
    In free motion there is no controller, so noise, delay and limits change
    nothing on either side.
    """
    conditions = scenario.conditions
    if conditions.friction_nm > 0:
        raise ConfigError(
            "the bond-graph reference does not model friction_nm: MuJoCo's frictionloss is a "
            "soft (regularised) constraint, not ideal Coulomb friction, so the comparison "
            "would measure MuJoCo's softening, not either model's error"
        )
    if controller and conditions.noisy:
        raise ConfigError(
            "the bond-graph reference does not model sensor noise (noise_q_rad, "
            "noise_qd_rad_s): it would have to replay MuJoCo's own samples step by step"
        )


def _reference_trajectory(scenario: Scenario, start_tip: FloatArray) -> Trajectory:
    """The scenario's tip reference from ``start_tip`` [m], at its speed (``speed_rad_s``)."""
    params = dict(scenario.trajectory.params)
    speed = scenario.conditions.speed_rad_s
    if speed is not None:
        params.update(speed_parameters(scenario.trajectory.name, speed))
    return make_trajectory(scenario.trajectory.name, params, start_tip)


def simulate_reference(
    scenario: Scenario,
    *,
    formulation: str = "exact",
    controller: bool = True,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    pad_stiffness: float = DEFAULT_PAD_STIFFNESS,
    pad_damping: float | None = None,
    method: str = "LSODA",
) -> ReferenceResult:
    """Run ``scenario`` on the bond-graph reference.

    The scenario's conditions (`vlctrl.scenario.specs.Conditions`) that the
    reference models: ``payload_kg`` (the payload's I on the tip's velocity
    junctions, `arm_graph`), ``tip_force_n`` over ``tip_force_window_s``
    (the tip's effort sources, held over each control step with
    t0 <= t_k < t1, `push_schedule`), ``torque_limit_nm`` (the torque Se
    saturated: the held torque with the digital PI, the instantaneous one
    with the continuous PI), ``delay_steps`` (the digital controller at t_k
    sees the reference's own state at t_{k-K}, the initial state before
    that) and ``speed_rad_s`` (the reference trajectory's rate). The others
    are refused (`check_modelled_conditions`).

    Args:
        scenario: Arm, trajectory, controller gains and split, dt and duration,
            conditions (the integrator and substeps settings are MuJoCo's and
            unused).
        formulation: ``"exact"`` (I-field) or ``"pads"`` (soft pads).
        controller: True: the virtual-link controller (Fig. 8) with the
            scenario's PI (``controller.pi``: ``"tustin"``, a zero-order hold
            at dt; ``"continuous"``, the PI graph integrated with the plant in
            one solve); False: free motion with zero torque.
        rtol, atol: Solver tolerances (atol in each state's unit: kg m^2/s, rad, m).
        pad_stiffness, pad_damping: See `arm_graph` (pads only).
        method: ``LSODA`` (default: it switches to BDF where the stiff pads
            need it, and runs non-stiff methods elsewhere), ``Radau`` or ``BDF``.

    Returns:
        The states at the control steps t_k = k dt, k = 0 .. steps-1.

    Raises:
        ConfigError: a controller other than the virtual-link one, a condition
            the reference does not model, or a bad formulation, tolerance or
            pad setting.
        BondGraphError: the solver failed.
    """
    settings = SolverSettings(method=method, rtol=rtol, atol=atol)
    arm, conditions = scenario.arm, scenario.conditions
    n = arm.links
    dt, steps = scenario.sim.dt, scenario.sim.steps
    if controller:
        check_modelled_controller(scenario)
    check_modelled_conditions(scenario, controller=controller)
    plant = arm_system(
        arm,
        formulation,
        pad_stiffness=pad_stiffness,
        pad_damping=pad_damping,
        payload_kg=conditions.payload_kg,
    )
    names = plant.state_names
    theta_idx = np.array([names.index(f"theta{i + 1}") for i in range(n)])
    tip_idx = np.array([names.index("x_tip"), names.index("y_tip")])
    joint_bonds = np.array([plant.graph.bonds_of(f"armature{i + 1}")[0].index for i in range(n)])
    tip_bonds = np.array([plant.graph.bonds_of(f"load_{axis}")[0].index for axis in ("x", "y")])
    torque_inputs = np.array([plant.input_names.index(f"tau{i + 1}") for i in range(n)])
    push_inputs = np.array([plant.input_names.index(f"push_{axis}") for axis in ("x", "y")])
    initial = np.asarray(arm.initial_angles, dtype=float)
    start_tip = tip_from_angles(arm.lengths, initial)
    values = {f"theta{i + 1}": float(initial[i]) for i in range(n)}
    values.update({"x_tip": float(start_tip[0]), "y_tip": float(start_tip[1])})
    x = plant.state_from(values)
    t_grid = np.arange(steps, dtype=float) * dt
    tip_force = push_schedule(conditions, t_grid)
    limits = torque_limits(conditions, n)
    tau = np.zeros((steps, n))
    u = np.zeros(len(plant.input_names))
    jacobian = JacobianCache(plant, settings.jacobian_every)
    start = time.perf_counter()
    nfev = 0
    integral: FloatArray | None
    if not controller:
        states = np.empty((steps, len(names)))
        states[0] = x
        for a, b in held_spans(tip_force):
            u[push_inputs] = tip_force[a]
            span = (float(t_grid[a]), float(t_grid[b]))
            run = integrate(plant, states[a], span, u, settings, t_eval=t_grid[a : b + 1])
            states[a : b + 1], nfev = run.x, nfev + run.nfev
    else:
        spec = scenario.controller
        reference = _reference_trajectory(scenario, start_tip)
        check_reachable(reference, arm.lengths, scenario.sim.duration, dt)
        torques = _TorqueReader(controller_system(arm.lengths, spec.resolved_split(n)))
        if spec.pi == "continuous":
            pi_reader = PIReader(pi_system(spec.gains.kp, spec.gains.ki))
            loop = _ContinuousLoop(plant, pi_reader, torques, reference, limits)
            states, rates, tau, integral, nfev = loop.run(x, t_grid, settings, tip_force)
        else:
            v_ref = np.asarray(reference.velocity(t_grid), dtype=float).reshape(steps, 2)
            pi = DiscretePI.from_gains(spec.gains.kp, spec.gains.ki, dt)
            delay = conditions.delay_steps
            states = np.empty((steps, len(names)))
            rates = np.empty((steps, n))
            tip_velocity = np.empty((steps, 2))
            integral = np.zeros((steps, 2))
            for k in range(steps):
                states[k] = x
                flows = plant.flows(x)
                rates[k], tip_velocity[k] = flows[joint_bonds], flows[tip_bonds]
                seen = max(k - delay, 0)  # what the controller sees: the state K steps back
                tip_velocity_error = v_ref[k] - tip_velocity[seen]
                force = pi.output(tip_velocity_error, integral[k])
                if k + 1 < steps:
                    integral[k + 1] = integral[k] + dt * tip_velocity_error
                commanded = torques(states[seen, theta_idx], rates[seen], force)
                tau[k] = np.clip(commanded, -limits, limits)  # the actuators' saturation
                u[torque_inputs], u[push_inputs] = tau[k], tip_force[k]
                t_k = float(t_grid[k])
                step = integrate(plant, x, (t_k, t_k + dt), u, settings, jacobian=jacobian)
                x, nfev = step.x[-1], nfev + step.nfev
    if not controller:
        rates = np.array([plant.flows(row)[joint_bonds] for row in states])
        integral = None
    wall = time.perf_counter() - start
    return ReferenceResult(
        t=t_grid,
        q=states[:, theta_idx],
        qd=rates,
        tip=states[:, tip_idx],
        tau=tau,
        wall_time_s=wall,
        formulation=formulation,
        controller=controller,
        settings=settings,
        nfev=nfev + jacobian.evaluations,
        pad_stiffness=pad_stiffness if formulation == "pads" else None,
        pad_damping=pad_damping if formulation == "pads" else None,
        pi=scenario.controller.pi if controller else None,
        integral=integral,
        tip_force=tip_force,
    )
