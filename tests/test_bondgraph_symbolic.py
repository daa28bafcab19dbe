"""The generated equations of small graphs against BondGraphTools' symbolic ones.

BondGraphTools (PyPI ``bondgraphtools``, in the dev extra) derives a graph's
equations symbolically with its own algebra; ours come from the SCAP and
`build_equations`. Both are solved for the state derivatives and compared
with sympy.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_bondgraph import lever, mass_spring_damper, two_masses

from vlctrl.bondgraph import assign_causality, build_equations, compile_system

sympy = pytest.importorskip("sympy")  # comes with BondGraphTools (the dev extra)
bgt = pytest.importorskip("BondGraphTools")


def bgt_model(kind: str) -> object:
    model = bgt.new(name=kind)
    parts: dict[str, object] = {}

    def add(*components: tuple[str, str, float | None]) -> None:
        for component, name, value in components:
            parts[name] = bgt.new(component, name=name, value=value)
            bgt.add(model, parts[name])

    if kind == "msd":
        add(("Se", "F", None), ("1", "v", None), ("I", "m", 2.0), ("C", "k", 0.5), ("R", "c", 3.0))
        links = [("F", "v"), ("v", "m"), ("v", "k"), ("v", "c")]
    elif kind == "lever":
        add(("Se", "F", None), ("1", "a", None), ("R", "r", 0.7), ("1", "b", None))
        add(("I", "m", 2.0), ("C", "k", 0.25))
        add(("TF", "lever", 1.0 / 3.0))  # BondGraphTools' r is the effort ratio, ours the flow's
        links = [("F", "a"), ("a", "r"), ("b", "m"), ("b", "k")]
        bgt.connect(parts["a"], (parts["lever"], 0))
        bgt.connect((parts["lever"], 1), parts["b"])
    else:
        add(("Se", "F", None), ("1", "v1", None), ("I", "m1", 1.5), ("R", "r1", 0.2))
        add(("0", "spring", None), ("C", "k", 0.1), ("1", "v2", None), ("I", "m2", 0.5))
        add(("R", "r2", 0.3))
        links = [
            ("F", "v1"),
            ("v1", "m1"),
            ("v1", "r1"),
            ("v1", "spring"),
            ("spring", "k"),
            ("spring", "v2"),
            ("v2", "m2"),
            ("v2", "r2"),
        ]
    for tail, head in links:
        bgt.connect(parts[tail], parts[head])
    return model


@pytest.mark.parametrize(
    ("kind", "build"), [("msd", mass_spring_damper), ("lever", lever), ("two", two_masses)]
)
def test_equations_match_bondgraphtools_symbolically(kind: str, build) -> None:  # type: ignore[no-untyped-def]
    model = bgt_model(kind)
    relations = model.constitutive_relations  # type: ignore[attr-defined]
    symbols = {s.name: s for r in relations for s in r.free_symbols}
    dx = [symbols[f"dx_{i}"] for i in range(len(model.state_vars))]  # type: ignore[attr-defined]
    (theirs,) = sympy.solve(relations, dx, dict=True)
    # name our states and inputs with BondGraphTools' symbols
    states, inputs = {}, {}
    for key, (component, var) in model.state_vars.items():  # type: ignore[attr-defined]
        prefix = "p" if var.startswith("p") else "q"
        states[f"{prefix}:{component.name}"] = symbols[key]
    for key, (component, _var) in model.control_vars.items():  # type: ignore[attr-defined]
        inputs[component.name] = symbols[key]
    equations = build_equations(assign_causality(build()))
    ours = equations.symbolic(states, inputs)
    assert set(states) == {spec.name for spec in equations.states}
    for name, symbol in states.items():
        bgt_dx = theirs[symbols["d" + symbol.name]]
        assert sympy.simplify(ours[f"d({name})/dt"] - bgt_dx) == 0, name


def test_generated_code_agrees_with_the_symbolic_equations() -> None:
    equations = build_equations(assign_causality(two_masses()))
    system = compile_system(equations)
    symbols = {spec.name: sympy.Symbol(spec.name.replace(":", "_")) for spec in equations.states}
    force = sympy.Symbol("F")
    env = equations.symbolic(symbols, {"F": force})
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.normal(size=len(symbols))
        u = rng.normal(size=1)
        subs = {symbols[name]: v for name, v in zip(system.state_names, x, strict=True)}
        subs[force] = u[0]
        expected = [float(env[f"d({name})/dt"].subs(subs)) for name in system.state_names]
        np.testing.assert_allclose(system.derivative(x, u), expected, rtol=1e-12)
