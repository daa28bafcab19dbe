"""The bond-graph core: causality (SCAP) on graphs whose causal form is known by hand,
equations against BondGraphTools' symbolic ones, the I-field, and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vlctrl.bondgraph import (
    BondGraph,
    Modulus,
    SolverSettings,
    assign_causality,
    build_equations,
    compile_graph,
    compile_system,
    integrate,
)
from vlctrl.errors import BondGraphError, ConfigError, VlctrlError


def mass_spring_damper(
    mass: float = 2.0, compliance: float = 0.5, damping: float = 3.0
) -> BondGraph:
    """Se -> 1 -> I, C, R: a force on a mass with a spring and a damper in parallel."""
    g = BondGraph("msd")
    g.se("F", input="F")
    g.one("v")
    g.inertia("m", mass)
    g.compliance("k", compliance)
    g.resistance("c", damping)
    for tail, head in (("F", "v"), ("v", "m"), ("v", "k"), ("v", "c")):
        g.connect(tail, head)
    return g


def lever(modulus: float = 3.0) -> BondGraph:
    """Se -> 1a (R) -> TF -> 1b (I, C): a force through a lever onto a sprung mass."""
    g = BondGraph("lever")
    g.se("F", input="F")
    g.one("a")
    g.resistance("r", 0.7)
    g.tf("lever", modulus)
    g.one("b")
    g.inertia("m", 2.0)
    g.compliance("k", 0.25)
    for tail, head in (
        ("F", "a"),
        ("a", "r"),
        ("a", "lever"),
        ("lever", "b"),
        ("b", "m"),
        ("b", "k"),
    ):
        g.connect(tail, head)
    return g


def two_masses() -> BondGraph:
    """Se -> 1 (I1, R1) -> 0 (C) -> 1 (I2, R2): two masses joined by a spring."""
    g = BondGraph("two-masses")
    g.se("F", input="F")
    g.one("v1")
    g.inertia("m1", 1.5)
    g.resistance("r1", 0.2)
    g.zero("spring")
    g.compliance("k", 0.1)
    g.one("v2")
    g.inertia("m2", 0.5)
    g.resistance("r2", 0.3)
    for tail, head in (
        ("F", "v1"),
        ("v1", "m1"),
        ("v1", "r1"),
        ("v1", "spring"),
        ("spring", "k"),
        ("spring", "v2"),
        ("v2", "m2"),
        ("v2", "r2"),
    ):
        g.connect(tail, head)
    return g


def setter_of(graph: BondGraph, tail: str, head: str) -> str:
    causality = assign_causality(graph)
    (bond,) = [b for b in graph.bonds if (b.tail, b.head) == (tail, head)]
    return causality.effort_setter[bond.index]


# -- causality, known by hand ------------------------------------------------


def test_mass_spring_damper_causality_is_the_textbook_one() -> None:
    g = mass_spring_damper()
    causality = assign_causality(g)
    assert causality.storage == {"m": "integral", "k": "integral"}
    assert causality.derivative == ()
    # the mass sets the common flow, so the junction sets the mass's effort;
    # the spring sets its own effort, the damper takes flow and returns effort
    assert setter_of(g, "v", "m") == "v"
    assert setter_of(g, "v", "k") == "k"
    assert setter_of(g, "v", "c") == "c"
    assert setter_of(g, "F", "v") == "F"


def test_lever_passes_causality_through_the_transformer() -> None:
    g = lever()
    causality = assign_causality(g)
    assert causality.storage == {"m": "integral", "k": "integral"}
    # the mass's flow comes back through the lever: the TF sets the flow on its
    # input side and therefore the effort on its output side
    assert setter_of(g, "a", "lever") == "a"
    assert setter_of(g, "lever", "b") == "lever"


def test_rigidly_coupled_masses_report_derivative_causality_by_name() -> None:
    g = BondGraph("rigid")
    g.se("F", input="F")
    g.one("v")
    g.inertia("first", 1.0)
    g.inertia("second", 2.0)
    for tail, head in (("F", "v"), ("v", "first"), ("v", "second")):
        g.connect(tail, head)
    causality = assign_causality(g)
    assert causality.storage == {"first": "integral", "second": "derivative"}
    assert causality.derivative == ("I:second",)
    with pytest.raises(BondGraphError, match=r"derivative causality at I:second"):
        build_equations(causality)


def test_masses_behind_a_lever_resolve_as_an_i_field() -> None:
    """m1 on a 1-junction, m2 behind a lever of ratio n: one inertia m1 + n^2 m2."""
    n = 0.4
    g = BondGraph("lever-masses")
    g.se("F", input="F")
    g.one("a")
    g.inertia("m1", 1.0)
    g.resistance("r", 0.5)
    g.tf("lever", n)
    g.one("b")
    g.inertia("m2", 3.0)
    g.se("weight", -2.0)
    for tail, head in (
        ("F", "a"),
        ("a", "m1"),
        ("a", "r"),
        ("a", "lever"),
        ("lever", "b"),
        ("b", "m2"),
        ("weight", "b"),
    ):
        g.connect(tail, head)
    system = compile_graph(g, ifield=True)
    assert system.equations.derivative_inertias == ("m2",)
    np.testing.assert_allclose(system.mass_matrix(system.state_from()), [[1.0 + n**2 * 3.0]])
    x = system.state_from(flows={"m1": 0.8})
    force = 1.3
    # p' = F - r v + n * weight on the one generalised momentum
    expected = force - 0.5 * 0.8 + n * -2.0
    np.testing.assert_allclose(system.derivative(x, [force]), [expected], rtol=1e-14)
    values = system.bond_values(x, [force])
    accel = expected / (1.0 + n**2 * 3.0)
    # the dependent mass's effort is its m * dv/dt, and the flows are the lever's
    assert values.effort_of("m2") == pytest.approx(3.0 * n * accel, rel=1e-13)
    assert values.flow_of("m2") == pytest.approx(n * 0.8, rel=1e-14)


def test_resistors_on_one_junction_form_a_solvable_algebraic_loop() -> None:
    g = BondGraph("two-dampers")
    g.se("F", 10.0)
    g.one("v")
    g.resistance("r1", 2.0)
    g.resistance("r2", 3.0)
    for tail, head in (("F", "v"), ("v", "r1"), ("v", "r2")):
        g.connect(tail, head)
    causality = assign_causality(g)
    assert causality.arbitrary == ("R:r1",)
    system = compile_system(build_equations(causality))
    assert len(system.equations.loops) == 1
    values = system.bond_values([], [])
    assert values.flow_of("r1") == pytest.approx(2.0)  # 10 N over 5 N s/m
    assert values.effort_of("r2") == pytest.approx(6.0)


def test_a_modulated_transformer_follows_its_state() -> None:
    """A crank: a mass driven through an MTF of modulus cos(theta), theta the shaft's angle."""
    g = BondGraph("crank")
    g.se("tau", input="tau")
    g.one("shaft")
    g.inertia("J", 0.1)
    g.mtf("crank", Modulus.of(math.cos, ["theta"], lambda th: [-math.sin(th)]))
    g.one("slider")
    g.inertia("m", 2.0)
    for tail, head in (
        ("tau", "shaft"),
        ("shaft", "J"),
        ("shaft", "crank"),
        ("crank", "slider"),
        ("slider", "m"),
    ):
        g.connect(tail, head)
    g.integrate_flow("theta", "shaft")
    system = compile_graph(g, ifield=True)
    theta, omega, torque = 0.6, 1.7, 0.3
    x = system.state_from({"theta": theta}, flows={"J": omega})
    mass = 0.1 + 2.0 * math.cos(theta) ** 2
    np.testing.assert_allclose(system.mass_matrix(x), [[mass]], rtol=1e-14)
    dx = system.derivative(x, [torque])
    names = system.state_names
    assert dx[names.index("theta")] == pytest.approx(omega)
    # Lagrange: d(M w)/dt = tau + (1/2) dM/dtheta w^2
    half_dm = -2.0 * math.cos(theta) * math.sin(theta)
    assert dx[names.index("p:J")] == pytest.approx(torque + half_dm * omega**2, rel=1e-13)


