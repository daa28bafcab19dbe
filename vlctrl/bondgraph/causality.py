"""Causality assignment: the sequential causality assignment procedure (SCAP).

For every bond, decide which end sets its effort (the other end then sets
its flow), following Karnopp, Margolis & Rosenberg's SCAP as 20-sim
describes it:

1. fixed causality: every Se sets the effort on its bond, every Sf the flow;
   propagate through the constraint elements (0 and 1 junctions, TF, MTF);
2. preferred causality: take each I and C not yet decided, in the order the
   graph was built, give it integral causality (I receives effort, C
   receives flow) and propagate; a storage element that propagation had
   already decided the other way is in *derivative* causality;
3. indifferent causality: give each undecided R resistance causality
   (e = R f) and propagate; the graph then has an algebraic loop;
4. any bond still undecided (a loop of junctions) is decided arbitrarily.

A conflict (two efforts imposed on one 0-junction, ...) raises
`BondGraphError` naming the element where the constraints clash.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from vlctrl.bondgraph.graph import Bond, BondGraph
from vlctrl.errors import BondGraphError

__all__ = ["Causality", "assign_causality"]


@dataclass(frozen=True)
class Causality:
    """A causally complete bond graph.

    Attributes:
        graph: The graph.
        effort_setter: Per bond, the name of the element that sets its effort
            (the element at the other end sets its flow).
        storage: Per I and C element name, ``"integral"`` or ``"derivative"``.
        arbitrary: Labels of R elements and bonds whose causality was chosen
            arbitrarily (steps 3 and 4): where algebraic loops can arise.
    """

    graph: BondGraph
    effort_setter: tuple[str, ...]
    storage: dict[str, str]
    arbitrary: tuple[str, ...]

    @property
    def derivative(self) -> tuple[str, ...]:
        """Labels of the storage elements in derivative causality, in graph order."""
        return tuple(
            self.graph.element(name).label
            for name, form in self.storage.items()
            if form == "derivative"
        )

    def sets_effort(self, bond: Bond, name: str) -> bool:
        """True if element ``name`` sets the effort on ``bond``."""
        return self.effort_setter[bond.index] == name

    def describe(self) -> str:
        """One line per bond: who sets the effort and who the flow."""
        lines = []
        for bond in self.graph.bonds:
            setter = self.effort_setter[bond.index]
            other = bond.other(setter)
            lines.append(
                f"bond {bond.index}: {self.graph.element(bond.tail).label} -> "
                f"{self.graph.element(bond.head).label}; effort from "
                f"{self.graph.element(setter).label}, flow from {self.graph.element(other).label}"
            )
        return "\n".join(lines)


class _Assigner:
    """The SCAP's state: bond causalities decided so far, and the propagation queue."""

    def __init__(self, graph: BondGraph) -> None:
        self.graph = graph
        self.setter: list[str | None] = [None] * len(graph.bonds)
        self.bonds_of = {e.name: graph.bonds_of(e.name) for e in graph.elements}
        self.queue: deque[str] = deque()

    def label(self, name: str) -> str:
        return self.graph.element(name).label

    def assign(self, bond: Bond, setter: str, at: str) -> None:
        current = self.setter[bond.index]
        if current is None:
            self.setter[bond.index] = setter
            self.queue.extend((bond.tail, bond.head))
        elif current != setter:
            raise BondGraphError(
                f"causal conflict at {self.label(at)}: the bond "
                f"{self.label(bond.tail)} -> {self.label(bond.head)} already takes its effort "
                f"from {self.label(current)}"
            )

    def propagate(self) -> None:
        while self.queue:
            self._constrain(self.queue.popleft())

    def _constrain(self, name: str) -> None:
        kind = self.graph.element(name).kind
        bonds = self.bonds_of[name]
        if kind == "0":
            self._junction(name, bonds, effort_in=True)
        elif kind == "1":
            self._junction(name, bonds, effort_in=False)
        elif kind in ("TF", "MTF"):
            first, second = bonds
            for known, unknown in ((first, second), (second, first)):
                who = self.setter[known.index]
                if who is not None and self.setter[unknown.index] is None:
                    # a transformer sets the effort on exactly one of its two bonds
                    self.assign(unknown, unknown.other(name) if who == name else name, name)

    def _junction(self, name: str, bonds: list[Bond], *, effort_in: bool) -> None:
        """0-junction: exactly one bond brings the effort in; 1-junction: exactly one the flow.

        For a 1-junction the flow comes in on the bond where the junction
        sets the effort, so both cases count "special" bonds the same way.
        """

        def special(bond: Bond) -> bool:
            who = self.setter[bond.index]
            return who is not None and ((who != name) if effort_in else (who == name))

        def ordinary_setter(bond: Bond) -> str:
            return name if effort_in else bond.other(name)

        def special_setter(bond: Bond) -> str:
            return bond.other(name) if effort_in else name

        specials = [b for b in bonds if special(b)]
        free = [b for b in bonds if self.setter[b.index] is None]
        what = "effort" if effort_in else "flow"
        if len(specials) > 1:
            sources = ", ".join(self.label(b.other(name)) for b in specials)
            raise BondGraphError(
                f"causal conflict at {self.label(name)}: its {what} is imposed by more than "
                f"one element ({sources})"
            )
        if specials:
            for bond in free:
                self.assign(bond, ordinary_setter(bond), name)
        elif len(free) == 1:
            self.assign(free[0], special_setter(free[0]), name)
        elif not free:
            raise BondGraphError(
                f"causal conflict at {self.label(name)}: no bond determines its {what}"
            )


