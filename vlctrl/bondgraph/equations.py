r"""The equations of a causal bond graph: one linear assignment per bond variable.

Each bond b has an effort ``e{b}`` and a flow ``f{b}``; the element that
causality says sets a variable contributes one `Equation` for it,

    diag * target = sum of scale * [mu_k] * var

where ``mu_k`` is an MTF modulus (evaluated from the states at run time),
and ``var`` is another bond variable or a base variable: ``x{i}`` (a state),
``u{i}`` (an input), ``1`` (a constant), and, for the I-field resolution of
dependent inertias, ``s{j}`` (the flow of the j-th integral I) and ``d{k}``
(the effort on the k-th derivative I). A division (a transformer or an R in
inverted causality) stays on the left as ``diag`` so that algebraic loops
can be solved as linear systems without dividing first.

The equations are sorted into evaluation order; a set that depends on
itself (an algebraic loop, from step 3 or 4 of the SCAP) forms one block,
solved as a linear system at run time. The states are the momenta of the
integral I elements, the displacements of the integral C elements and the
flow integrators, in that order.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from vlctrl.bondgraph.causality import Causality
from vlctrl.bondgraph.elements import Modulus, ModulusTable
from vlctrl.errors import BondGraphError

__all__ = ["Block", "Equation", "Equations", "StateSpec", "Term", "build_equations"]


@dataclass(frozen=True)
class Term:
    """``scale * mu[modulus] * var`` (``modulus`` None for a constant coefficient)."""

    scale: float
    var: str
    modulus: int | None = None


@dataclass(frozen=True)
class Equation:
    """``diag_scale * mu[diag_modulus] * target = sum(terms)``, set by ``element`` (a label)."""

    target: str
    terms: tuple[Term, ...]
    element: str
    diag_scale: float = 1.0
    diag_modulus: int | None = None

    @property
    def explicit(self) -> bool:
        """True if the target needs no division."""
        return self.diag_scale == 1.0 and self.diag_modulus is None


@dataclass(frozen=True)
class Block:
    """Equations evaluated together: one, or the members of an algebraic loop."""

    equations: tuple[Equation, ...]
    loop: bool


@dataclass(frozen=True)
class StateSpec:
    """A state: what it is and the variable that is its time derivative.

    Attributes:
        name: ``p:NAME`` (I momentum), ``q:NAME`` (C displacement) or the integrator's name.
        kind: ``"momentum"``, ``"displacement"`` or ``"integrator"``.
        element: The I/C element's name, or the integrated junction's.
        rate: The bond variable equal to the state's derivative.
    """

    name: str
    kind: str
    element: str
    rate: str


@dataclass(frozen=True)
class Equations:
    """The causal graph's equations in evaluation order, with their states and inputs.

    Attributes:
        causality: The causal graph they came from.
        blocks: Equations in evaluation order.
        states: State vector layout.
        inputs: Input vector layout (source input names).
        moduli: Per modulus index, the MTF's `Modulus`.
        modulus_elements: Per modulus index, the MTF's label.
        ifield: True if dependent inertias are resolved as an I-field (see `ifield`).
        integral_inertias: Names of the integral I elements (the I-field's flows ``s{j}``).
        derivative_inertias: Names of the derivative I elements (efforts ``d{k}``).
    """

    causality: Causality
    blocks: tuple[Block, ...]
    states: tuple[StateSpec, ...]
    inputs: tuple[str, ...]
    moduli: tuple[Modulus, ...]
    modulus_elements: tuple[str, ...]
    ifield: bool
    integral_inertias: tuple[str, ...]
    derivative_inertias: tuple[str, ...]

    @property
    def equations(self) -> tuple[Equation, ...]:
        """All equations, flattened in evaluation order."""
        return tuple(eq for block in self.blocks for eq in block.equations)

    @property
    def loops(self) -> tuple[Block, ...]:
        """The algebraic loops."""
        return tuple(block for block in self.blocks if block.loop)

    @property
    def tables(self) -> tuple[ModulusTable, ...]:
        """The distinct modulus tables, in order of first use."""
        seen: dict[int, ModulusTable] = {}
        for modulus in self.moduli:
            seen.setdefault(id(modulus.table), modulus.table)
        return tuple(seen.values())

    def format(self) -> str:
        """The equations as text, one per line, with the element that sets each."""
        lines = []
        for block in self.blocks:
            prefix = "loop| " if block.loop else ""
            for eq in block.equations:
                diag = _coefficient_text(eq.diag_scale, eq.diag_modulus)
                left = eq.target if eq.explicit else f"{diag}*{eq.target}"
                right = " + ".join(
                    f"{_coefficient_text(t.scale, t.modulus)}*{t.var}" for t in eq.terms
                )
                lines.append(f"{prefix}{left} = {right or '0'}    [{eq.element}]")
        for state in self.states:
            lines.append(f"d({state.name})/dt = {state.rate}")
        return "\n".join(lines)

    def symbolic(
        self,
        states: Mapping[str, Any],
        inputs: Mapping[str, Any],
        moduli: Mapping[int, Any] | None = None,
    ) -> dict[str, Any]:
        """Every variable as a sympy expression, keyed by variable name.

        Args:
            states: Symbol per state name.
            inputs: Symbol per input name.
            moduli: Symbol or expression per modulus index (MTFs only).

        Returns:
            Variable name -> expression, including ``"d(STATE)/dt"`` for each state.
        """
        import sympy

        if self.ifield and self.derivative_inertias:
            raise BondGraphError("symbolic equations of an I-field graph are not supported")
        moduli = moduli or {}
        env: dict[str, Any] = {"1": sympy.Integer(1)}
        for i, spec in enumerate(self.states):
            env[f"x{i}"] = states[spec.name]
        for i, name in enumerate(self.inputs):
            env[f"u{i}"] = inputs[name]

        def coefficient(scale: float, modulus: int | None) -> Any:
            value = sympy.nsimplify(scale)
            return value if modulus is None else value * moduli[modulus]

        for block in self.blocks:
            if not block.loop:
                (eq,) = block.equations
                rhs = sum(
                    (coefficient(t.scale, t.modulus) * env[t.var] for t in eq.terms),
                    sympy.Integer(0),
                )
                env[eq.target] = rhs / coefficient(eq.diag_scale, eq.diag_modulus)
                continue
            unknowns = [sympy.Symbol(f"_{eq.target}") for eq in block.equations]
            local = {eq.target: u for eq, u in zip(block.equations, unknowns, strict=True)}
            rows = []
            for eq in block.equations:
                rhs = sum(
                    (
                        coefficient(t.scale, t.modulus) * local.get(t.var, env.get(t.var))
                        for t in eq.terms
                    ),
                    sympy.Integer(0),
                )
                rows.append(coefficient(eq.diag_scale, eq.diag_modulus) * local[eq.target] - rhs)
            solution = sympy.solve(rows, unknowns, dict=True)
            if len(solution) != 1:
                raise BondGraphError(_loop_message(block))
            for eq, unknown in zip(block.equations, unknowns, strict=True):
                env[eq.target] = sympy.simplify(solution[0][unknown])
        for spec in self.states:
            env[f"d({spec.name})/dt"] = env[spec.rate]
        return env


def _coefficient_text(scale: float, modulus: int | None) -> str:
    if modulus is None:
        return f"{scale:.6g}"
    return f"mu{modulus}" if scale == 1.0 else f"{scale:.6g}*mu{modulus}"


def _loop_message(block: Block) -> str:
    elements = sorted({eq.element for eq in block.equations})
    return (
        f"algebraic loop through {', '.join(elements)} cannot be resolved: "
        "its equations are singular"
    )


def build_equations(causality: Causality, *, ifield: bool = False) -> Equations:
    """The equations of ``causality``'s graph.

    Args:
        causality: A causally complete graph (`assign_causality`).
        ifield: Resolve I elements in derivative causality as an I-field
            (their efforts become inputs ``d{k}``, the integral I flows
            inputs ``s{j}``); otherwise derivative causality is an error.

    Raises:
        BondGraphError: derivative causality that is not resolved, naming the
            elements, or a zero divisor outside an algebraic loop.
    """
    graph = causality.graph
    derivative = [n for n, form in causality.storage.items() if form == "derivative"]
    if derivative and not ifield:
        labels = ", ".join(graph.element(n).label for n in derivative)
        raise BondGraphError(
            f"derivative causality at {labels}: these storage elements depend on others; "
            "add soft pads or resolve them as an I-field (the exact formulation)"
        )
    for name in derivative:
        if graph.element(name).kind == "C":
            raise BondGraphError(
                f"derivative causality at {graph.element(name).label}: only dependent "
                "inertias can be resolved algebraically"
            )
    integral_inertias = tuple(
        e.name for e in graph.elements if e.kind == "I" and causality.storage[e.name] == "integral"
    )
    derivative_inertias = tuple(n for n in derivative if graph.element(n).kind == "I")
    states: list[StateSpec] = []
    state_index: dict[str, int] = {}
    for kind, prefix, state_kind in (("I", "p", "momentum"), ("C", "q", "displacement")):
        for element in graph.elements:
            if element.kind == kind and causality.storage[element.name] == "integral":
                (bond,) = graph.bonds_of(element.name)
                state_index[element.name] = len(states)
                rate = f"e{bond.index}" if kind == "I" else f"f{bond.index}"
                states.append(StateSpec(f"{prefix}:{element.name}", state_kind, element.name, rate))
    inputs = graph.inputs()
    moduli: list[Modulus] = []
    modulus_elements: list[str] = []
    modulus_index: dict[str, int] = {}
    for element in graph.elements:
        if element.kind == "MTF" and element.modulus is not None:
            modulus_index[element.name] = len(moduli)
            moduli.append(element.modulus)
            modulus_elements.append(element.label)
    equations: list[Equation] = []
    junction_flow: dict[str, str] = {}
    for element in graph.elements:
        equations.extend(
            _element_equations(
                causality,
                element.name,
                state_index,
                inputs,
                modulus_index,
                integral_inertias if ifield else (),
                derivative_inertias,
                junction_flow,
            )
        )
    for state, junction in graph.integrators.items():
        states.append(StateSpec(state, "integrator", junction, junction_flow[junction]))
    blocks = _sort(equations)
    for block in blocks:
        if not block.loop:
            (eq,) = block.equations
            if eq.diag_scale == 0.0:
                raise BondGraphError(
                    f"{eq.element} divides by zero: its value is 0 but its causality inverts it"
                )
    return Equations(
        causality=causality,
        blocks=blocks,
        states=tuple(states),
        inputs=inputs,
        moduli=tuple(moduli),
        modulus_elements=tuple(modulus_elements),
        ifield=ifield,
        integral_inertias=integral_inertias,
        derivative_inertias=derivative_inertias,
    )


def _element_equations(
    causality: Causality,
    name: str,
    state_index: dict[str, int],
    inputs: tuple[str, ...],
    modulus_index: dict[str, int],
    ifield_flows: tuple[str, ...],
    derivative_inertias: tuple[str, ...],
    junction_flow: dict[str, str],
) -> list[Equation]:
    graph = causality.graph
    element = graph.element(name)
    label = element.label
    bonds = graph.bonds_of(name)
    kind = element.kind

    def e(b: int) -> str:
        return f"e{b}"

    def f(b: int) -> str:
        return f"f{b}"

    def source_term() -> Term:
        if element.input is not None:
            return Term(1.0, f"u{inputs.index(element.input)}")
        return Term(float(element.value or 0.0), "1")

    if kind in ("Se", "Sf", "I", "C", "R"):
        (bond,) = bonds
        b = bond.index
        sets_effort = causality.sets_effort(bond, name)
        if kind == "Se":
            return [Equation(e(b), (source_term(),), label)]
        if kind == "Sf":
            return [Equation(f(b), (source_term(),), label)]
        value = float(element.value or 0.0)
        if kind == "I":
            if not sets_effort:
                if name in ifield_flows:
                    return [Equation(f(b), (Term(1.0, f"s{ifield_flows.index(name)}"),), label)]
                return [Equation(f(b), (Term(1.0 / value, f"x{state_index[name]}"),), label)]
            return [Equation(e(b), (Term(1.0, f"d{derivative_inertias.index(name)}"),), label)]
        if kind == "C":
            return [Equation(e(b), (Term(1.0 / value, f"x{state_index[name]}"),), label)]
        if sets_effort:  # R in resistance causality
            return [Equation(e(b), (Term(value, f(b)),), label)]
        return [Equation(f(b), (Term(1.0, e(b)),), label, diag_scale=value)]
    if kind in ("TF", "MTF"):
        inbound = next(bd for bd in bonds if bd.head == name)
        outbound = next(bd for bd in bonds if bd.tail == name)
        a, c = inbound.index, outbound.index
        if kind == "TF":
            scale, modulus = float(element.value or 0.0), None
        else:
            scale, modulus = 1.0, modulus_index[name]
        if causality.sets_effort(inbound, name):  # e_in = m e_out, f_out = m f_in
            return [
                Equation(e(a), (Term(scale, e(c), modulus),), label),
                Equation(f(c), (Term(scale, f(a), modulus),), label),
            ]
        return [  # m e_out = e_in, m f_in = f_out
            Equation(e(c), (Term(1.0, e(a)),), label, diag_scale=scale, diag_modulus=modulus),
            Equation(f(a), (Term(1.0, f(c)),), label, diag_scale=scale, diag_modulus=modulus),
        ]
    # junctions: sign +1 for bonds pointing in, -1 for bonds pointing out
    sign = {bd.index: (1.0 if bd.head == name else -1.0) for bd in bonds}
    if kind == "0":
        (key,) = [bd for bd in bonds if not causality.sets_effort(bd, name)]
        common, summed = e, f
    else:
        (key,) = [bd for bd in bonds if causality.sets_effort(bd, name)]
        common, summed = f, e
        junction_flow[name] = f(key.index)
    k = key.index
    out = [
        Equation(common(bd.index), (Term(1.0, common(k)),), label) for bd in bonds if bd is not key
    ]
    out.append(
        Equation(
            summed(k),
            tuple(
                Term(-sign[bd.index] / sign[k], summed(bd.index)) for bd in bonds if bd is not key
            ),
            label,
        )
    )
    return out


def _sort(equations: list[Equation]) -> tuple[Block, ...]:
    """Evaluation order by Tarjan's strongly connected components (dependencies first)."""
    by_target = {eq.target: eq for eq in equations}
    deps = {
        eq.target: [t.var for t in eq.terms if t.var in by_target and t.var != eq.target]
        for eq in equations
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    blocks: list[Block] = []
    counter = 0
    for root in by_target:  # iterative Tarjan, so deep graphs do not hit the recursion limit
        if root in index:
            continue
        work: list[tuple[str, int]] = [(root, 0)]
        while work:
            node, child = work.pop()
            if child == 0:
                index[node] = low[node] = counter
                counter += 1
                stack.append(node)
                on_stack.add(node)
            recurse = False
            children = deps[node]
            while child < len(children):
                nxt = children[child]
                child += 1
                if nxt not in index:
                    work.append((node, child))
                    work.append((nxt, 0))
                    recurse = True
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            if recurse:
                continue
            if low[node] == index[node]:
                members = []
                while True:
                    top = stack.pop()
                    on_stack.discard(top)
                    members.append(top)
                    if top == node:
                        break
                members.reverse()
                blocks.append(Block(tuple(by_target[m] for m in members), loop=len(members) > 1))
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
    return tuple(blocks)
