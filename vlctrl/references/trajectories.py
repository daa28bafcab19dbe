"""Reference tip trajectories (Section V, eqs. 19-24), each with position and velocity at time t.

Every trajectory starts at the arm's initial tip, so that the closed loop
starts with zero position error (the paper's Fig. 11/13/15 errors start at 0).
The paper's printed coordinates for the figure-eight and the knot sit about
1 m from the base, far outside the 0.132 m reach of its own arm; both are
scaled here to a 0.01 m amplitude, as its circle is. See docs/trajectories.md.

Registered trajectories (``TRAJECTORIES``): ``circle``, ``eight``, ``knot``,
``csv``. Each factory takes the parameter mapping of a scenario's
``[trajectory.params]`` table and the start point, and validates the former.
"""

from __future__ import annotations

import abc
import csv
import math
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlctrl.arm.kinematics import reach
from vlctrl.errors import ConfigError, UnreachableReferenceError
from vlctrl.registry import Registry
from vlctrl.scenario import paper
from vlctrl.scenario.specs import is_finite_number

__all__ = [
    "SPEED_PARAMETERS",
    "TRAJECTORIES",
    "CsvTrajectory",
    "SinusoidTrajectory",
    "StackedReferences",
    "Trajectory",
    "check_reachable",
    "make_trajectory",
    "speed_parameters",
    "trajectory_names",
]

FloatArray = NDArray[np.float64]


class Trajectory(abc.ABC):
    """A reference tip path: position [m] and velocity [m/s] as functions of time [s]."""

    name: str = "trajectory"

    @abc.abstractmethod
    def position(self, t: ArrayLike) -> FloatArray:
        """Reference position, shape ``t.shape + (2,)`` [m]."""

    @abc.abstractmethod
    def velocity(self, t: ArrayLike) -> FloatArray:
        """Reference velocity, shape ``t.shape + (2,)`` [m/s]."""

    @abc.abstractmethod
    def parameters(self) -> dict[str, Any]:
        """The resolved parameters (defaults filled in), plain values."""

    def end_time(self) -> float:
        """Last time the trajectory is defined at [s] (infinite for periodic ones)."""
        return math.inf

    def evaluation_key(self) -> Hashable:
        """Equal for two references that give the same numbers at every t, bit for bit.

        A batch evaluates each distinct reference once per chunk for all the
        arms that track it. By default a reference is equal only to itself.
        """
        return id(self)


@dataclass(frozen=True)
class Sinusoid:
    """One term a*sin(w*t + phase) of a coordinate [m], with w in [rad/s] and phase in [rad]."""

    amplitude: float
    omega: float
    phase: float


class SinusoidTrajectory(Trajectory):
    """x(t) = x0 + sum of sinusoids, y(t) likewise; the velocity is the exact derivative.

    Circle, figure-eight and knot are all of this form, so their velocities are
    differentiated once, here, rather than typed in three times.
    """

    def __init__(
        self,
        name: str,
        offset: tuple[float, float],
        x_terms: tuple[Sinusoid, ...],
        y_terms: tuple[Sinusoid, ...],
        params: Mapping[str, Any],
    ) -> None:
        self.name = name
        self.offset = np.asarray(offset, dtype=float)
        for term in (*x_terms, *y_terms):
            rate = abs(term.amplitude) * abs(term.omega)
            if not all(math.isfinite(v) for v in (term.amplitude, term.omega, term.phase, rate)):
                shown = ", ".join(f"{k} = {v!r}" for k, v in params.items())
                raise ConfigError(
                    f"{name}: these parameters give a term beyond a float's range "
                    f"(amplitude {term.amplitude:g} m at {term.omega:g} rad/s): {shown}"
                )
        self._terms = (x_terms, y_terms)
        self._params = dict(params)
        # Packed per axis for vectorised evaluation: (axis, term) arrays.
        width = max(len(x_terms), len(y_terms))
        self._amp = np.zeros((2, width))
        self._omega = np.zeros((2, width))
        self._phase = np.zeros((2, width))
        for axis, terms in enumerate(self._terms):
            for k, term in enumerate(terms):
                self._amp[axis, k] = term.amplitude
                self._omega[axis, k] = term.omega
                self._phase[axis, k] = term.phase

    def position(self, t: ArrayLike) -> FloatArray:
        t_ = np.asarray(t, dtype=float)[..., None, None]
        return self.offset + (self._amp * np.sin(self._omega * t_ + self._phase)).sum(axis=-1)

    def velocity(self, t: ArrayLike) -> FloatArray:
        t_ = np.asarray(t, dtype=float)[..., None, None]
        rate = self._amp * self._omega
        return (rate * np.cos(self._omega * t_ + self._phase)).sum(axis=-1)

    def evaluation_key(self) -> Hashable:
        """The packed offset, amplitudes, rates and phases: they alone make the numbers."""
        # (the arrays are (2,) and (2, W): their bytes' lengths fix their shapes)
        return (
            SinusoidTrajectory,
            *(a.tobytes() for a in (self.offset, self._amp, self._omega, self._phase)),
        )

    @property
    def terms(self) -> tuple[tuple[Sinusoid, ...], tuple[Sinusoid, ...]]:
        """The x and y sinusoid terms (for fast scalar evaluators)."""
        return self._terms

    def parameters(self) -> dict[str, Any]:
        return {**self._params, "offset": [float(v) for v in self.offset]}