def assign_causality(graph: BondGraph) -> Causality:
    """Run the SCAP on ``graph`` (validated first); see the module docstring."""
    graph.validate()
    state = _Assigner(graph)
    elements = graph.elements
    for element in elements:
        if element.kind in ("Se", "Sf"):
            (bond,) = state.bonds_of[element.name]
            setter = element.name if element.kind == "Se" else bond.other(element.name)
            state.assign(bond, setter, element.name)
    state.propagate()
    for element in elements:
        if element.kind in ("I", "C"):
            (bond,) = state.bonds_of[element.name]
            if state.setter[bond.index] is None:
                # integral causality: an I receives effort, a C receives flow (sets effort)
                setter = bond.other(element.name) if element.kind == "I" else element.name
                state.assign(bond, setter, element.name)
                state.propagate()
    arbitrary: list[str] = []
    for element in elements:
        if element.kind == "R":
            (bond,) = state.bonds_of[element.name]
            if state.setter[bond.index] is None:
                state.assign(bond, element.name, element.name)
                arbitrary.append(element.label)
                state.propagate()
    for bond in graph.bonds:
        if state.setter[bond.index] is None:
            state.assign(bond, bond.tail, bond.tail)
            arbitrary.append(f"bond {state.label(bond.tail)} -> {state.label(bond.head)}")
            state.propagate()
    setters = tuple(s for s in state.setter if s is not None)
    if len(setters) != len(graph.bonds):  # pragma: no cover - every bond is decided above
        raise BondGraphError(f"{graph.name}: causality assignment left bonds undecided")
    for element in elements:  # final check of every constraint
        state._constrain(element.name)
        if element.kind in ("TF", "MTF"):
            first, second = state.bonds_of[element.name]
            if (setters[first.index] == element.name) == (setters[second.index] == element.name):
                raise BondGraphError(
                    f"causal conflict at {element.label}: it must set the effort on exactly one "
                    "of its bonds"
                )
    storage: dict[str, str] = {}
    for element in elements:
        if element.kind in ("I", "C"):
            (bond,) = state.bonds_of[element.name]
            sets_effort = setters[bond.index] == element.name
            integral = sets_effort if element.kind == "C" else not sets_effort
            storage[element.name] = "integral" if integral else "derivative"
        elif element.kind in ("Se", "Sf"):
            (bond,) = state.bonds_of[element.name]
            if (setters[bond.index] == element.name) != (element.kind == "Se"):
                raise BondGraphError(  # pragma: no cover - sources are assigned first
                    f"causal conflict at {element.label}: a source's causality cannot change"
                )
    return Causality(
        graph=graph, effort_setter=setters, storage=storage, arbitrary=tuple(arbitrary)
    )