def test_integrate_matches_the_closed_form_of_a_damped_oscillator() -> None:
    g = mass_spring_damper(mass=1.0, compliance=1.0 / 4.0, damping=0.4)  # w0 = 2, zeta = 0.1
    system = compile_graph(g)
    x0 = system.state_from({"q:k": 1.0})
    t = np.linspace(0.0, 5.0, 11)
    run = integrate(system, x0, (0.0, 5.0), [0.0], SolverSettings(), t_eval=t)
    wd = 2.0 * math.sqrt(1 - 0.01)
    q = np.exp(-0.2 * t) * (np.cos(wd * t) + 0.2 / wd * np.sin(wd * t))
    np.testing.assert_allclose(run.x[:, system.state_names.index("q:k")], q, atol=1e-10)


# -- bad input -----------------------------------------------------------------


def test_an_unconnected_port_is_named() -> None:
    g = mass_spring_damper()
    g.inertia("loose", 1.0)
    with pytest.raises(BondGraphError, match=r"I:loose has an unconnected port"):
        assign_causality(g)


def test_a_transformer_with_one_bond_is_named() -> None:
    g = BondGraph("half-lever")
    g.se("F")
    g.tf("lever", 2.0)
    g.connect("F", "lever")
    with pytest.raises(BondGraphError, match=r"TF:lever has an unconnected port"):
        assign_causality(g)


def test_a_junction_with_one_bond_is_named() -> None:
    g = mass_spring_damper()
    g.zero("dangling")
    g.one("stub")
    g.connect("stub", "dangling")
    with pytest.raises(BondGraphError, match=r"has only one bond"):
        assign_causality(g)