class StackedReferences:
    """Several arms' references evaluated at once: ``position(t)``, ``velocity(t)`` are ``(B, 2)``.

    For a controller's ``stack`` (`vlctrl.sim.batch`): sinusoid references
    (circle, eight, knot) of any parameters are evaluated together in one
    vectorised pass; other references one by one.

    Args:
        references: One per arm.
    """

    def __init__(self, references: Sequence[Trajectory]) -> None:
        self.references = list(references)
        self._packed = all(isinstance(r, SinusoidTrajectory) for r in self.references)
        if self._packed:
            sinusoids = [r for r in self.references if isinstance(r, SinusoidTrajectory)]
            width = max(len(terms) for r in sinusoids for terms in r.terms)
            self._offset = np.stack([r.offset for r in sinusoids])
            self._amp = np.zeros((len(sinusoids), 2, width))
            self._omega = np.zeros_like(self._amp)
            self._phase = np.zeros_like(self._amp)
            for b, reference in enumerate(sinusoids):
                for axis, terms in enumerate(reference.terms):
                    for k, term in enumerate(terms):
                        self._amp[b, axis, k] = term.amplitude
                        self._omega[b, axis, k] = term.omega
                        self._phase[b, axis, k] = term.phase
            self._rate = self._amp * self._omega

    def position(self, t: float) -> FloatArray:
        """Every arm's reference position at time ``t`` [m], ``(B, 2)``."""
        if not self._packed:
            return np.stack([np.asarray(r.position(t), dtype=float) for r in self.references])
        angle = self._omega * t + self._phase
        return self._offset + (self._amp * np.sin(angle)).sum(axis=-1)

    def velocity(self, t: float) -> FloatArray:
        """Every arm's reference velocity at time ``t`` [m/s], ``(B, 2)``."""
        if not self._packed:
            return np.stack([np.asarray(r.velocity(t), dtype=float) for r in self.references])
        return (self._rate * np.cos(self._omega * t + self._phase)).sum(axis=-1)


class CsvTrajectory(Trajectory):
    """A user's path from a CSV file of t, x, y [, vx, vy] (s, m, m/s).

    Positions are interpolated with a cubic spline; velocities are the spline's
    derivative unless the file gives them, in which case those are splined.
    """

    name = "csv"

    def __init__(
        self,
        path: Path,
        t: FloatArray,
        xy: FloatArray,
        vxy: FloatArray | None,
        origin: str,
        start: FloatArray,
    ) -> None:
        from scipy.interpolate import CubicSpline

        self.path = path
        self.origin = origin
        shift = (start - xy[0]) if origin == "initial-tip" else np.zeros(2)
        self._t_end = float(t[-1])
        self._pos = CubicSpline(t, xy + shift, axis=0)
        self._vel = CubicSpline(t, vxy, axis=0) if vxy is not None else self._pos.derivative()
        self._given_velocity = vxy is not None

    def position(self, t: ArrayLike) -> FloatArray:
        return np.asarray(self._pos(np.asarray(t, dtype=float)), dtype=float)

    def velocity(self, t: ArrayLike) -> FloatArray:
        return np.asarray(self._vel(np.asarray(t, dtype=float)), dtype=float)

    def end_time(self) -> float:
        return self._t_end

    def parameters(self) -> dict[str, Any]:
        return {
            "path": str(self.path),
            "origin": self.origin,
            "velocity": "given" if self._given_velocity else "spline derivative",
        }


