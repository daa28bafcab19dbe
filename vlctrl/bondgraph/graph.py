"""A bond graph: named elements joined by power bonds, plus flow integrators.

A bond carries power from its tail to its head (the half-arrow's direction).
Sources point out of themselves, I, C and R into themselves, and a TF or MTF
has one bond in and one out; `validate` enforces this standard orientation
so that every sign in the generated equations reads as in a textbook
(Karnopp, Margolis & Rosenberg). `integrate_flow` adds the paper's
integrators on a 1-junction's flow (joint angles from joint rates, Xtip_act
from the tip velocity, Section III): states that modulated transformers may
depend on.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from vlctrl.bondgraph.elements import JUNCTIONS, ONE_PORTS, SOURCES, TWO_PORTS, Element, Modulus
from vlctrl.errors import BondGraphError

__all__ = ["Bond", "BondGraph"]


@dataclass(frozen=True)
class Bond:
    """A power bond; positive power flows from ``tail`` to ``head`` (element names)."""

    index: int
    tail: str
    head: str

    def other(self, name: str) -> str:
        """The element at the other end from ``name``."""
        return self.head if name == self.tail else self.tail

    def points_into(self, name: str) -> bool:
        """True if the half-arrow points into ``name``."""
        return self.head == name


class BondGraph:
    """Elements, bonds and flow integrators, built up by the methods below.

    Element names are unique across kinds; every method returns the name it
    added so that graphs read as a sequence of `connect` calls.
    """

    def __init__(self, name: str = "bondgraph") -> None:
        self.name = name
        self._elements: dict[str, Element] = {}
        self._bonds: list[Bond] = []
        self._integrators: dict[str, str] = {}

    # -- building ---------------------------------------------------------

    def add(self, element: Element) -> str:
        """Add ``element``; BondGraphError if its name is taken."""
        if element.name in self._elements:
            raise BondGraphError(
                f"{self.name}: the name {element.name!r} is already used by "
                f"{self._elements[element.name].label}"
            )
        self._elements[element.name] = element
        return element.name

    def se(self, name: str, value: float | None = None, *, input: str | None = None) -> str:
        """An effort source with a constant value or a named input (default value 0)."""
        if value is None and input is None:
            value = 0.0
        return self.add(Element("Se", name, value=value, input=input))

    def sf(self, name: str, value: float | None = None, *, input: str | None = None) -> str:
        """A flow source with a constant value or a named input (default value 0)."""
        if value is None and input is None:
            value = 0.0
        return self.add(Element("Sf", name, value=value, input=input))

    def inertia(self, name: str, value: float) -> str:
        """An I element (mass [kg] or rotational inertia [kg*m^2])."""
        return self.add(Element("I", name, value=float(value)))

    def compliance(self, name: str, value: float) -> str:
        """A C element (compliance, 1/stiffness)."""
        return self.add(Element("C", name, value=float(value)))

    def resistance(self, name: str, value: float) -> str:
        """An R element (linear resistance)."""
        return self.add(Element("R", name, value=float(value)))

    def tf(self, name: str, modulus: float) -> str:
        """A transformer with a constant flow ratio."""
        return self.add(Element("TF", name, value=float(modulus)))

    def mtf(self, name: str, modulus: Modulus) -> str:
        """A modulated transformer whose flow ratio is a function of states."""
        return self.add(Element("MTF", name, modulus=modulus))

    def zero(self, name: str) -> str:
        """A 0-junction (common effort)."""
        return self.add(Element("0", name))

    def one(self, name: str) -> str:
        """A 1-junction (common flow)."""
        return self.add(Element("1", name))

    def connect(self, tail: str, head: str) -> Bond:
        """A bond carrying power from ``tail`` to ``head``."""
        for end in (tail, head):
            if end not in self._elements:
                raise BondGraphError(f"{self.name}: no element named {end!r} to connect")
        if tail == head:
            raise BondGraphError(f"{self._elements[tail].label} cannot be bonded to itself")
        bond = Bond(len(self._bonds), tail, head)
        self._bonds.append(bond)
        return bond

    def integrate_flow(self, state: str, junction: str) -> str:
        """A state ``state`` = integral of the common flow of 1-junction ``junction``."""
        element = self._elements.get(junction)
        if element is None or element.kind != "1":
            raise BondGraphError(
                f"integrator {state!r} must sit on a 1-junction, got {junction!r}"
                + ("" if element is None else f" ({element.label})")
            )
        if state in self._integrators:
            raise BondGraphError(f"integrator {state!r} is defined twice")
        self._integrators[state] = junction
        return state

    # -- reading ----------------------------------------------------------

    @property
    def elements(self) -> tuple[Element, ...]:
        """Every element, in the order added (SCAP takes storage in this order)."""
        return tuple(self._elements.values())

    @property
    def bonds(self) -> tuple[Bond, ...]:
        """Every bond, indexed by `Bond.index`."""
        return tuple(self._bonds)

    @property
    def integrators(self) -> dict[str, str]:
        """Integrator state name -> 1-junction whose flow it integrates."""
        return dict(self._integrators)

    def element(self, name: str) -> Element:
        """The element called ``name``."""
        try:
            return self._elements[name]
        except KeyError:
            raise BondGraphError(f"{self.name}: no element named {name!r}") from None

    def bonds_of(self, name: str) -> list[Bond]:
        """The bonds at element ``name``, in the order made."""
        return [b for b in self._bonds if name in (b.tail, b.head)]

    def __iter__(self) -> Iterator[Element]:
        return iter(self._elements.values())

    def inputs(self) -> tuple[str, ...]:
        """Names of the source inputs, in the order their sources were added."""
        names: list[str] = []
        for element in self._elements.values():
            if element.input is not None and element.input not in names:
                names.append(element.input)
        return tuple(names)

    # -- checking ---------------------------------------------------------

    def validate(self) -> None:
        """Check the structure; BondGraphError naming the first element at fault.

        Every port is connected (one bond on a 1-port, two on a TF/MTF, at
        least two on a junction), in the standard orientation.
        """
        if not self._elements:
            raise BondGraphError(f"{self.name}: the graph is empty")
        by_element: dict[str, list[Bond]] = {name: [] for name in self._elements}
        for bond in self._bonds:
            by_element[bond.tail].append(bond)
            by_element[bond.head].append(bond)
        for name, element in self._elements.items():
            bonds = by_element[name]
            label = element.label
            if element.kind in ONE_PORTS:
                if not bonds:
                    raise BondGraphError(f"{label} has an unconnected port")
                if len(bonds) > 1:
                    raise BondGraphError(f"{label} has {len(bonds)} bonds; a one-port takes one")
                outward = bonds[0].tail == name
                if element.kind in SOURCES and not outward:
                    raise BondGraphError(f"{label}: a source's bond must point out of it")
                if element.kind not in SOURCES and outward:
                    raise BondGraphError(
                        f"{label}: the bond to an {element.kind} must point into it"
                    )
            elif element.kind in TWO_PORTS:
                if len(bonds) < 2:
                    raise BondGraphError(
                        f"{label} has an unconnected port ({len(bonds)} of 2 bonds)"
                    )
                if len(bonds) > 2:
                    raise BondGraphError(f"{label} has {len(bonds)} bonds; a transformer takes two")
                if sum(b.head == name for b in bonds) != 1:
                    raise BondGraphError(f"{label} must have one bond in and one bond out")
            elif element.kind in JUNCTIONS:
                if not bonds:
                    raise BondGraphError(f"{label} has no bonds")
                if len(bonds) == 1:
                    raise BondGraphError(
                        f"{label} has only one bond; a junction joins at least two"
                    )
