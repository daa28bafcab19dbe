"""Integration of a compiled bond graph with scipy's stiff-capable solvers.

`integrate` runs `scipy.integrate.solve_ivp` on a `System` with its inputs
held, for free motion over a whole run or for one zero-order-hold step of a
digital controller. LSODA switches between Adams and BDF by itself; Radau
(implicit Runge-Kutta of order 5, L-stable) suits the stiff soft pads. A
run of zero-order-hold steps restarts the solver at every step (the inputs
jump there), so for the implicit methods a `JacobianCache` carries a
finite-difference Jacobian across steps and refreshes it every
``jacobian_every`` steps, or at once when the solver asks twice in one step
(its Newton iteration did not converge).

`integrate_rhs` is the same solver call on any right-hand side: a closed
loop of several graphs coupled by signals (the continuous controller of
`vlctrl.bondgraph_ref`), whose inputs are not held but computed from the
state at every evaluation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from vlctrl.bondgraph.evaluate import System
from vlctrl.errors import BondGraphError, ConfigError

__all__ = [
    "METHODS",
    "IntegrationResult",
    "JacobianCache",
    "SolverSettings",
    "integrate",
    "integrate_rhs",
]

FloatArray = NDArray[np.float64]

METHODS = ("LSODA", "Radau", "BDF")


@dataclass(frozen=True)
class SolverSettings:
    """Tolerances and method for `solve_ivp`.

    Attributes:
        method: ``LSODA``, ``Radau`` or ``BDF``.
        rtol: Relative tolerance [-].
        atol: Absolute tolerance, in each state's own unit.
        max_step: Largest step the solver may take [s] (inf: no limit).
        jacobian_every: Radau/BDF: reuse a Jacobian for this many `integrate`
            calls before recomputing it (see `JacobianCache`).
    """

    method: str = "LSODA"
    rtol: float = 1e-12
    atol: float = 1e-14
    max_step: float = np.inf
    jacobian_every: int = 20

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(
                f"solver method must be one of {', '.join(METHODS)}, got {self.method!r}"
            )
        if not (0 < self.rtol < 1):
            raise ConfigError(f"rtol must be in (0, 1), got {self.rtol!r}")
        if not (self.atol > 0):
            raise ConfigError(f"atol must be positive, got {self.atol!r}")
        if not (self.max_step > 0):
            raise ConfigError(f"max_step must be positive, got {self.max_step!r}")
        if self.jacobian_every < 1:
            raise ConfigError(f"jacobian_every must be >= 1, got {self.jacobian_every!r}")


class JacobianCache:
    """A finite-difference Jacobian of a `System`, reused across `integrate` calls.

    The first request in a call returns the stored matrix unless it is
    ``every`` calls old; a second request in the same call (the solver's
    Newton iteration failed with it) recomputes it at the solver's point.

    Args:
        system: The system whose dx/dx it approximates.
        every: Calls a matrix may serve before it is recomputed.
    """

    def __init__(self, system: System, every: int = 20) -> None:
        self.system = system
        self.every = every
        self.matrix: FloatArray | None = None
        self.age = 0
        self.evaluations = 0
        self._requests = 0

    def start_call(self) -> None:
        """Mark the start of an `integrate` call."""
        self._requests = 0
        self.age += 1

    def __call__(self, x: FloatArray, u: FloatArray) -> FloatArray:
        self._requests += 1
        if self.matrix is None or self.age > self.every or self._requests > 1:
            self.matrix = self._finite_difference(x, u)
            self.age = 1
        return self.matrix

    def _finite_difference(self, x: FloatArray, u: FloatArray) -> FloatArray:
        f0 = self.system.derivative(x, u)
        jac = np.empty((x.size, x.size))
        for i in range(x.size):
            h = 1.5e-8 * max(1.0, abs(float(x[i])))
            shifted = x.copy()
            shifted[i] += h
            jac[:, i] = (self.system.derivative(shifted, u) - f0) / h
        self.evaluations += x.size + 1
        return jac


@dataclass(frozen=True)
class IntegrationResult:
    """States at the requested times.

    Attributes:
        t: Times [s], ``(K,)``.
        x: States, ``(K, n)``.
        nfev: Right-hand-side evaluations used.
    """

    t: FloatArray
    x: FloatArray
    nfev: int


def integrate(
    system: System,
    x0: ArrayLike,
    t_span: tuple[float, float],
    u: ArrayLike = (),
    settings: SolverSettings | None = None,
    *,
    t_eval: ArrayLike | None = None,
    jacobian: JacobianCache | None = None,
) -> IntegrationResult:
    """Integrate ``system`` from ``x0`` over ``t_span`` with inputs ``u`` held.

    Args:
        system: The compiled graph.
        x0: Initial state, ``(n,)``.
        t_span: (start, end) [s].
        u: Inputs, held constant over the span.
        settings: Solver settings (defaults: LSODA, rtol 1e-12, atol 1e-14).
        t_eval: Times to return (default: only the end).
        jacobian: A Jacobian to reuse across calls (Radau and BDF only).

    Raises:
        BondGraphError: the solver failed (says why).
    """
    settings = settings or SolverSettings()
    u_ = np.asarray(u, dtype=float)

    def rhs(_t: float, x: FloatArray) -> FloatArray:
        return system.derivative(x, u_)

    jac: Callable[[float, FloatArray], FloatArray] | None = None
    if jacobian is not None and settings.method != "LSODA":
        jacobian.start_call()
        cache = jacobian

        def cached(_t: float, x: FloatArray) -> FloatArray:
            return cache(x, u_)

        jac = cached
    return integrate_rhs(rhs, x0, t_span, settings, t_eval=t_eval, label=system.graph.name, jac=jac)


def integrate_rhs(
    rhs: Callable[[float, FloatArray], FloatArray],
    x0: ArrayLike,
    t_span: tuple[float, float],
    settings: SolverSettings | None = None,
    *,
    t_eval: ArrayLike | None = None,
    label: str = "the system",
    jac: Callable[[float, FloatArray], FloatArray] | None = None,
) -> IntegrationResult:
    """Integrate x' = ``rhs(t, x)`` from ``x0`` over ``t_span`` with `solve_ivp`.

    Args:
        rhs: The right-hand side, ``(t [s], x (n,)) -> x' (n,)``.
        x0: Initial state, ``(n,)``.
        t_span: (start, end) [s].
        settings: Solver settings (defaults: LSODA, rtol 1e-12, atol 1e-14).
        t_eval: Times to return (default: only the end).
        label: What is integrated, for the error message.
        jac: Optional Jacobian ``(t, x) -> (n, n)`` (Radau and BDF).

    Raises:
        BondGraphError: the solver failed (says why).
    """
    settings = settings or SolverSettings()
    evaluate_at = np.array([t_span[1]]) if t_eval is None else np.asarray(t_eval, dtype=float)
    options: dict[str, object] = {} if jac is None else {"jac": jac}
    solution = solve_ivp(
        rhs,
        t_span,
        np.asarray(x0, dtype=float),
        method=settings.method,
        rtol=settings.rtol,
        atol=settings.atol,
        max_step=settings.max_step,
        t_eval=evaluate_at,
        **options,
    )
    if not solution.success:
        where = float(solution.t[-1]) if solution.t.size else t_span[0]
        raise BondGraphError(
            f"{settings.method} failed on {label} at t = {where:.6g} s: {solution.message}"
        )
    nfev = int(solution.nfev)
    return IntegrationResult(t=solution.t, x=solution.y.T.copy(), nfev=nfev)