# ---------------------------------------------------------------------------
# Registry and factories

TrajectoryFactory = Callable[[Mapping[str, Any], FloatArray], Trajectory]
TRAJECTORIES: Registry[TrajectoryFactory] = Registry("trajectory")


def trajectory_names() -> tuple[str, ...]:
    """Registered trajectory names, plus ``FILE.csv`` accepted by the CLI."""
    return TRAJECTORIES.names()


# The parameters a base angular rate W [rad/s] sets, per trajectory (`speed_parameters`).
SPEED_PARAMETERS: dict[str, tuple[str, ...]] = {
    "circle": ("omega",),
    "eight": ("f0",),
    "knot": ("a", "b"),
}


def speed_parameters(name: str, speed: float) -> dict[str, float]:
    """The parameters that give trajectory ``name`` the base angular rate ``speed`` [rad/s].

    The circle's omega = W; the eight's x runs at 4 pi f0 = W; the knot's b = W
    with a = W/2 (Table III's a/b = 0.5). Table III's W is 10 rad/s.
    """
    if name == "circle":
        return {"omega": speed}
    if name == "eight":
        return {"f0": speed / (4.0 * math.pi)}
    if name == "knot":
        return {"a": paper.LISSAJOUS_A_OVER_B * speed, "b": speed}
    raise ConfigError(
        f"a speed applies to {', '.join(SPEED_PARAMETERS)}, not to the {name} trajectory"
    )


def make_trajectory(name: str, params: Mapping[str, Any], start: ArrayLike) -> Trajectory:
    """Build the registered trajectory ``name`` starting at ``start`` [m]."""
    return TRAJECTORIES.get(name)(params, np.asarray(start, dtype=float))


def _resolve(params: Mapping[str, Any], defaults: Mapping[str, Any], where: str) -> dict[str, Any]:
    unknown = sorted(set(params) - set(defaults))
    if unknown:
        raise ConfigError(
            f"{where}: unknown parameter {unknown[0]!r} (valid: {', '.join(defaults)})"
        )
    resolved = {**defaults, **params}
    for key, default in defaults.items():
        value = resolved[key]
        if isinstance(default, float):
            if not is_finite_number(value):
                raise ConfigError(f"{where}: {key} must be a finite number, got {value!r}")
            resolved[key] = float(value)
    return resolved


def _require_positive(params: Mapping[str, Any], keys: tuple[str, ...], where: str) -> None:
    for key in keys:
        if params[key] <= 0:
            raise ConfigError(f"{where}: {key} must be positive, got {params[key]!r}")


@TRAJECTORIES.register("circle", "eq. (19)/(20): circle of radius A at omega, counter-clockwise")
def circle(params: Mapping[str, Any], start: FloatArray) -> Trajectory:
    r"""Case I, eqs. (19)-(20): X = A cos(wt) + X0, Y = A sin(wt) + Y0.

    Parameters: ``amplitude`` A [m] (0.01, Table III), ``omega`` w [rad/s]
    (10, Table III). The centre (X0, Y0) = start - (A, 0), so the reference
    starts at the initial tip and runs counter-clockwise.
    """
    p = _resolve(
        params, {"amplitude": paper.CIRCLE_AMPLITUDE, "omega": paper.CIRCLE_OMEGA}, "circle"
    )
    _require_positive(p, ("amplitude", "omega"), "circle")
    a, w = p["amplitude"], p["omega"]
    centre = (float(start[0]) - a, float(start[1]))
    return SinusoidTrajectory(
        "circle",
        centre,
        (Sinusoid(a, w, math.pi / 2),),  # A cos(wt)
        (Sinusoid(a, w, 0.0),),  # A sin(wt)
        p,
    )


EIGHT_DEFAULT_F0 = paper.CIRCLE_OMEGA / (4 * math.pi)  # [Hz]: x runs at the circle's 10 rad/s


