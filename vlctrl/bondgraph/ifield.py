r"""Dependent inertias resolved algebraically: the I-field of the exact formulation.

When the SCAP leaves I elements in derivative causality (the CG masses and
rod inertias of an arm whose joint inertias took integral causality), their
flows are fixed by the junction structure as linear functions of the
integral I flows s:

    f_d = T(x) s,     T built from the MTF moduli (paths through the junctions),

and by power continuity their efforts reach the integral I's through -T^T.
With M_s, M_d the diagonal integral and dependent inertias, the pair is one
I-field with momentum p = M(x) s, M = M_s + T^T M_d T (the mass matrix), and

    p' = e_s0 + T'^T M_d f_d,

where e_s0 is the effort on the integral I's with the dependent efforts set
to zero (sources, resistances, compliances only) and T' = dT/dt comes from
the moduli's rates. This module derives T symbolically from the equations,
as a sum of monomials in the moduli, and checks the power-continuity claim
(the coefficient of each dependent effort in each integral effort is -T^T)
rather than assuming it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from vlctrl.bondgraph.equations import Equation, Equations
from vlctrl.errors import BondGraphError

__all__ = ["IFieldMap", "derive_ifield"]

Monomial = tuple[tuple[int, int], ...]  # ((modulus index, power), ...), sorted
Poly = dict[Monomial, float]
LinearForm = dict[str, Poly]  # base variable -> coefficient polynomial


def _mono_mul(a: Monomial, b: Monomial) -> Monomial:
    powers: dict[int, int] = dict(a)
    for k, p in b:
        powers[k] = powers.get(k, 0) + p
    return tuple(sorted((k, p) for k, p in powers.items() if p != 0))


def _poly_scale(poly: Poly, scale: float, mono: Monomial) -> Poly:
    return {_mono_mul(m, mono): c * scale for m, c in poly.items()}


def _poly_add(into: Poly, other: Poly) -> None:
    for m, c in other.items():
        into[m] = into.get(m, 0.0) + c
        if into[m] == 0.0:
            del into[m]


def _polys_equal(a: Poly, b: Poly, tol: float = 1e-12) -> bool:
    keys = set(a) | set(b)
    scale = max([abs(v) for v in (*a.values(), *b.values())] + [1.0])
    return all(abs(a.get(k, 0.0) - b.get(k, 0.0)) <= tol * scale for k in keys)


@dataclass(frozen=True)
class IFieldMap:
    """T(x) of the I-field, as monomials in the moduli, and generated code that uses it.

    Attributes:
        entries: Per (dependent k, integral j), the polynomial T[k, j].
        shape: (number of dependent, number of integral inertias).
        source: Python source of four functions of the moduli ``m_`` (and
            their rates ``r_``): ``_t(m_)`` and ``_dt(m_, r_)`` give T and dT/dt
            row-major; ``_mass(m_)`` the mass matrix M = M_s + T^T M_d T
            row-major; ``_solve(m_, p_)`` the flows s = M^-1 p (an unrolled
            Cholesky); ``_correction(m_, r_, f_)`` the vector T'^T M_d f_d for
            dependent flows ``f_``.
    """

    entries: dict[tuple[int, int], Poly]
    shape: tuple[int, int]
    source: str

    def functions(self) -> dict[str, Callable[..., list[float]]]:
        """The compiled functions by name (``_t``, ``_dt``, ``_mass``, ``_correction``)."""
        namespace: dict[str, object] = {"_sqrt": math.sqrt}
        exec(compile(self.source, "<ifield>", "exec"), namespace)
        names = ("_t", "_dt", "_mass", "_solve", "_correction")
        return {name: namespace[name] for name in names}  # type: ignore[misc]


def derive_ifield(equations: Equations) -> IFieldMap:
    """T of ``equations`` (built with ``ifield=True``), checked; BondGraphError if not an I-field.

    Raises:
        BondGraphError: a dependent inertia's flow depends on something other
            than the integral I flows (a source, a resistance, an algebraic
            loop), or its effort does not reach the integral I's as -T^T.
    """
    graph = equations.causality.graph
    by_target: dict[str, Equation] = {}
    in_loop: set[str] = set()
    for block in equations.blocks:
        for eq in block.equations:
            by_target[eq.target] = eq
            if block.loop:
                in_loop.add(eq.target)
    forms: dict[str, LinearForm] = {}

    def form_of(var: str) -> LinearForm:
        if var in forms:
            return forms[var]
        eq = by_target.get(var)
        if eq is None:  # a base variable
            return {var: {(): 1.0}}
        if var in in_loop:
            raise BondGraphError(
                f"{eq.element} is in an algebraic loop; the I-field resolution needs the "
                "dependent inertias outside loops"
            )
        out: LinearForm = {}
        diag = () if eq.diag_modulus is None else ((eq.diag_modulus, -1),)
        for term in eq.terms:
            mono = () if term.modulus is None else ((term.modulus, 1),)
            for base, poly in form_of(term.var).items():
                scaled = _poly_scale(_poly_scale(poly, term.scale, mono), 1.0 / eq.diag_scale, diag)
                _poly_add(out.setdefault(base, {}), scaled)
        forms[var] = {k: v for k, v in out.items() if v}
        return forms[var]

    n_dep = len(equations.derivative_inertias)
    n_int = len(equations.integral_inertias)
    entries: dict[tuple[int, int], Poly] = {}
    for k, name in enumerate(equations.derivative_inertias):
        (bond,) = graph.bonds_of(name)
        flow = form_of(f"f{bond.index}")
        for base, poly in flow.items():
            if not (base.startswith("s") and base[1:].isdigit()):
                raise BondGraphError(
                    f"{graph.element(name).label} is in derivative causality but its flow "
                    f"depends on {base!r}, not only on the integral inertias' flows; it cannot "
                    "be resolved as an I-field"
                )
            entries[(k, int(base[1:]))] = poly
    for j, name in enumerate(equations.integral_inertias):
        (bond,) = graph.bonds_of(name)
        effort = form_of(f"e{bond.index}")
        for k, dep in enumerate(equations.derivative_inertias):
            coupling = effort.get(f"d{k}", {})
            expected = _poly_scale(entries.get((k, j), {}), -1.0, ())
            if not _polys_equal(coupling, expected):
                raise BondGraphError(
                    f"the effort of {graph.element(dep).label} does not reach "
                    f"{graph.element(name).label} as the transpose of its flow map; the junction "
                    "structure is not power-continuous there"
                )
    masses = {e.name: float(e.value or 0.0) for e in graph.elements if e.kind == "I"}
    m_int = [masses[name] for name in equations.integral_inertias]
    m_dep = [masses[name] for name in equations.derivative_inertias]
    return IFieldMap(
        entries=entries,
        shape=(n_dep, n_int),
        source=_ifield_source(entries, n_dep, n_int, m_int, m_dep),
    )


def _ifield_source(
    entries: dict[tuple[int, int], Poly],
    n_dep: int,
    n_int: int,
    m_int: list[float],
    m_dep: list[float],
) -> str:
    nonzero = sorted(key for key, poly in entries.items() if poly)
    t_code = {key: _poly_code(entries[key]) for key in nonzero}
    dt_code = {key: _poly_rate_code(entries[key]) for key in nonzero}

    def dense(codes: dict[tuple[int, int], str]) -> str:
        return ", ".join(codes.get((k, j), "0.0") for k in range(n_dep) for j in range(n_int))

    lines = ["def _t(m_):", f"    return [{dense(t_code)}]", ""]
    lines += ["def _dt(m_, r_):", f"    return [{dense(dt_code)}]", ""]
    lines.append("def _mass(m_):")
    for (k, j), code in t_code.items():
        lines.append(f"    t{k}_{j} = {code}")
    mass = []
    for i in range(n_int):
        for j in range(n_int):
            parts = [repr(m_int[i])] if i == j else []
            for k in range(n_dep):
                if (k, i) in t_code and (k, j) in t_code:
                    parts.append(f"{m_dep[k]!r}*t{k}_{i}*t{k}_{j}")
            mass.append(" + ".join(parts) or "0.0")
    lines += [f"    return [{', '.join(mass)}]", ""]
    # s = M^-1 p by an unrolled Cholesky factorisation (M is symmetric positive definite)
    lines.append("def _solve(m_, p_):")
    for (k, j), code in t_code.items():
        lines.append(f"    t{k}_{j} = {code}")
    for i in range(n_int):
        for j in range(i + 1):
            lines.append(f"    a{i}_{j} = {mass[i * n_int + j]}")
    for i in range(n_int):
        for j in range(i + 1):
            acc = " - ".join([f"a{i}_{j}"] + [f"l{i}_{k}*l{j}_{k}" for k in range(j)])
            if i == j:
                lines.append(f"    l{i}_{i} = _sqrt({acc})")
            else:
                lines.append(f"    l{i}_{j} = ({acc}) / l{j}_{j}")
    for i in range(n_int):
        acc = " - ".join([f"p_[{i}]"] + [f"l{i}_{k}*y{k}" for k in range(i)])
        lines.append(f"    y{i} = ({acc}) / l{i}_{i}")
    for i in reversed(range(n_int)):
        acc = " - ".join([f"y{i}"] + [f"l{k}_{i}*s{k}" for k in range(i + 1, n_int)])
        lines.append(f"    s{i} = ({acc}) / l{i}_{i}")
    lines += [f"    return [{', '.join(f's{i}' for i in range(n_int))}]", ""]
    lines.append("def _correction(m_, r_, f_):")
    used = sorted({k for k, _ in dt_code})
    for k in used:
        lines.append(f"    g{k} = {m_dep[k]!r}*f_[{k}]")
    for (k, j), code in dt_code.items():
        if code != "0.0":
            lines.append(f"    dt{k}_{j} = {code}")
    correction = []
    for j in range(n_int):
        parts = [f"dt{k}_{j}*g{k}" for k in range(n_dep) if dt_code.get((k, j), "0.0") != "0.0"]
        correction.append(" + ".join(parts) or "0.0")
    lines.append(f"    return [{', '.join(correction)}]")
    return "\n".join(lines) + "\n"


def _mono_code(mono: Monomial) -> list[str]:
    factors = []
    for k, p in mono:
        if p > 0:
            factors.extend([f"m_[{k}]"] * p)
        else:
            factors.extend([f"(1.0/m_[{k}])"] * (-p))
    return factors


def _poly_code(poly: Poly) -> str:
    if not poly:
        return "0.0"
    parts = ["*".join([repr(c), *_mono_code(m)]) for m, c in sorted(poly.items())]
    return " + ".join(parts)


def _poly_rate_code(poly: Poly) -> str:
    """d/dt of the polynomial by the product rule, with r_[k] = d(m_[k])/dt."""
    parts = []
    for mono, c in sorted(poly.items()):
        for k, p in mono:
            rest = _mono_mul(mono, ((k, -1),))
            parts.append("*".join([repr(c * p), f"r_[{k}]", *_mono_code(rest)]))
    return " + ".join(parts) if parts else "0.0"