@pytest.mark.parametrize(
    ("kind", "method"), [("I", "inertia"), ("C", "compliance"), ("R", "resistance")]
)
def test_negative_parameters_are_refused_by_name(kind: str, method: str) -> None:
    g = BondGraph()
    with pytest.raises(BondGraphError, match=rf"{kind}:bad has a negative value"):
        getattr(g, method)("bad", -1.0)


def test_an_unresolvable_algebraic_loop_names_its_elements() -> None:
    g = BondGraph("shorted")
    g.se("F", 1.0)
    g.one("v")
    g.resistance("r1", 0.0)
    g.resistance("r2", 0.0)
    for tail, head in (("F", "v"), ("v", "r1"), ("v", "r2")):
        g.connect(tail, head)
    system = compile_graph(g)
    with pytest.raises(
        BondGraphError, match=r"algebraic loop through .*R:r1.*R:r2.* cannot be resolved"
    ):
        system.bond_values([], [])


def test_two_effort_sources_on_one_0_junction_conflict() -> None:
    g = BondGraph("two-sources")
    g.se("a", 1.0)
    g.se("b", 2.0)
    g.zero("node")
    g.connect("a", "node")
    g.connect("b", "node")
    with pytest.raises(BondGraphError, match=r"causal conflict at 0:node.*Se:a, Se:b"):
        assign_causality(g)


def test_structural_mistakes_are_refused() -> None:
    g = BondGraph()
    g.inertia("m", 1.0)
    g.one("j")
    with pytest.raises(BondGraphError, match=r"name 'm' is already used by I:m"):
        g.inertia("m", 2.0)
    with pytest.raises(BondGraphError, match=r"no element named 'nowhere'"):
        g.connect("j", "nowhere")
    g.connect("m", "j")
    with pytest.raises(BondGraphError, match=r"must point into it"):
        assign_causality(g)
    with pytest.raises(BondGraphError, match=r"must sit on a 1-junction"):
        g.integrate_flow("x", "m")


def test_bond_graph_errors_are_vlctrl_errors() -> None:
    assert issubclass(BondGraphError, VlctrlError)
    with pytest.raises(ConfigError):
        SolverSettings(method="RK45")


def test_a_zero_modulus_in_inverted_causality_is_reported() -> None:
    """Se -> 1 -> MTF(theta) -> 1 -> I: the mass sets the flow, so the MTF divides by theta."""
    g = BondGraph("inverted-lever")
    g.se("F", 1.0)
    g.one("a")
    g.mtf("lever", Modulus.of(lambda th: th, ["theta"], lambda th: [1.0]))
    g.one("b")
    g.inertia("m", 2.0)
    for tail, head in (("F", "a"), ("a", "lever"), ("lever", "b"), ("b", "m")):
        g.connect(tail, head)
    g.integrate_flow("theta", "a")
    system = compile_graph(g)
    theta = system.state_names.index("theta")
    x = system.state_from({"theta": 0.3, "p:m": 1.0})
    assert system.derivative(x)[theta] == pytest.approx(0.5 / 0.3)  # f_in = f_out / modulus
    with pytest.raises(BondGraphError, match=r"division by zero.*MTF:lever"):
        system.derivative(system.state_from({"theta": 0.0, "p:m": 1.0}))


def test_moduli_from_several_tables_drive_one_i_field() -> None:
    """A shaft driving two sliders through cos(theta) and sin(theta), each its own table."""
    g = BondGraph("two-sliders")
    g.se("tau", input="tau")
    g.one("shaft")
    g.inertia("J", 0.1)
    g.mtf("to_x", Modulus.of(math.cos, ["theta"], lambda th: [-math.sin(th)]))
    g.mtf("to_y", Modulus.of(math.sin, ["theta"], lambda th: [math.cos(th)]))
    g.one("x")
    g.one("y")
    g.inertia("mx", 2.0)
    g.inertia("my", 0.5)
    for tail, head in (
        ("tau", "shaft"),
        ("shaft", "J"),
        ("shaft", "to_x"),
        ("to_x", "x"),
        ("x", "mx"),
        ("shaft", "to_y"),
        ("to_y", "y"),
        ("y", "my"),
    ):
        g.connect(tail, head)
    g.integrate_flow("theta", "shaft")
    system = compile_graph(g, ifield=True)
    assert len(system.equations.tables) == 2
    theta, omega, torque = 1.1, -0.8, 0.2
    x = system.state_from({"theta": theta}, flows={"J": omega})
    c, s = math.cos(theta), math.sin(theta)
    np.testing.assert_allclose(system.mass_matrix(x), [[0.1 + 2.0 * c**2 + 0.5 * s**2]])
    dm = 2 * (0.5 - 2.0) * s * c  # dM/dtheta
    dx = system.derivative(x, [torque])
    assert dx[system.state_names.index("p:J")] == pytest.approx(torque + 0.5 * dm * omega**2)