@TRAJECTORIES.register("eight", "eq. (21)/(22): figure-eight, x at twice y's frequency")
def eight(params: Mapping[str, Any], start: FloatArray) -> Trajectory:
    r"""Case II, eqs. (21)-(22), scaled from the printed 0.1 amplitude to A.

    Eq. (21) as printed is X = 1 + 0.1 sin(4 pi f0 t) + 0.4 pi f0 cos(4 pi f0 t)
    - 1.6 pi^2 f0^2 sin(4 pi f0 t), i.e. x_b + dx_b/dt + d^2x_b/dt^2 for the
    figure-eight x_b = 0.1 sin(4 pi f0 t) (Y likewise with y_b = 0.1 cos(2 pi f0 t)),
    which adds metres to metres per second; f0 is not given.

    Parameters:
        ``amplitude`` A [m] (0.01): the printed 0.1 scaled to the circle's size.
        ``f0`` [Hz] (10/(4 pi) = 0.796): x runs at 4 pi f0 = 10 rad/s, the circle's
            omega, so its speed amplitude A*4 pi f0 = 0.1 m/s is the circle's speed
            (the peak speed, with y's, is 0.112 m/s).
        ``form``: ``"base"`` (default) the clean figure-eight x_b, y_b that eq. (21)
            is built on; ``"printed"`` eq. (21) verbatim, every term scaled by
            A/0.1. The printed form is only a figure-eight of size A when
            4 pi f0 << 1 rad/s; at the default f0 its second-derivative term is
            100x the first and the reach check refuses it.
    The offset replaces the printed "1 +" so that the path starts at the initial tip.
    """
    p = _resolve(
        params,
        {"amplitude": paper.CIRCLE_AMPLITUDE, "f0": EIGHT_DEFAULT_F0, "form": "base"},
        "eight",
    )
    _require_positive(p, ("amplitude", "f0"), "eight")
    a, f0, form = p["amplitude"], p["f0"], p["form"]
    wx, wy = 4 * math.pi * f0, 2 * math.pi * f0
    if form == "base":
        x_terms: tuple[Sinusoid, ...] = (Sinusoid(a, wx, 0.0),)
        y_terms: tuple[Sinusoid, ...] = (Sinusoid(a, wy, math.pi / 2),)
    elif form == "printed":
        # x_b + x_b' + x_b'' with x_b = A sin(wx t): A sin + A wx cos - A wx^2 sin
        x_terms = (
            Sinusoid(a, wx, 0.0),
            Sinusoid(a * wx, wx, math.pi / 2),
            Sinusoid(-a * wx * wx, wx, 0.0),
        )
        # y_b + y_b' + y_b'' with y_b = A cos(wy t): A cos - A wy sin - A wy^2 cos
        y_terms = (
            Sinusoid(a, wy, math.pi / 2),
            Sinusoid(-a * wy, wy, 0.0),
            Sinusoid(-a * wy * wy, wy, math.pi / 2),
        )
    else:
        raise ConfigError(f"eight: form must be 'base' or 'printed', got {form!r}")
    probe = SinusoidTrajectory("eight", (0.0, 0.0), x_terms, y_terms, p)
    offset = tuple(float(v) for v in start - probe.position(0.0))
    return SinusoidTrajectory("eight", (offset[0], offset[1]), x_terms, y_terms, p)


@TRAJECTORIES.register("knot", "eq. (23)/(24): Lissajous knot, a/b = 0.5, delta = pi/2")
def knot(params: Mapping[str, Any], start: FloatArray) -> Trajectory:
    r"""Case III, eqs. (23)-(24): X = A sin(a t + delta) + X0, Y = B sin(b t) + Y0.

    Parameters: ``amplitude_x`` A and ``amplitude_y`` B [m] (0.01 each: Table III
    prints A = B = 1, which is outside the arm's reach), ``a`` and ``b``
    [rad/s] (5 and 10: a/b = 0.5 as Table III, b = the circle's omega; the paper
    gives only the ratio), ``delta`` [rad] (pi/2). The velocity is
    A a cos(a t + delta), not eq. (24a)'s A a cos(a t), which drops delta.
    """
    p = _resolve(
        params,
        {
            "amplitude_x": paper.CIRCLE_AMPLITUDE,
            "amplitude_y": paper.CIRCLE_AMPLITUDE,
            "a": paper.LISSAJOUS_A_OVER_B * paper.CIRCLE_OMEGA,
            "b": paper.CIRCLE_OMEGA,
            "delta": paper.LISSAJOUS_DELTA,
        },
        "knot",
    )
    _require_positive(p, ("amplitude_x", "amplitude_y", "a", "b"), "knot")
    x_terms = (Sinusoid(p["amplitude_x"], p["a"], p["delta"]),)
    y_terms = (Sinusoid(p["amplitude_y"], p["b"], 0.0),)
    probe = SinusoidTrajectory("knot", (0.0, 0.0), x_terms, y_terms, p)
    offset = start - probe.position(0.0)
    return SinusoidTrajectory("knot", (float(offset[0]), float(offset[1])), x_terms, y_terms, p)


