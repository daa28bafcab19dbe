"""What a run depends on, as frozen dataclasses that check themselves when they are built.

These are the leaves of vlctrl's import graph: they import nothing of vlctrl
but the errors and the paper's numbers. Every spec validates its own fields in
``__post_init__`` and raises a one-line `ConfigError` naming the field, so a
directly built ``ArmParams(plane="sideways")`` is refused exactly as the same
value in a scenario file is. What needs the registries (is this controller or
trajectory name known?) is checked one level up, by `vlctrl.scenario.loading`.

Sequences are stored as tuples of floats, so a spec built from lists compares
equal to one read back from its TOML.
"""

from __future__ import annotations

import math
import unicodedata
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from vlctrl.errors import ConfigError
from vlctrl.scenario import paper
from vlctrl.scenario.spelling import example

__all__ = [
    "INTEGRATORS",
    "LIMITS",
    "MAX_LINKS",
    "MAX_STEPS",
    "MAX_SUBSTEPS",
    "PIS",
    "PLANES",
    "REDUCTIONS",
    "ArmParams",
    "Conditions",
    "ControllerSpec",
    "Gains",
    "Scenario",
    "SimParams",
    "TrajectorySpec",
    "at_most",
    "check_length",
    "check_links",
    "check_mass",
    "default_initial_angles",
    "finite",
    "format_bytes",
    "is_finite_number",
    "non_negative",
    "plain_value",
    "positive",
    "recording_bytes",
    "text",
]

PLANES = ("horizontal", "vertical")
INTEGRATORS = ("euler", "implicitfast", "implicit", "rk4")
REDUCTIONS = ("real-virtual", "virtual-virtual")
PIS = ("tustin", "continuous")

# Upper bounds of the arm's physical quantities. They lie far outside any arm vlctrl models
# and only refuse values whose derived quantities (a link's inertia m L^2 / 12, the reach,
# MuJoCo's model) would overflow a float or mean nothing: [m], [kg], [kg m^2], [N m s/rad],
# [m/s^2].
LIMITS = {
    "lengths": 1e3,
    "masses": 1e6,
    "joint_inertia": 1e6,
    "joint_damping": 1e6,
    "gravity": 1e4,
}
# The most control steps one run takes: its recording (time, q, qd, tau per step) is held in
# memory, 8 bytes a number, e.g. 0.8 GB for 1e7 steps of the 3-link arm.
MAX_STEPS = 100_000_000
# Each link is an MJCF body nested inside the one before, and MuJoCo's XML reader (tinyxml2)
# nests at most 500 elements.
MAX_LINKS = 490
MAX_SUBSTEPS = 1_000_000  # MuJoCo steps per control step


def is_finite_number(value: Any) -> bool:
    """Whether ``value`` is an int or float (not a bool) and finite."""
    return not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{what} must be a number, got {value!r}")
    try:
        return float(value)
    except OverflowError:  # an int too large for a float
        raise ConfigError(f"{what} must be finite, got {value!r}") from None


def positive(value: Any, what: str) -> float:
    """``value`` as a float; ConfigError unless it is a positive, finite number."""
    number = _number(value, what)
    if not math.isfinite(number) or number <= 0:
        raise ConfigError(f"{what} must be positive and finite, got {value!r}")
    return number


def non_negative(value: Any, what: str) -> float:
    """``value`` as a float; ConfigError unless it is a finite number >= 0."""
    number = _number(value, what)
    if not math.isfinite(number) or number < 0:
        raise ConfigError(f"{what} must be non-negative and finite, got {value!r}")
    return number


def at_most(check: Any, limit: float, unit: str) -> Any:
    """``check`` (e.g. `positive`) that also refuses values above ``limit`` [``unit``]."""

    def bounded(value: Any, what: str) -> float:
        number = check(value, what)
        if number > limit:
            raise ConfigError(f"{what} must be at most {limit:g} {unit}, got {value!r}")
        return number

    return bounded


def check_length(value: Any, what: str) -> float:
    """A link length [m]: positive, finite and at most ``LIMITS["lengths"]``."""
    return at_most(positive, LIMITS["lengths"], "m")(value, what)


def check_mass(value: Any, what: str) -> float:
    """A link mass [kg]: positive, finite and at most ``LIMITS["masses"]``."""
    return at_most(positive, LIMITS["masses"], "kg")(value, what)


def finite(value: Any, what: str) -> float:
    """``value`` as a float; ConfigError unless it is a finite number."""
    number = _number(value, what)
    if not math.isfinite(number):
        raise ConfigError(f"{what} must be finite, got {value!r}")
    return number


