r"""Bond-graph elements: sources, storage, dissipation, transformers and junctions.

Each element is a frozen value with a kind and a unique name; errors name it
as ``KIND:name`` (``I:m1_x``). The kinds and their constitutive relations,
with e, f the effort and flow on the element's bond (power into storage and
dissipation, out of sources):

====  ==========================  =======================================
Se    effort source               e = value, or a named input held by the caller
Sf    flow source                 f = value, or a named input
I     inertia I [e.g. kg]         p' = e, f = p / I (p: momentum, a state)
C     compliance C [e.g. m/N]     q' = f, e = q / C (q: displacement, a state)
R     resistance R [e.g. N s/m]   e = R f
TF    transformer, modulus m      f_out = m f_in, e_in = m e_out
MTF   modulated transformer       as TF with m = mu(x), a function of states
0     0-junction                  common effort, flows sum to zero
1     1-junction                  common flow, efforts sum to zero
====  ==========================  =======================================

The transformer modulus is a *flow* ratio (20-sim's convention): an MTF from
a joint rate to a CG velocity has the kinematic Jacobian entry as modulus,
as the paper's mu1-mu16 are (Table II, eq. 18).
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vlctrl.errors import BondGraphError

__all__ = [
    "JUNCTIONS",
    "KINDS",
    "ONE_PORTS",
    "TWO_PORTS",
    "Element",
    "FunctionTable",
    "Modulus",
    "ModulusTable",
]

FloatArray = NDArray[np.float64]

KINDS = ("Se", "Sf", "I", "C", "R", "TF", "MTF", "0", "1")
ONE_PORTS = frozenset({"Se", "Sf", "I", "C", "R"})
TWO_PORTS = frozenset({"TF", "MTF"})
JUNCTIONS = frozenset({"0", "1"})
SOURCES = frozenset({"Se", "Sf"})


class ModulusTable(abc.ABC):
    r"""A vector of MTF moduli, each a function of some displacement states.

    Grouping the moduli of one mechanism (all of an arm's Jacobian entries)
    lets them be evaluated in one vectorised call per right-hand side instead
    of one Python call per MTF.

    Attributes:
        states: Names of the states (integrators of junction flows, see
            `BondGraph.integrate_flow`) the moduli depend on, in the order
            `values` receives them.
        size: Number of moduli in the table.
    """

    states: tuple[str, ...]
    size: int

    @abc.abstractmethod
    def values(self, x: Sequence[float]) -> Sequence[float]:
        """The moduli at states ``x`` (ordered as `states`), ``size`` of them."""

    def rates(self, x: Sequence[float], xdot: Sequence[float]) -> Sequence[float]:
        """Time derivatives of the moduli, d(mu)/dt = d(mu)/dx . x', shape ``(size,)``.

        Needed only where dependent inertias are resolved as an I-field
        (`vlctrl.bondgraph.ifield`). The default raises. Tables receive and
        may return plain lists: they run in every right-hand side.
        """
        raise BondGraphError(
            f"modulus table {type(self).__name__} gives no rates; the I-field resolution needs them"
        )


class FunctionTable(ModulusTable):
    """A one-entry table from a plain function ``fn(*states) -> float``.

    Args:
        fn: The modulus as a function of the named states.
        states: The state names, in ``fn``'s argument order.
        gradient: Optional ``gradient(*states) -> sequence`` of d(mu)/d(state).
    """

    def __init__(
        self,
        fn: Callable[..., float],
        states: Sequence[str],
        gradient: Callable[..., Sequence[float]] | None = None,
    ) -> None:
        self.fn = fn
        self.states = tuple(states)
        self.size = 1
        self.gradient = gradient

    def values(self, x: Sequence[float]) -> list[float]:
        return [float(self.fn(*x))]

    def rates(self, x: Sequence[float], xdot: Sequence[float]) -> list[float]:
        if self.gradient is None:
            return list(super().rates(x, xdot))
        gradient = self.gradient(*x)
        return [float(sum(g * v for g, v in zip(gradient, xdot, strict=True)))]


@dataclass(frozen=True)
class Modulus:
    """Entry ``index`` of a `ModulusTable`: the modulus of one MTF."""

    table: ModulusTable
    index: int

    @classmethod
    def of(
        cls,
        fn: Callable[..., float],
        states: Sequence[str],
        gradient: Callable[..., Sequence[float]] | None = None,
    ) -> Modulus:
        """A modulus from a plain function of the named states."""
        return cls(FunctionTable(fn, states, gradient), 0)


@dataclass(frozen=True, eq=False)
class Element:
    """One bond-graph element.

    Attributes:
        kind: One of `KINDS`.
        name: Unique within its graph.
        value: I, C, R parameter; TF modulus; Se/Sf constant (0 if no input).
        input: Se/Sf only: name of an input the caller supplies (held value).
        modulus: MTF only: the state-dependent modulus.
    """

    kind: str
    name: str
    value: float | None = None
    input: str | None = None
    modulus: Modulus | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise BondGraphError(f"unknown element kind {self.kind!r} for {self.name!r}")
        if not self.name or not isinstance(self.name, str):
            raise BondGraphError(f"a {self.kind} element needs a non-empty name")
        label = self.label
        if self.kind in ("I", "C", "R"):
            if self.value is None or not math.isfinite(self.value):
                raise BondGraphError(f"{label} needs a finite value, got {self.value!r}")
            if self.value < 0:
                raise BondGraphError(f"{label} has a negative value {self.value!r}")
            if self.kind in ("I", "C") and self.value == 0:
                raise BondGraphError(f"{label} must be positive, got 0")
        if self.kind == "TF" and (
            self.value is None or not math.isfinite(self.value) or self.value == 0
        ):
            raise BondGraphError(f"{label} needs a finite non-zero modulus, got {self.value!r}")
        if self.kind == "MTF" and self.modulus is None:
            raise BondGraphError(f"{label} needs a modulus")
        if self.kind in SOURCES:
            if self.input is not None and self.value is not None:
                raise BondGraphError(f"{label} takes either a value or an input, not both")
            if self.value is not None and not math.isfinite(self.value):
                raise BondGraphError(f"{label} needs a finite value, got {self.value!r}")
        elif self.input is not None:
            raise BondGraphError(f"{label}: only sources take an input")

    @property
    def label(self) -> str:
        """``KIND:name``, as errors and equations name the element."""
        return f"{self.kind}:{self.name}"