@TRAJECTORIES.register("csv", "a user's CSV file of t, x, y [, vx, vy]")
def from_csv(params: Mapping[str, Any], start: FloatArray) -> Trajectory:
    """A path read from ``path``: columns t [s], x, y [m], optionally vx, vy [m/s].

    A header row naming the columns is optional. ``origin`` is ``"absolute"``
    (default: x, y are in the arm's base frame) or ``"initial-tip"`` (the path
    is translated so that its first point is the initial tip).
    """
    p = _resolve(params, {"path": "", "origin": "absolute"}, "csv")
    if p["origin"] not in ("absolute", "initial-tip"):
        raise ConfigError(f"csv: origin must be 'absolute' or 'initial-tip', got {p['origin']!r}")
    if not isinstance(p["path"], str) or not p["path"]:
        raise ConfigError(
            "the csv trajectory needs a file: --trajectory FILE.csv, or path = 'FILE.csv' in "
            f"[trajectory.params] (got {p['path']!r})"
        )
    path = Path(p["path"])
    t, xy, vxy = _read_csv(path)
    return CsvTrajectory(path, t, xy, vxy, p["origin"], start)


# A path file of a million rows is about 50 MB; anything much larger is not one.
MAX_CSV_BYTES = 256 << 20
_COLUMNS = ["t", "x", "y", "vx", "vy"]


def _read_csv(path: Path) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    # The path may be any file (/etc/passwd, /proc/self/environ): an error names the file and
    # the place in it, never what it holds.
    if path.is_dir():
        raise ConfigError(f"trajectory file {path} is a directory, not a CSV file")
    if not path.exists():
        raise ConfigError(f"trajectory file {path} does not exist")
    if not path.is_file():
        raise ConfigError(f"trajectory file {path} is not a regular file")
    try:
        with path.open("rb") as stream:
            payload = stream.read(MAX_CSV_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read trajectory file {path}: {exc.strerror or exc}") from None
    if len(payload) > MAX_CSV_BYTES:
        raise ConfigError(f"trajectory file {path} is larger than {MAX_CSV_BYTES >> 20} MiB")
    try:
        content = payload.decode("utf-8-sig")  # a byte-order mark, as spreadsheets write, is fine
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"trajectory file {path} is not UTF-8 text (at byte offset {exc.start})"
        ) from None
    try:
        rows = [
            row for row in csv.reader(content.splitlines()) if row and any(c.strip() for c in row)
        ]
    except csv.Error as exc:
        raise ConfigError(f"trajectory file {path} is not CSV: {exc}") from None
    if not rows:
        raise ConfigError(f"trajectory file {path} is empty")
    header = [c.strip().lower() for c in rows[0]]
    try:
        float(header[0])
    except ValueError:
        columns = header
        rows = rows[1:]
        if (
            columns[:3] != ["t", "x", "y"]
            or len(columns) not in (3, 5)
            or (len(columns) == 5 and columns[3:] != ["vx", "vy"])
        ):
            raise ConfigError(
                f"trajectory file {path}: the header must be t,x,y or t,x,y,vx,vy "
                f"(its first line has {len(columns)} fields that are not)"
            ) from None
    else:
        if len(header) not in (3, 5):
            raise ConfigError(
                f"trajectory file {path} has {len(header)} columns and no header; expected 3 "
                "(t,x,y) or 5 (t,x,y,vx,vy)"
            )
        columns = _COLUMNS[: len(header)]
    values = np.empty((len(rows), len(columns)))
    for i, row in enumerate(rows):
        if len(row) != len(columns):
            raise ConfigError(
                f"trajectory file {path}, data row {i + 1}: expected "
                f"{len(columns)} values, got {len(row)}"
            )
        for j, cell in enumerate(row):
            try:
                values[i, j] = float(cell)
            except ValueError:
                raise ConfigError(
                    f"trajectory file {path}, data row {i + 1}, column {columns[j]}: not a number"
                ) from None
    if len(values) < 4:
        raise ConfigError(f"trajectory file {path} needs at least 4 rows, has {len(values)}")
    if not np.all(np.isfinite(values)):
        raise ConfigError(f"trajectory file {path} holds NaN or infinite values")
    t = values[:, 0]
    if t[0] != 0.0:
        raise ConfigError(f"trajectory file {path}: time must start at 0, starts at {t[0]}")
    if np.any(np.diff(t) <= 0):
        bad = int(np.argmax(np.diff(t) <= 0)) + 2
        raise ConfigError(f"trajectory file {path}: time is not increasing at data row {bad}")
    vxy = values[:, 3:5] if len(columns) == 5 else None
    return t, values[:, 1:3], vxy


