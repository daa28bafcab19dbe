"""Run configuration: frozen dataclasses, validated once, loaded from TOML and flags.

A `Scenario` is everything a run depends on. It is built from one nested
mapping (a scenario file, with command-line overrides merged in) by
`scenario_from_mapping`, which is the only place values are checked; every
later stage trusts it. `scenario_to_mapping` is its inverse, so a run's
resolved scenario written next to its results reruns the same run.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from vlctrl import paper
from vlctrl.errors import ConfigError

__all__ = [
    "PLANES",
    "ArmParams",
    "ControllerSpec",
    "Gains",
    "Scenario",
    "SimParams",
    "TrajectorySpec",
    "default_initial_angles",
    "is_finite_number",
    "load_scenario_file",
    "merge_mappings",
    "scenario_from_mapping",
    "scenario_to_mapping",
]

PLANES = ("horizontal", "vertical")
INTEGRATORS = ("euler", "implicitfast", "implicit", "rk4")


def default_initial_angles(links: int) -> tuple[float, ...]:
    """Initial joint angles [rad]: the paper's 0.69813 rad per joint for 3 links.

    For N links the same total bend (3 x 0.69813 rad) is spread evenly over the
    joints, so the arm starts as the same gentle arc whatever N is.
    """
    each = 3 * paper.INITIAL_JOINT_ANGLE / links
    return tuple(each for _ in range(links))


@dataclass(frozen=True)
class ArmParams:
    """A planar serial arm with N hinge joints.

    Attributes:
        lengths: Link lengths [m], one per link.
        masses: Link masses [kg], each concentrated at its link's midpoint.
        joint_inertia: Armature on every joint [kg*m^2] (Table III "joint inertia").
        joint_damping: Viscous damping on every joint [N*m*s/rad] (Table III "joint resistance").
        plane: ``"horizontal"`` (gravity along the hinge axes, no work) or
            ``"vertical"`` (gravity along -y, in the plane of motion).
        gravity: Magnitude of gravity [m/s^2].
        initial_angles: Joint angles at t = 0 [rad].
    """

    lengths: tuple[float, ...] = (paper.LINK_LENGTH,) * 3
    masses: tuple[float, ...] = (paper.LINK_MASS,) * 3
    joint_inertia: float = paper.JOINT_INERTIA
    joint_damping: float = paper.JOINT_RESISTANCE
    plane: str = "horizontal"
    gravity: float = paper.ACCELERATION_OF_GRAVITY
    initial_angles: tuple[float, ...] = default_initial_angles(3)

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
            Fig. 8) for the tip-PI controllers; see `vlctrl.gains.GAIN_SPACES` for the others.
        ki: Second main gain: Ki [N/m] for the tip-PI controllers.
        name: ``"paper"`` for Table III, ``"tuned"``, or ``"custom"``.
    """

    kp: float = paper.KP
    ki: float = paper.KI
    name: str = "paper"