def _floats(value: Any, what: str, check: Any) -> tuple[float, ...]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise ConfigError(f"{what} must be a list of numbers, got {value!r}")
    return tuple(check(v, f"{what}[{i}]") for i, v in enumerate(value))


def _one_of(value: Any, choices: Sequence[str], what: str) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(f"{what} must be one of {', '.join(choices)}, got {value!r}")
    return value


def text(value: Any, what: str) -> str:
    """``value`` if it is a string that TOML, JSON, XML and the terminal all carry unchanged.

    Refused: control characters (a newline, an escape sequence), lone surrogates
    (from undecodable command-line bytes, which no UTF-8 file can hold) and the
    non-characters U+FFFE, U+FFFF.
    """
    if not isinstance(value, str):
        raise ConfigError(f"{what} must be a string, got {value!r}")
    for ch in value:
        if unicodedata.category(ch) in ("Cc", "Cs") or ch in "\ufffe\uffff":
            raise ConfigError(
                f"{what} must be printable text, got {value!r} (it holds U+{ord(ch):04X})"
            )
    return value


def _name(value: Any, what: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(f"{what} must be a non-empty string, got {value!r}")
    return text(value, what)


def plain_value(value: Any, what: str) -> Any:
    """``value`` if it is a plain TOML and JSON value: text, a finite number, a boolean,
    or a list or table of those (a TOML date, NaN or infinity cannot be written to both)."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int | float):
        return finite(value, what) if isinstance(value, float) else value
    if isinstance(value, str):
        return text(value, what)
    if isinstance(value, Mapping):
        return {
            text(key, f"{what} key"): plain_value(item, f"{what}.{key}")
            for key, item in value.items()
        }
    if isinstance(value, list | tuple):
        return [plain_value(item, f"{what}[{i}]") for i, item in enumerate(value)]
    raise ConfigError(f"{what} must be text, a number, a boolean or a list, got {value!r}")


def recording_bytes(steps: float, links: int) -> float:
    """Memory a run's recording takes [bytes]: time, q, qd and tau per step, 8 bytes each."""
    return steps * 8.0 * (1 + 3 * links)


def format_bytes(size: float) -> str:
    """``size`` [bytes] as e.g. ``"728 TiB"``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if size < 1024 or unit == "PiB":
            return f"{size:.3g} {unit}"
        size /= 1024
    raise AssertionError("unreachable")


def _set(spec: object, name: str, value: Any) -> None:
    object.__setattr__(spec, name, value)  # normalising a frozen dataclass in __post_init__


def check_links(links: int, what: str = "links") -> int:
    """``links`` if the arm can have that many (2 to `MAX_LINKS`)."""
    if links < 2:
        raise ConfigError(f"{what} must be at least 2, got {links}")
    if links > MAX_LINKS:
        raise ConfigError(
            f"{what} must be at most {MAX_LINKS}, got {links} (each link is an MJCF body "
            "nested inside the one before, and MuJoCo's XML reader nests at most 500 elements)"
        )
    return links


def default_initial_angles(links: int) -> tuple[float, ...]:
    """Initial joint angles [rad]: the paper's 0.69813 rad per joint for 3 links.

    For N links the same total bend (3 x 0.69813 rad) is spread evenly over the
    joints, so the arm starts as the same gentle arc whatever N is.
    """
    each = 3 * paper.INITIAL_JOINT_ANGLE / links
    return tuple(each for _ in range(links))


@dataclass(frozen=True)
class ArmParams:
    """A planar serial arm with N >= 2 hinge joints.

    Attributes:
        lengths: Link lengths [m], one per link.
        masses: Link masses [kg], each concentrated at its link's midpoint;
            empty means Table III's 0.01 kg for every link.
        joint_inertia: Armature on every joint [kg*m^2] (Table III "joint inertia").
        joint_damping: Viscous damping on every joint [N*m*s/rad] (Table III "joint resistance").
        plane: ``"horizontal"`` (gravity along the hinge axes, no work) or
            ``"vertical"`` (gravity along -y, in the plane of motion).
        gravity: Magnitude of gravity [m/s^2].
        initial_angles: Joint angles at t = 0 [rad]; empty means
            `default_initial_angles` for the arm's link count.
    """

    lengths: tuple[float, ...] = (paper.LINK_LENGTH,) * 3
    masses: tuple[float, ...] = ()
    joint_inertia: float = paper.JOINT_INERTIA
    joint_damping: float = paper.JOINT_RESISTANCE
    plane: str = "horizontal"
    gravity: float = paper.ACCELERATION_OF_GRAVITY
    initial_angles: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        lengths = _floats(self.lengths, "lengths", check_length)
        links = check_links(len(lengths))
        _set(self, "lengths", lengths)
        for key, check, default in (
            ("masses", check_mass, (paper.LINK_MASS,) * links),
            ("initial_angles", finite, default_initial_angles(links)),
        ):
            values = _floats(getattr(self, key), key, check) or default
            if len(values) != links:
                raise ConfigError(f"{key} has {len(values)} values but the arm has {links} links")
            _set(self, key, values)
        for key, check, unit in (
            ("joint_inertia", positive, "kg m^2"),
            ("joint_damping", non_negative, "N m s/rad"),
            ("gravity", non_negative, "m/s^2"),
        ):
            _set(self, key, at_most(check, LIMITS[key], unit)(getattr(self, key), key))
        _set(self, "plane", _one_of(self.plane, PLANES, "plane"))

    @property
    def links(self) -> int:
        """Number of links N."""
        return len(self.lengths)

    @property
    def rod_inertias(self) -> tuple[float, ...]:
        """Rotational inertia of each link about its CG [kg*m^2]: a uniform thin rod, m*L^2/12."""
        return tuple(
            m * length**2 / 12.0 for m, length in zip(self.masses, self.lengths, strict=True)
        )

    @property
    def gravity_vector(self) -> tuple[float, float, float]:
        """Gravity in the model frame [m/s^2]: along -z (horizontal) or -y (vertical)."""
        if self.plane == "vertical":
            return (0.0, -self.gravity, 0.0)
        return (0.0, 0.0, -self.gravity)


@dataclass(frozen=True)
class Gains:
    """A controller's two main gains: for the tip-PI controllers, the PI on tip-velocity error.

    Attributes:
        kp: First main gain: Kp [N s/m] of the PI on tip-velocity error (Section IV,
            Fig. 8) for the tip-PI controllers; see `vlctrl.scenario.gains.GAIN_SPACES`
            for the others.
        ki: Second main gain: Ki [N/m] for the tip-PI controllers.
        name: ``"paper"`` for Table III, ``"tuned"``, or ``"custom"``.
    """

    kp: float = paper.KP
    ki: float = paper.KI
    name: str = "paper"

    def __post_init__(self) -> None:
        _set(self, "kp", non_negative(self.kp, "gains.kp"))
        _set(self, "ki", non_negative(self.ki, "gains.ki"))
        _set(self, "name", _name(self.name, "gains.name"))


@dataclass(frozen=True)
class ControllerSpec:
    """Which controller, and its settings.

    Attributes:
        name: A name from the controller registry (`vlctrl.control.registry`);
            whether it is registered is checked when the scenario is loaded.
        gains: The controller's two main gains.
        reduction: ``"real-virtual"`` (one real + one virtual link, the paper's)
            or ``"virtual-virtual"`` (two virtual links).
        split: How many real links form the first of the two links; ``None``
            means 1 for real-virtual and ceil(N/2) for virtual-virtual.
        options: Controller-specific extra settings (plain values).
        pi: How the tip-velocity PI runs, for the controllers built on it:
            ``"tustin"``, a digital PI sampled every control step with the torque
            held (the default), or ``"continuous"``, the paper's continuous-time
            PI, its integral a state that MuJoCo's integrator advances with the
            arm (`vlctrl.control.pi`).
        imports_allowed: Whether a ``MODULE:NAME`` name may be imported: the user
            named it, or opted in to what a file names (`vlctrl.control.plugins`).
            It travels with the scenario (to a sweep's workers) but is never
            written out or read from a file.
    """

    name: str = "virtual-link"
    gains: Gains = field(default_factory=Gains)
    reduction: str = "real-virtual"
    split: int | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    pi: str = "tustin"
    imports_allowed: bool = field(default=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        _name(self.name, "controller name")
        if not isinstance(self.imports_allowed, bool):
            raise ConfigError(
                f"imports_allowed must be True or False, got {self.imports_allowed!r}"
            )
        if not isinstance(self.gains, Gains):
            raise ConfigError(f"gains must be a Gains, got {self.gains!r}")
        _one_of(self.reduction, REDUCTIONS, "reduction")
        split = self.split
        if split is not None:
            if isinstance(split, bool) or not isinstance(split, int) or split < 1:
                raise ConfigError(f"split must be a positive integer, got {split!r}")
            if self.reduction == "real-virtual" and split != 1:
                raise ConfigError(f"split must be 1 for the real-virtual reduction, got {split}")
        if not isinstance(self.options, Mapping):
            raise ConfigError(f"options must be a table, got {self.options!r}")
        _set(self, "options", plain_value(self.options, "options"))
        _one_of(self.pi, PIS, "pi")

    def resolved_split(self, links: int) -> int:
        """The split actually used for an arm of ``links`` links."""
        if self.split is not None:
            return self.split
        if self.reduction == "real-virtual":
            return 1
        return math.ceil(links / 2)


@dataclass(frozen=True)
class TrajectorySpec:
    """A reference tip trajectory by registry name and parameters.

    Attributes:
        name: ``circle``, ``eight``, ``knot`` or ``csv`` (checked against the
            registry when the scenario is loaded).
        params: Parameters of that trajectory (see `vlctrl.references`);
            missing ones take the documented defaults.
    """

    name: str = "circle"
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _name(self.name, "trajectory name")
        if not isinstance(self.params, Mapping):
            raise ConfigError(f"params must be a table, got {self.params!r}")
        _set(self, "params", plain_value(self.params, "params"))


@dataclass(frozen=True)
class SimParams:
    """How the closed loop is stepped and scored.

    Attributes:
        dt: Control step [s]: the controller runs, and the run is recorded, every dt.
        duration: Length of the run [s].
        integrator: MuJoCo integrator name.
        window: Metric window [start, end] [s]; ``None`` for the end means the end of the run.
        substeps: MuJoCo steps per control step; the physics step is dt/substeps.
    """

    dt: float = 1e-4
    duration: float = 5.0
    integrator: str = "rk4"
    window: tuple[float, float | None] = (1.0, None)
    substeps: int = 1

    def __post_init__(self) -> None:
        dt = positive(self.dt, "dt")
        duration = positive(self.duration, "duration")
        if dt > duration:
            raise ConfigError(f"dt ({dt} s) is longer than the duration ({duration} s)")
        _one_of(self.integrator, INTEGRATORS, "integrator")
        window = self.window
        if isinstance(window, str) or not isinstance(window, Sequence) or len(window) != 2:
            raise ConfigError(f"window must be (start, end or None) in seconds, got {window!r}")
        start = non_negative(window[0], "window start")
        end = None if window[1] is None else positive(window[1], "window end")
        end_value = duration if end is None else end
        if end_value > duration + 1e-12:
            raise ConfigError(
                f"window end {end_value} s is after the end of the run ({duration} s)"
            )
        if start >= end_value:
            raise ConfigError(
                f"window start {start} s is not before its end {end_value} s "
                f"(the run lasts {duration} s; set the window, e.g. "
                f"{example('window', 'window', '0.5')})"
            )
        substeps = self.substeps
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ConfigError(f"substeps must be a positive integer, got {substeps!r}")
        if substeps > MAX_SUBSTEPS:
            raise ConfigError(f"substeps must be at most {MAX_SUBSTEPS:g}, got {substeps!r}")
        steps = duration / dt
        if not steps <= MAX_STEPS:
            raise ConfigError(
                f"duration {duration:g} s at dt {dt:g} s is {steps:.3g} control steps: "
                f"recording them would take at least {format_bytes(recording_bytes(steps, 2))} "
                f"of memory; vlctrl runs at most {MAX_STEPS:.3g} steps (a longer dt or a "
                "shorter duration)"
            )
        _set(self, "dt", dt)
        _set(self, "duration", duration)
        _set(self, "window", (start, end))

    @property
    def steps(self) -> int:
        """Number of control steps in the run."""
        return round(self.duration / self.dt)

    @property
    def physics_dt(self) -> float:
        """MuJoCo's timestep [s]."""
        return self.dt / self.substeps

    def resolved_window(self) -> tuple[float, float]:
        """The metric window with its end filled in [s]."""
        start, end = self.window
        return start, self.duration if end is None else end


@dataclass(frozen=True)
class Conditions:
    """What a run meets beyond the nominal arm: load, sensing, actuation, disturbances, speed.

    All default to the nominal run (Table III's arm, perfect sensing, unlimited
    torque, no delay, no friction, no push, the trajectory's own speed).

    Attributes:
        payload_kg: A point mass rigidly fixed at the tip [kg], in the plant
            only: model-based controllers keep the nominal model.
        noise_q_rad: Standard deviation of zero-mean Gaussian noise on the joint
            angles the controller sees [rad] (not on the plant, not on the metrics).
        noise_qd_rad_s: The same on the joint rates [rad/s].
        seed: Seed of the noise (numpy's Generator, one per run).
        torque_limit_nm: Actuator saturation [N m], empty for none, one value
            for every joint or one per joint (MuJoCo's ctrlrange).
        delay_steps: The controller sees the state this many control steps late.
        friction_nm: Coulomb friction at every joint [N m] (MuJoCo's frictionloss).
        tip_force_n: An external force at the tip [N], (Fx, Fy), applied over
            ``tip_force_window_s`` (MuJoCo's xfrc_applied).
        tip_force_window_s: (start, end) of the push [s].
        speed_rad_s: The reference's base angular rate [rad/s] (the circle's
            omega, the eight's 4 pi f0, the knot's b with a = b/2); None keeps
            the trajectory's own (Table III's 10 rad/s by default).
    """

    payload_kg: float = 0.0
    noise_q_rad: float = 0.0
    noise_qd_rad_s: float = 0.0
    seed: int = 0
    torque_limit_nm: tuple[float, ...] = ()
    delay_steps: int = 0
    friction_nm: float = 0.0
    tip_force_n: tuple[float, float] = (0.0, 0.0)
    tip_force_window_s: tuple[float, float] = (0.0, 0.0)
    speed_rad_s: float | None = None

    def __post_init__(self) -> None:
        for key in ("payload_kg", "noise_q_rad", "noise_qd_rad_s", "friction_nm"):
            _set(self, key, non_negative(getattr(self, key), key))
        for key in ("seed", "delay_steps"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ConfigError(f"{key} must be a non-negative integer, got {value!r}")
        _set(self, "torque_limit_nm", _floats(self.torque_limit_nm, "torque_limit_nm", positive))
        force = _floats(self.tip_force_n, "tip_force_n", finite)
        window = _floats(self.tip_force_window_s, "tip_force_window_s", non_negative)
        if len(force) != 2:
            raise ConfigError(f"tip_force_n must be [Fx, Fy] in N, got {list(force)}")
        if len(window) != 2 or window[0] > window[1]:
            raise ConfigError(
                "tip_force_window_s must be [start, end] in s with start <= end, "
                f"got {list(window)}"
            )
        _set(self, "tip_force_n", force)
        _set(self, "tip_force_window_s", window)
        if self.speed_rad_s is not None:
            _set(self, "speed_rad_s", positive(self.speed_rad_s, "speed_rad_s"))

    @property
    def pushes(self) -> bool:
        """Whether a tip force acts at some time."""
        start, end = self.tip_force_window_s
        return end > start and any(f != 0.0 for f in self.tip_force_n)

    @property
    def noisy(self) -> bool:
        """Whether the controller's view of the state is noisy."""
        return self.noise_q_rad > 0.0 or self.noise_qd_rad_s > 0.0


@dataclass(frozen=True)
class Scenario:
    """Everything one closed-loop run depends on.

    Checks what no single part can: that the controller's split fits the arm.

    ``notes`` say what loading changed of what the user gave (a trajectory switched
    by a flag drops the file's parameters of the other one); they go into the run's
    records, not into its scenario.toml (which says what ran).
    """

    arm: ArmParams = field(default_factory=ArmParams)
    trajectory: TrajectorySpec = field(default_factory=TrajectorySpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    sim: SimParams = field(default_factory=SimParams)
    name: str = "run"
    conditions: Conditions = field(default_factory=Conditions)
    notes: tuple[str, ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        for key, kind in (
            ("arm", ArmParams),
            ("trajectory", TrajectorySpec),
            ("controller", ControllerSpec),
            ("sim", SimParams),
            ("conditions", Conditions),
        ):
            if not isinstance(getattr(self, key), kind):
                raise ConfigError(f"{key} must be a {kind.__name__}, got {getattr(self, key)!r}")
        _name(self.name, "name")
        if not isinstance(self.notes, tuple) or not all(isinstance(n, str) for n in self.notes):
            raise ConfigError(f"notes must be a tuple of strings, got {self.notes!r}")
        links = self.arm.links
        split = self.controller.split
        if split is not None and not split <= links - 1:
            raise ConfigError(f"split must be an integer in 1..{links - 1}, got {split!r}")
        if split is None and self.controller.reduction == "virtual-virtual" and links < 3:
            raise ConfigError("the virtual-virtual reduction needs at least 3 links")
        if self.controller.pi == "continuous" and self.conditions.delay_steps:
            raise ConfigError(
                "delay_steps needs a sampled controller: the continuous PI has no control step "
                "to be late by (use pi = 'tustin')"
            )
        limits = self.conditions.torque_limit_nm
        if len(limits) not in (0, 1, links):
            raise ConfigError(
                f"torque_limit_nm has {len(limits)} values but the arm has {links} links"
            )

    def with_gains(self, gains: Gains) -> Scenario:
        """The same scenario with other gains."""
        return replace(self, controller=replace(self.controller, gains=gains))