def check_reachable(trajectory: Trajectory, lengths: ArrayLike, duration: float, dt: float) -> None:
    """Refuse a reference that leaves the arm's workspace at any time of the run.

    The reference is sampled at every control step from 0 to ``duration``.

    Raises:
        UnreachableReferenceError: saying when, where and how far out.
        ConfigError: if the run is longer than the trajectory (a CSV file).
    """
    if duration > trajectory.end_time() + 1e-12:
        raise ConfigError(
            f"the {trajectory.name} trajectory ends at {trajectory.end_time():g} s "
            f"but the run lasts {duration:g} s"
        )
    inner, outer = reach(lengths)
    steps = round(duration / dt)
    first_out: tuple[float, float] | None = None  # (time, radius) where it first leaves
    worst = (0.0, -math.inf)  # (time, excess)
    # In blocks of steps, so that a long run is checked in bounded memory.
    for begin in range(0, steps + 1, _REACH_BLOCK):
        k = np.arange(begin, min(steps + 1, begin + _REACH_BLOCK))
        # As np.linspace(0, duration, steps + 1) would give them, the last exactly `duration`.
        times = k * (duration / steps) if steps else np.zeros(1)
        if steps and k[-1] == steps:
            times[-1] = duration
        with np.errstate(all="ignore"):  # an overflow is reported below, in one line
            position = np.asarray(trajectory.position(times), dtype=float)
        bad = ~np.all(np.isfinite(position), axis=-1)
        if bad.any():
            raise ConfigError(
                f"the {trajectory.name} reference is not a finite number at "
                f"t = {times[int(np.argmax(bad))]:.4f} s (check its parameters: "
                f"{_describe_parameters(trajectory)})"
            )
        radius = np.linalg.norm(position, axis=-1)
        excess = np.maximum(radius - outer, inner - radius)
        block_worst = int(np.argmax(excess))
        if excess[block_worst] > worst[1]:
            worst = (float(times[block_worst]), float(excess[block_worst]))
        if first_out is None and np.any(excess > 0):
            at = int(np.argmax(excess > 0))
            first_out = (float(times[at]), float(radius[at]))
    if first_out is not None:
        first_time, first_radius = first_out
        x, y = trajectory.position(first_time)
        side = "beyond the" if first_radius > outer else "inside the inner"
        limit = outer if first_radius > outer else inner
        raise UnreachableReferenceError(
            f"the {trajectory.name} reference leaves the arm's reach at t = {first_time:.4f} s: "
            f"({x:.4f}, {y:.4f}) m is {first_radius:.4f} m from the base, "
            f"{abs(first_radius - limit):.4f} m {side} {limit:.4f} m reach "
            f"(worst {worst[1]:.4f} m out at t = {worst[0]:.4f} s)"
        )


_REACH_BLOCK = 1 << 20  # reference samples per block of the reach check


def _describe_parameters(trajectory: Trajectory) -> str:
    try:
        parameters = trajectory.parameters()
    except Exception:  # a description for a message, never a second failure
        return "?"
    return ", ".join(f"{k} = {v!r}" for k, v in parameters.items() if k != "offset")