@dataclass(frozen=True)
class ControllerSpec:
    """Which controller, and its settings.

    Attributes:
        name: A name from the controller registry (``vlctrl.controllers``).
        gains: Tip-level PI gains.
        reduction: ``"real-virtual"`` (one real + one virtual link, the paper's)
            or ``"virtual-virtual"`` (two virtual links).
        split: How many real links form the first of the two links; ``None``
            means 1 for real-virtual and ceil(N/2) for virtual-virtual.
        options: Controller-specific extra settings (plain values).
    """

    name: str = "virtual-link"
    gains: Gains = field(default_factory=Gains)
    reduction: str = "real-virtual"
    split: int | None = None
    options: Mapping[str, Any] = field(default_factory=dict)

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
        name: ``circle``, ``eight``, ``knot`` or ``csv``.
        params: Parameters of that trajectory (see ``vlctrl.trajectories``);
            missing ones take the documented defaults.
    """

    name: str = "circle"
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SimParams:
    """How the closed loop is stepped and scored.

    Attributes:
        dt: Control step [s]: the controller runs, and the run is recorded, every dt.
        substeps: MuJoCo steps per control step; the physics step is dt/substeps.
        duration: Length of the run [s].
        integrator: MuJoCo integrator name.
        window: Metric window [start, end] [s]; ``None`` for the end means the end of the run.
    """

    dt: float = 1e-4
    duration: float = 5.0
    integrator: str = "rk4"
    window: tuple[float, float | None] = (1.0, None)
    substeps: int = 1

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
class Scenario:
    """Everything one closed-loop run depends on."""

    arm: ArmParams = field(default_factory=ArmParams)
    trajectory: TrajectorySpec = field(default_factory=TrajectorySpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    sim: SimParams = field(default_factory=SimParams)
    name: str = "run"

    def with_gains(self, gains: Gains) -> Scenario:
        """The same scenario with other PI gains."""
        return replace(self, controller=replace(self.controller, gains=gains))


# ---------------------------------------------------------------------------
# Loading and validation


def merge_mappings(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """Recursively merge ``override`` into ``base`` (override wins), returning a new dict."""
    merged: dict[str, Any] = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = merge_mappings(merged[key], value)
        else:
            merged[key] = value
    return merged


def load_scenario_file(path: str | Path) -> dict[str, Any]:
    """Read a TOML scenario file into a mapping (validated later by `scenario_from_mapping`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"scenario file {path} does not exist") from None
    except OSError as exc:
        raise ConfigError(f"cannot read scenario file {path}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"scenario file {path} is not valid TOML: {exc}") from None
    data.setdefault("name", path.stem)
    return data


_SECTIONS = {"arm", "trajectory", "controller", "sim", "name"}


def scenario_from_mapping(data: Mapping[str, Any], *, source: str = "scenario") -> Scenario:
    """Build and validate a `Scenario` from a nested mapping.

    Args:
        data: Sections ``arm``, ``trajectory``, ``controller``, ``sim`` (each
            optional) and ``name``. In ``arm``, ``links`` with a single
            ``lengths``/``masses`` value repeats it for every link.
        source: Where the mapping came from, used in error messages.

    Raises:
        ConfigError: naming the offending key and value.
    """
    _check_keys(data, _SECTIONS, source)
    arm = _arm_from(_section(data, "arm", source), f"{source}: [arm]")
    trajectory = _trajectory_from(_section(data, "trajectory", source), f"{source}: [trajectory]")
    controller = _controller_from(
        _section(data, "controller", source), arm.links, f"{source}: [controller]"
    )
    sim = _sim_from(_section(data, "sim", source), f"{source}: [sim]")
    name = data.get("name", "run")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{source}: name must be a non-empty string, got {name!r}")
    return Scenario(arm=arm, trajectory=trajectory, controller=controller, sim=sim, name=name)


def scenario_to_mapping(scenario: Scenario) -> dict[str, Any]:
    """The inverse of `scenario_from_mapping`: plain values only, TOML-writable."""
    out = asdict(scenario)
    out["controller"]["options"] = dict(scenario.controller.options)
    out["trajectory"]["params"] = dict(scenario.trajectory.params)
    for key in ("lengths", "masses", "initial_angles"):
        out["arm"][key] = list(out["arm"][key])
    if out["controller"]["split"] is None:
        del out["controller"]["split"]
    start, end = scenario.sim.window
    out["sim"]["window"] = [start] if end is None else [start, end]
    return out


def _section(data: Mapping[str, Any], key: str, source: str) -> Mapping[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, Mapping):
        raise ConfigError(f"{source}: [{key}] must be a table, got {value!r}")
    return value


def _check_keys(data: Mapping[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key {unknown[0]!r} (valid: {', '.join(sorted(allowed))})"
        )


def is_finite_number(value: Any) -> bool:
    """Whether ``value`` is an int or float (not a bool) and finite."""
    return not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)


def _positive(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number) or number <= 0:
        raise ConfigError(f"{what} must be positive and finite, got {value!r}")
    return number


def _non_negative(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number) or number < 0:
        raise ConfigError(f"{what} must be non-negative and finite, got {value!r}")
    return number


def _finite(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ConfigError(f"{what} must be finite, got {value!r}")
    return number


def _per_link(value: Any, links: int, what: str, check: Any) -> tuple[float, ...]:
    if isinstance(value, Sequence) and not isinstance(value, str):
        if len(value) != links:
            raise ConfigError(f"{what} has {len(value)} values but the arm has {links} links")
        return tuple(check(v, f"{what}[{i}]") for i, v in enumerate(value))
    return (check(value, what),) * links


def _arm_from(data: Mapping[str, Any], where: str) -> ArmParams:
    allowed = {f.name for f in fields(ArmParams)} | {"links"}
    _check_keys(data, allowed, where)
    links = data.get("links")
    if links is None:
        lengths = data.get("lengths")
        links = (
            len(lengths) if isinstance(lengths, Sequence) and not isinstance(lengths, str) else 3
        )
    if isinstance(links, bool) or not isinstance(links, int):
        raise ConfigError(f"{where} links must be an integer, got {links!r}")
    if links < 2:
        raise ConfigError(f"{where} links must be at least 2, got {links}")
    lengths = _per_link(
        data.get("lengths", paper.LINK_LENGTH), links, f"{where} lengths", _positive
    )
    masses = _per_link(data.get("masses", paper.LINK_MASS), links, f"{where} masses", _positive)
    plane = data.get("plane", "horizontal")
    if plane not in PLANES:
        raise ConfigError(f"{where} plane must be one of {', '.join(PLANES)}, got {plane!r}")
    initial = data.get("initial_angles")
    initial_angles = (
        default_initial_angles(links)
        if initial is None
        else _per_link(initial, links, f"{where} initial_angles", _finite)
    )
    return ArmParams(
        lengths=lengths,
        masses=masses,
        joint_inertia=_positive(
            data.get("joint_inertia", paper.JOINT_INERTIA), f"{where} joint_inertia"
        ),
        joint_damping=_non_negative(
            data.get("joint_damping", paper.JOINT_RESISTANCE), f"{where} joint_damping"
        ),
        plane=plane,
        gravity=_non_negative(
            data.get("gravity", paper.ACCELERATION_OF_GRAVITY), f"{where} gravity"
        ),
        initial_angles=initial_angles,
    )


def default_gain_set(controller: str) -> str:
    """``"paper"`` for the controllers built on the paper's tip PI, ``"tuned"`` for the others."""
    from vlctrl.gains import paper_gains_apply  # late import: gains.py depends on this module

    return "paper" if paper_gains_apply(controller) else "tuned"


def _gains_from(data: Any, controller: str, where: str) -> Gains:
    from vlctrl.gains import named_gains  # late import: gains.py depends on this module

    if isinstance(data, str):
        return named_gains(data, controller)
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where} gains must be a gain-set name or a table, got {data!r}")
    _check_keys(data, {"kp", "ki", "name"}, f"{where} gains")
    # A gain left out keeps the controller's default set's value.
    default = named_gains(default_gain_set(controller), controller)
    kp = _non_negative(data.get("kp", default.kp), f"{where} gains.kp")
    ki = _non_negative(data.get("ki", default.ki), f"{where} gains.ki")
    same = kp == default.kp and ki == default.ki
    name = data.get("name", default.name if same else "custom")
    if not isinstance(name, str):
        raise ConfigError(f"{where} gains.name must be a string, got {name!r}")
    return Gains(kp=kp, ki=ki, name=name)


def _controller_from(data: Mapping[str, Any], links: int, where: str) -> ControllerSpec:
    from vlctrl.controllers import controller_names  # late import: registry fills on import

    _check_keys(data, {"name", "gains", "reduction", "split", "options"}, where)
    name = data.get("name", "virtual-link")
    names = controller_names()
    if name not in names:
        raise ConfigError(f"{where} unknown controller {name!r} (valid: {', '.join(names)})")
    reduction = data.get("reduction", "real-virtual")
    if reduction not in ("real-virtual", "virtual-virtual"):
        raise ConfigError(
            f"{where} reduction must be real-virtual or virtual-virtual, got {reduction!r}"
        )
    split = data.get("split")
    if split is not None:
        if isinstance(split, bool) or not isinstance(split, int) or not 1 <= split <= links - 1:
            raise ConfigError(f"{where} split must be an integer in 1..{links - 1}, got {split!r}")
        if reduction == "real-virtual" and split != 1:
            raise ConfigError(
                f"{where} split must be 1 for the real-virtual reduction, got {split}"
            )
    elif reduction == "virtual-virtual" and links < 3:
        raise ConfigError(f"{where} the virtual-virtual reduction needs at least 3 links")
    options = data.get("options", {})
    if not isinstance(options, Mapping):
        raise ConfigError(f"{where} options must be a table, got {options!r}")
    return ControllerSpec(
        name=name,
        gains=_gains_from(data.get("gains", default_gain_set(name)), name, where),
        reduction=reduction,
        split=split,
        options=dict(options),
    )


def _trajectory_from(data: Mapping[str, Any], where: str) -> TrajectorySpec:
    from vlctrl.trajectories import trajectory_names  # late import: registry fills on import

    _check_keys(data, {"name", "params"}, where)
    name = data.get("name", "circle")
    if name not in trajectory_names():
        raise ConfigError(
            f"{where} unknown trajectory {name!r} (valid: {', '.join(trajectory_names())})"
        )
    params = data.get("params", {})
    if not isinstance(params, Mapping):
        raise ConfigError(f"{where} params must be a table, got {params!r}")
    return TrajectorySpec(name=name, params=dict(params))


def _sim_from(data: Mapping[str, Any], where: str) -> SimParams:
    _check_keys(data, {"dt", "duration", "integrator", "window", "substeps"}, where)
    defaults = SimParams()
    dt = _positive(data.get("dt", defaults.dt), f"{where} dt")
    duration = _positive(data.get("duration", defaults.duration), f"{where} duration")
    if dt > duration:
        raise ConfigError(f"{where} dt ({dt} s) is longer than the duration ({duration} s)")
    integrator = data.get("integrator", defaults.integrator)
    if integrator not in INTEGRATORS:
        raise ConfigError(
            f"{where} integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}"
        )
    window_raw = data.get("window", list(defaults.window[:1]))
    if isinstance(window_raw, int | float) and not isinstance(window_raw, bool):
        window_raw = [window_raw]
    if (
        not isinstance(window_raw, Sequence)
        or isinstance(window_raw, str)
        or not 1 <= len(window_raw) <= 2
    ):
        raise ConfigError(
            f"{where} window must be [start] or [start, end] in seconds, got {window_raw!r}"
        )
    start = _non_negative(window_raw[0], f"{where} window start")
    end = None if len(window_raw) == 1 else _positive(window_raw[1], f"{where} window end")
    end_value = duration if end is None else end
    if end_value > duration + 1e-12:
        raise ConfigError(
            f"{where} window end {end_value} s is after the end of the run ({duration} s)"
        )
    if start >= end_value:
        raise ConfigError(
            f"{where} window start {start} s is not before its end {end_value} s "
            f"(the run lasts {duration} s; set the window, e.g. --window 0.5)"
        )
    substeps = data.get("substeps", defaults.substeps)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ConfigError(f"{where} substeps must be a positive integer, got {substeps!r}")
    return SimParams(
        dt=dt, duration=duration, integrator=integrator, window=(start, end), substeps=substeps
    )
