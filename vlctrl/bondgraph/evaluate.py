r"""Numeric evaluation of a bond graph's equations: state derivatives and bond values.

`compile_system` turns `Equations` into a `System`: the equations become the
bodies of generated Python functions (one scalar assignment per bond
variable, in causal order, algebraic loops as a small linear solve; only
what the outputs need), which is what keeps a right-hand side of a 5-link
arm at tens of microseconds. The moduli are evaluated once per call from
their tables.

With an I-field (the exact formulation), each evaluation first assembles the
mass matrix M = M_s + T^T M_d T from the moduli, solves M s = p for the
integral flows, runs the equations, and adds T'^T M_d f_d to the momentum
rates (`vlctrl.bondgraph.ifield`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from operator import itemgetter

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlctrl.bondgraph.causality import assign_causality
from vlctrl.bondgraph.equations import Block, Equations, Term, build_equations
from vlctrl.bondgraph.graph import BondGraph
from vlctrl.bondgraph.ifield import derive_ifield
from vlctrl.errors import BondGraphError

__all__ = ["BondValues", "System", "compile_graph", "compile_system"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BondValues:
    """Effort and flow on every bond at one instant, with lookups by element name."""

    graph: BondGraph
    effort: FloatArray
    flow: FloatArray

    def _bond(self, name: str) -> int:
        bonds = self.graph.bonds_of(name)
        if len(bonds) != 1:
            raise BondGraphError(f"{self.graph.element(name).label} is not a one-port")
        return bonds[0].index

    def effort_of(self, name: str) -> float:
        """Effort on the bond of one-port ``name``."""
        return float(self.effort[self._bond(name)])

    def flow_of(self, name: str) -> float:
        """Flow on the bond of one-port ``name``."""
        return float(self.flow[self._bond(name)])

    def junction_flow(self, name: str) -> float:
        """Common flow of 1-junction ``name``."""
        element = self.graph.element(name)
        if element.kind != "1":
            raise BondGraphError(f"{element.label} is not a 1-junction")
        return float(self.flow[self.graph.bonds_of(name)[0].index])

    def junction_effort(self, name: str) -> float:
        """Common effort of 0-junction ``name``."""
        element = self.graph.element(name)
        if element.kind != "0":
            raise BondGraphError(f"{element.label} is not a 0-junction")
        return float(self.effort[self.graph.bonds_of(name)[0].index])


def _solve_loop(matrix: list[list[float]], rhs: list[float], message: str) -> list[float]:
    try:
        solution = np.linalg.solve(np.array(matrix), np.array(rhs))
    except np.linalg.LinAlgError:
        raise BondGraphError(message) from None
    if not np.all(np.isfinite(solution)):
        raise BondGraphError(message)
    return [float(v) for v in solution]


def _picker(indices: Sequence[int]) -> Callable[[Sequence[float]], tuple[float, ...]]:
    """A fast ``lambda x: tuple(x[i] for i in indices)``."""
    if not indices:
        return lambda _x: ()
    if len(indices) == 1:
        (only,) = indices
        return lambda x: (x[only],)
    return itemgetter(*indices)


def _coefficient_code(scale: float, modulus: int | None) -> str:
    if modulus is None:
        return repr(scale)
    return f"m_[{modulus}]" if scale == 1.0 else f"{scale!r}*m_[{modulus}]"


def _var_code(var: str) -> str:
    if var == "1":
        return "1.0"
    kind, index = var[0], var[1:]
    if kind in "xusd":
        return f"{kind}_[{index}]"
    return var


def _sum_code(terms: Sequence[Term], skip: Mapping[str, int] | None = None) -> str:
    code = ""
    for term in terms:
        if skip is not None and term.var in skip:
            continue
        var = _var_code(term.var)
        negative = term.scale < 0
        magnitude = -term.scale if negative else term.scale
        if term.modulus is None and magnitude == 1.0:
            part = var
        else:
            part = f"{_coefficient_code(magnitude, term.modulus)}*{var}"
        if not code:
            code = f"-{part}" if negative else part
        else:
            code += f" - {part}" if negative else f" + {part}"
    return code or "0.0"


def _needed(equations: Equations, outputs: Sequence[str]) -> set[str]:
    """Targets the outputs depend on (dead-code elimination)."""
    by_target = {eq.target: (eq, block) for block in equations.blocks for eq in block.equations}
    needed: set[str] = set()
    todo = [v for v in outputs if v in by_target]
    while todo:
        var = todo.pop()
        if var in needed:
            continue
        needed.add(var)
        eq, block = by_target[var]
        members = [m.target for m in block.equations] if block.loop else []
        for dep in [t.var for t in eq.terms] + members:
            if dep in by_target and dep not in needed:
                todo.append(dep)
    return needed


def _block_code(block: Block, index: int) -> list[str]:
    if not block.loop:
        (eq,) = block.equations
        rhs = _sum_code(eq.terms)
        if eq.explicit:
            return [f"    {eq.target} = {rhs}"]
        return [
            f"    {eq.target} = ({rhs}) / ({_coefficient_code(eq.diag_scale, eq.diag_modulus)})"
        ]
    targets = [eq.target for eq in block.equations]
    position = {t: i for i, t in enumerate(targets)}
    rows: list[str] = []
    sums: list[str] = []
    for eq in block.equations:
        row = ["0.0"] * len(targets)
        row[position[eq.target]] = _coefficient_code(eq.diag_scale, eq.diag_modulus)
        for term in eq.terms:
            if term.var in position:
                coefficient = _coefficient_code(-term.scale, term.modulus)
                j = position[term.var]
                row[j] = coefficient if row[j] == "0.0" else f"{row[j]} + {coefficient}"
        rows.append("[" + ", ".join(row) + "]")
        sums.append(_sum_code(eq.terms, skip=position))
    return [
        f"    {', '.join(targets)}, = _solve_loop([{', '.join(rows)}], "
        f"[{', '.join(sums)}], _LOOP_MESSAGES[{index}])"
    ]


def _body(equations: Equations, outputs: Sequence[str]) -> list[str]:
    """The statements that compute ``outputs``, in causal order."""
    needed = _needed(equations, outputs)
    lines: list[str] = []
    for index, block in enumerate(equations.blocks):
        if any(eq.target in needed for eq in block.equations):
            lines.extend(_block_code(block, index))
    return lines


def _generate(equations: Equations, outputs: Sequence[str], name: str) -> str:
    lines = [f"def {name}(x_, u_, m_, s_, d_):", *_body(equations, outputs)]
    lines.append("    return [" + ", ".join(_var_code(v) for v in outputs) + "]")
    return "\n".join(lines)


def _generate_derivative(
    equations: Equations,
    dep_flows: Sequence[str],
    table_rates: Sequence[str] | None,
    momentum_states: Sequence[int],
) -> str:
    """``_derivative(x_, u_)``: moduli, I-field solve, equations and correction in one function.

    ``table_rates`` are the rate variables of the one modulus table's states
    (None without an I-field); the namespace supplies ``_moduli``,
    ``_moduli_rates``, ``_solve``, ``_pick_p`` and ``_correction``.
    """
    rates = [s.rate for s in equations.states]
    lines = ["def _derivative(x_, u_):", "    m_ = _moduli(x_)"]
    if table_rates is None:
        lines.append("    s_ = d_ = ()")
        lines.extend(_body(equations, rates))
        lines.append("    return [" + ", ".join(_var_code(v) for v in rates) + "]")
        return "\n".join(lines)
    lines.append("    s_ = _solve(m_, _pick_p(x_))")
    lines.append("    d_ = _ZEROS")
    lines.extend(_body(equations, [*rates, *dep_flows]))
    lines.append(f"    r_ = _moduli_rates(x_, [{', '.join(table_rates)}])")
    lines.append(f"    c_ = _correction(m_, r_, [{', '.join(dep_flows)}])")
    out = []
    for i, rate in enumerate(rates):
        code = _var_code(rate)
        if i in momentum_states:
            code = f"{code} + c_[{momentum_states.index(i)}]"
        out.append(code)
    lines.append("    return [" + ", ".join(out) + "]")
    return "\n".join(lines)


class System:
    """A compiled bond graph: state derivatives and bond values as functions of (x, u).

    Attributes:
        equations: The equations it evaluates.
        graph: Their graph.
        state_names: Layout of ``x``.
        input_names: Layout of ``u``.
        source: The generated Python source (for inspection).
    """

    def __init__(self, equations: Equations) -> None:
        self.equations = equations
        self.graph = equations.causality.graph
        self.state_names = tuple(s.name for s in equations.states)
        self.input_names = equations.inputs
        position = {s.name: i for i, s in enumerate(equations.states)}
        self._n_states = len(equations.states)
        self._n_bonds = len(self.graph.bonds)
        self._tables = equations.tables
        self._table_states: list[list[int]] = []
        for table in self._tables:
            missing = [s for s in table.states if s not in position]
            if missing:
                raise BondGraphError(
                    f"a modulus of {self._label_of_table(table)} depends on {missing[0]!r}, "
                    "which is not a state of the graph (add it with integrate_flow)"
                )
            self._table_states.append([position[s] for s in table.states])
        self._table_pickers = [_picker(idx) for idx in self._table_states]
        offsets, total = {}, 0
        for table in self._tables:
            offsets[id(table)] = total
            total += table.size
        # modulus index -> position in the concatenated table values (None: identity)
        modulus_position = [offsets[id(m.table)] + m.index for m in equations.moduli]
        self._modulus_position: list[int] | None = (
            None if modulus_position == list(range(total)) else modulus_position
        )
        rates = [s.rate for s in equations.states]
        dep_flows = [f"f{self.graph.bonds_of(n)[0].index}" for n in equations.derivative_inertias]
        bond_range = range(self._n_bonds)
        loop_messages = [
            "algebraic loop through "
            + ", ".join(sorted({eq.element for eq in block.equations}))
            + " cannot be resolved: its equations are singular"
            for block in equations.blocks
        ]
        self.source = "\n\n".join(
            [
                _generate(equations, rates + dep_flows, "_rates"),
                _generate(
                    equations,
                    [f"e{b}" for b in bond_range] + [f"f{b}" for b in bond_range],
                    "_values",
                ),
                _generate(equations, [f"f{b}" for b in bond_range], "_flows"),
            ]
        )
        namespace: dict[str, object] = {"_solve_loop": _solve_loop, "_LOOP_MESSAGES": loop_messages}
        exec(compile(self.source, f"<bondgraph {self.graph.name}>", "exec"), namespace)
        self._rates_fn: Callable[..., list[float]] = namespace["_rates"]  # type: ignore[assignment]
        self._values_fn: Callable[..., list[float]] = namespace["_values"]  # type: ignore[assignment]
        self._flows_fn: Callable[..., list[float]] = namespace["_flows"]  # type: ignore[assignment]
        self._n_dep = len(equations.derivative_inertias)
        self._n_int = len(equations.integral_inertias)
        self._zeros_dep = [0.0] * self._n_dep
        self.ifield = derive_ifield(equations) if equations.ifield else None
        single = self._bind_moduli(namespace)
        table_rates: list[str] | None = None
        momentum_states: list[int] = []
        if self.ifield is not None:
            self.source += "\n\n" + self.ifield.source
            functions = self.ifield.functions()
            self._t_fn, self._dt_fn = functions["_t"], functions["_dt"]
            self._mass_fn, self._correction_fn = functions["_mass"], functions["_correction"]
            self._solve_fn = functions["_solve"]
            masses = {e.name: float(e.value or 0.0) for e in self.graph.elements if e.kind == "I"}
            self._m_int = np.array([masses[n] for n in equations.integral_inertias])
            self._m_dep = np.array([masses[n] for n in equations.derivative_inertias])
            self._momentum_idx = [position[f"p:{n}"] for n in equations.integral_inertias]
            self._pick_momenta = _picker(self._momentum_idx)
            momentum_states = self._momentum_idx
            # the moduli's rates need the rates of every state any table reads
            self._rate_states = (
                list(self._table_states[0])
                if single
                else sorted({i for idx in self._table_states for i in idx})
            )
            table_rates = [equations.states[i].rate for i in self._rate_states]
            namespace.update(
                _solve=self._solve_fn,
                _pick_p=self._pick_momenta,
                _correction=self._correction_fn,
                _ZEROS=self._zeros_dep,
            )
        self._fast_moduli: Callable[[list[float]], Sequence[float]] = namespace["_moduli"]  # type: ignore[assignment]
        fused = _generate_derivative(equations, dep_flows, table_rates, momentum_states)
        self.source += "\n\n" + fused
        exec(compile(fused, f"<bondgraph {self.graph.name} derivative>", "exec"), namespace)
        self._derivative_fn: Callable[..., list[float]] = namespace["_derivative"]  # type: ignore[assignment]

    def _bind_moduli(self, namespace: dict[str, object]) -> bool:
        """Put ``_moduli(x)`` and ``_moduli_rates(x, rates)`` into the generated code's namespace.

        One table (the common case) is called directly, reordered only if
        the MTFs were made in another order than the table lists them.
        Returns True for one table.
        """
        if len(self._tables) == 1:
            (table,) = self._tables
            pick = self._table_pickers[0]
            values, rates_of = table.values, table.rates
            order = self._modulus_position
            if order is None:
                namespace["_moduli"] = lambda x: values(pick(x))
                namespace["_moduli_rates"] = lambda x, r: rates_of(pick(x), r)
            else:
                reorder = itemgetter(*order) if len(order) > 1 else (lambda v: (v[order[0]],))
                namespace["_moduli"] = lambda x: reorder(values(pick(x)))
                namespace["_moduli_rates"] = lambda x, r: reorder(rates_of(pick(x), r))
            return True
        if not self._tables:
            namespace["_moduli"] = lambda x: []
            namespace["_moduli_rates"] = lambda x, r: []
        else:
            namespace["_moduli"] = self._moduli
            namespace["_moduli_rates"] = self._moduli_rates_of_rates
        return False

    def _label_of_table(self, table: object) -> str:
        for modulus, label in zip(
            self.equations.moduli, self.equations.modulus_elements, strict=True
        ):
            if modulus.table is table:
                return label
        return "an MTF"  # pragma: no cover

    # -- pieces -------------------------------------------------------------

    def _moduli(self, x: list[float]) -> list[float]:
        values: list[float] = []
        for table, pick in zip(self._tables, self._table_pickers, strict=True):
            values.extend(table.values(pick(x)))
        if self._modulus_position is None:
            return values
        return [values[i] for i in self._modulus_position]

    def _moduli_rates(self, x: list[float], xdot: list[float]) -> list[float]:
        values: list[float] = []
        for table, pick in zip(self._tables, self._table_pickers, strict=True):
            values.extend(table.rates(pick(x), pick(xdot)))
        if self._modulus_position is None:
            return values
        return [values[i] for i in self._modulus_position]

    def _moduli_rates_of_rates(self, x: list[float], table_rates: list[float]) -> list[float]:
        """Moduli rates given only the rates of the states the tables read (`_rate_states`)."""
        xdot = [0.0] * self._n_states
        for i, rate in zip(self._rate_states, table_rates, strict=True):
            xdot[i] = rate
        return self._moduli_rates(x, xdot)

    def moduli(self, x: ArrayLike) -> FloatArray:
        """Every MTF modulus at state ``x``, by modulus index."""
        return np.array(self._moduli(np.asarray(x, dtype=float).tolist()))

    def mass_matrix(self, x: ArrayLike) -> FloatArray:
        """The I-field's mass matrix M = M_s + T^T M_d T at ``x``."""
        if self.ifield is None:
            raise BondGraphError(f"{self.graph.name} has no I-field")
        mu = self._moduli(np.asarray(x, dtype=float).tolist())
        return np.array(self._mass_fn(mu)).reshape(self._n_int, self._n_int)

    def _integral_flows(self, x: list[float], mu: list[float]) -> list[float]:
        """s = M^-1 p for the I-field."""
        return self._solve_fn(mu, self._pick_momenta(x))

    # -- what callers want ----------------------------------------------------

    def derivative(self, x: ArrayLike, u: ArrayLike = ()) -> FloatArray:
        """dx/dt at state ``x`` with inputs ``u`` held."""
        try:
            out = self._derivative_fn(
                np.asarray(x, dtype=float).tolist(), np.asarray(u, dtype=float).tolist()
            )
        except ZeroDivisionError:
            raise BondGraphError(self._zero_division_message()) from None
        return np.array(out)

    def flows(self, x: ArrayLike, u: ArrayLike = ()) -> FloatArray:
        """Flow of every bond at ``x``, ``u`` (cheaper than `bond_values`)."""
        x_list = np.asarray(x, dtype=float).tolist()
        u_list = np.asarray(u, dtype=float).tolist() or [0.0] * len(self.input_names)
        try:
            mu = list(self._fast_moduli(x_list))
            flows = self._integral_flows(x_list, mu) if self.ifield is not None else ()
            out = self._flows_fn(x_list, u_list, mu, flows, self._zeros_dep)
        except ZeroDivisionError:
            raise BondGraphError(self._zero_division_message()) from None
        return np.array(out)

    def bond_values(self, x: ArrayLike, u: ArrayLike = ()) -> BondValues:
        """Effort and flow of every bond at ``x``, ``u``.

        With an I-field, the dependent inertias' efforts are their true
        d(m f)/dt (from the accelerations), so every effort is the physical one.
        """
        x_list = np.asarray(x, dtype=float).tolist()
        u_list = np.asarray(u, dtype=float).tolist()
        try:
            mu = list(self._fast_moduli(x_list))
            if self.ifield is None:
                out = self._values_fn(x_list, u_list, mu, (), ())
            else:
                flows, efforts = self._dependent_efforts(x_list, u_list, mu)
                out = self._values_fn(x_list, u_list, mu, flows, efforts)
        except ZeroDivisionError:
            raise BondGraphError(self._zero_division_message()) from None
        values = np.array(out)
        return BondValues(self.graph, values[: self._n_bonds], values[self._n_bonds :])

    def _dependent_efforts(
        self, x: list[float], u: list[float], mu: list[float]
    ) -> tuple[list[float], list[float]]:
        """s, and e_d = M_d d(f_d)/dt = M_d (T s' + T' s) with s' = M^-1 (e_s0 - T^T M_d T' s)."""
        flows = self._integral_flows(x, mu)
        mass = np.array(self._mass_fn(mu)).reshape(self._n_int, self._n_int)
        out = self._rates_fn(x, u, mu, flows, self._zeros_dep)
        rates = out[: self._n_states]
        mu_rates = self._moduli_rates(x, rates)
        t = np.array(self._t_fn(mu)).reshape(self._n_dep, self._n_int)
        dt = np.array(self._dt_fn(mu, mu_rates)).reshape(self._n_dep, self._n_int)
        s = np.array(flows)
        effort0 = np.array([rates[i] for i in self._momentum_idx])
        accel = np.linalg.solve(mass, effort0 - t.T @ (self._m_dep * (dt @ s)))
        return flows, (self._m_dep * (t @ accel + dt @ s)).tolist()

    def state_from(
        self,
        values: Mapping[str, float] | None = None,
        flows: Mapping[str, float] | None = None,
    ) -> FloatArray:
        """A state vector: named states from ``values``, I momenta from I flows ``flows``.

        Unnamed states are zero. With an I-field, ``flows`` gives the integral
        I flows and the momenta are p = M(x) s at the displacements given.
        """
        x = np.zeros(self._n_states)
        position = {name: i for i, name in enumerate(self.state_names)}
        for name, value in (values or {}).items():
            if name not in position:
                raise BondGraphError(f"{self.graph.name} has no state {name!r}")
            x[position[name]] = value
        if not flows:
            return x
        integral = self.equations.integral_inertias
        s = np.zeros(self._n_int)
        for name, flow in flows.items():
            if name not in integral:
                raise BondGraphError(f"{name!r} is not an inertia in integral causality")
            s[integral.index(name)] = flow
        if self.ifield is None:
            masses = {e.name: float(e.value or 0.0) for e in self.graph.elements if e.kind == "I"}
            for j, name in enumerate(integral):
                x[position[f"p:{name}"]] = masses[name] * s[j]
        else:
            x[self._momentum_idx] = self.mass_matrix(x) @ s
        return x

    def _zero_division_message(self) -> str:
        inverted = sorted({eq.element for eq in self.equations.equations if not eq.explicit})
        return (
            "division by zero: a modulus or resistance in inverted causality is zero "
            f"(inverted: {', '.join(inverted) or 'none'})"
        )


def compile_system(equations: Equations) -> System:
    """The `System` evaluating ``equations``."""
    return System(equations)


def compile_graph(graph: BondGraph, *, ifield: bool = False) -> System:
    """SCAP, equations and compilation in one call (see `build_equations` for ``ifield``)."""
    return System(build_equations(assign_causality(graph), ifield=ifield))
