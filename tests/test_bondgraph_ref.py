"""The paper's arm (Fig. 2, Table II) and controller (Fig. 8) as bond graphs.

MuJoCo and `vlctrl.arm.kinematics` / `vlctrl.controller` appear here only as the
things the bond graphs are checked against.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from vlctrl.arm.kinematics import joint_positions, tip_jacobian, tip_position
from vlctrl.arm.model import build_model
from vlctrl.bondgraph import assign_causality, build_equations
from vlctrl.bondgraph_ref import (
    ArmModuli,
    VirtualArmModuli,
    arm_graph,
    arm_system,
    controller_graph,
    controller_system,
    controller_torques,
    simulate_reference,
    tip_from_angles,
)
from vlctrl.controller import virtual_link_torques
from vlctrl.errors import BondGraphError, ConfigError
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.scenario.specs import ArmParams, SimParams


def random_arm(rng: np.random.Generator, links: int, plane: str = "vertical") -> ArmParams:
    return ArmParams(
        lengths=tuple(float(v) for v in rng.uniform(0.02, 0.08, links)),
        masses=tuple(float(v) for v in rng.uniform(0.005, 0.05, links)),
        joint_inertia=float(rng.uniform(1e-4, 2e-3)),
        joint_damping=float(rng.uniform(0.0, 2e-3)),
        plane=plane,
        initial_angles=tuple(float(v) for v in rng.uniform(-1.0, 1.0, links)),
    )


def test_moduli_reproduce_table_ii_for_three_links() -> None:
    lengths = (0.03, 0.044, 0.05)
    table = ArmModuli(lengths)
    rng = np.random.default_rng(1)
    for theta in rng.uniform(-math.pi, math.pi, (20, 3)):
        mu = table.values(list(theta))
        l1, l2, l3 = lengths
        t1, t12, t123 = theta[0], theta[0] + theta[1], theta.sum()
        s1, s12, s123 = math.sin(t1), math.sin(t12), math.sin(t123)
        c1, c12, c123 = math.cos(t1), math.cos(t12), math.cos(t123)
        paper = {  # Table II
            1: -l1 * s1 - l2 * s12 - 0.5 * l3 * s123,
            2: -l1 * s1 - l2 * s12 - l3 * s123,
            3: l1 * c1 + l2 * c12 + l3 * c123,
            4: l1 * c1 + l2 * c12 + 0.5 * l3 * c123,
            5: -l1 * s1 - 0.5 * l2 * s12,
            6: -l1 * s1 - l2 * s12,
            7: l1 * c1 + l2 * c12,
            8: l1 * c1 + 0.5 * l2 * c12,
            9: -0.5 * l1 * s1,
            10: -l1 * s1,
            11: l1 * c1,
            12: 0.5 * l1 * c1,
        }

        def ours(point: int, joint: int, axis: str, mu: list[float] = mu) -> float:
            return mu[table.index(point, joint, axis)]

        # the joint-1 column is the table; points: 0, 1, 2 the CGs, 3 the tip
        assert ours(0, 0, "x") == pytest.approx(paper[9], abs=1e-15)
        assert ours(0, 0, "y") == pytest.approx(paper[12], abs=1e-15)
        assert ours(1, 0, "x") == pytest.approx(paper[5], abs=1e-15)
        assert ours(1, 0, "y") == pytest.approx(paper[8], abs=1e-15)
        assert ours(2, 0, "x") == pytest.approx(paper[1], abs=1e-15)
        assert ours(2, 0, "y") == pytest.approx(paper[4], abs=1e-15)
        assert ours(3, 0, "x") == pytest.approx(paper[2], abs=1e-15)
        assert ours(3, 0, "y") == pytest.approx(paper[3], abs=1e-15)
        # later columns are the differences the paper's junction structure forms
        assert ours(1, 1, "x") == pytest.approx(paper[5] - paper[10], abs=1e-15)
        assert ours(2, 1, "x") == pytest.approx(paper[1] - paper[10], abs=1e-15)
        assert ours(2, 2, "y") == pytest.approx(paper[4] - paper[7], abs=1e-15)
        assert ours(3, 2, "x") == pytest.approx(paper[2] - paper[6], abs=1e-15)
        assert ours(3, 1, "y") == pytest.approx(paper[3] - paper[11], abs=1e-15)


@pytest.mark.parametrize("links", [2, 3, 5, 8])
def test_tip_moduli_are_the_tip_jacobian_and_rates_their_derivative(links: int) -> None:
    rng = np.random.default_rng(links)
    lengths = rng.uniform(0.02, 0.08, links)
    table = ArmModuli(lengths)
    for _ in range(5):
        q = rng.uniform(-math.pi, math.pi, links)
        qd = rng.uniform(-2.0, 2.0, links)
        mu = np.array(table.values(list(q)))
        jac = np.array(
            [[mu[table.index(links, i, axis)] for i in range(links)] for axis in ("x", "y")]
        )
        np.testing.assert_allclose(jac, tip_jacobian(lengths, q), atol=1e-15)
        h = 1e-6
        numeric = (
            np.array(table.values(list(q + h * qd))) - np.array(table.values(list(q - h * qd)))
        ) / (2 * h)
        np.testing.assert_allclose(table.rates(list(q), list(qd)), numeric, atol=1e-9)
    assert tip_from_angles(lengths, q) == pytest.approx(tip_position(lengths, q), abs=1e-16)


def test_the_arm_takes_derivative_causality_at_its_link_inertias() -> None:
    arm = ArmParams(plane="vertical")
    causality = assign_causality(arm_graph(arm, "exact"))
    # the joint inertias are integral; every CG mass and rod inertia depends on them
    assert [n for n, form in causality.storage.items() if form == "integral"] == [
        "armature1",
        "armature2",
        "armature3",
    ]
    assert set(causality.derivative) == {
        f"I:{kind}{k}{axis}"
        for k in (1, 2, 3)
        for kind, axis in (("m", "_x"), ("m", "_y"), ("J", ""))
    }
    with pytest.raises(BondGraphError, match=r"derivative causality at I:m1_x"):
        build_equations(causality)
    pads = assign_causality(arm_graph(arm, "pads"))
    assert pads.derivative == ()


@pytest.mark.parametrize(("links", "plane"), [(3, "horizontal"), (3, "vertical"), (5, "vertical")])
def test_exact_dynamics_match_mujoco_at_random_states(links: int, plane: str) -> None:
    """Mass matrix and momentum rate against MuJoCo's M and qacc (p = M qd, p' = M qdd + M' qd)."""
    rng = np.random.default_rng(10 + links)
    arm = random_arm(rng, links, plane)
    model = build_model(arm, SimParams())
    data = mujoco.MjData(model)
    system = arm_system(arm, "exact")
    names = system.state_names
    momenta = [names.index(f"p:armature{i + 1}") for i in range(links)]
    angles = [names.index(f"theta{i + 1}") for i in range(links)]
    for _ in range(5):
        q = rng.uniform(-math.pi, math.pi, links)
        qd = rng.uniform(-3.0, 3.0, links)
        tau = rng.uniform(-0.01, 0.01, links)
        data.qpos[:], data.qvel[:], data.ctrl[:] = q, qd, tau
        mujoco.mj_forward(model, data)
        mass = np.zeros((links, links))
        mujoco.mj_fullM(model, data, mass)
        at = {f"theta{i + 1}": q[i] for i in range(links)}
        x = system.state_from(at, flows={f"armature{i + 1}": qd[i] for i in range(links)})
        np.testing.assert_allclose(system.mass_matrix(x), mass, rtol=1e-12, atol=1e-18)
        dx = system.derivative(x, np.concatenate([tau, [0.0, 0.0]]))  # no push
        np.testing.assert_allclose(dx[angles], qd, rtol=1e-13)
        h = 1e-7
        ahead = system.mass_matrix(
            system.state_from({k: v + h * qd[i] for i, (k, v) in enumerate(at.items())})
        )
        behind = system.mass_matrix(
            system.state_from({k: v - h * qd[i] for i, (k, v) in enumerate(at.items())})
        )
        mass_rate = (ahead - behind) / (2 * h)
        expected = mass @ data.qacc + mass_rate @ qd
        np.testing.assert_allclose(dx[momenta], expected, rtol=1e-7, atol=1e-12)


def test_the_dependent_efforts_are_newtons_law_at_the_cgs() -> None:
    """With the I-field, bond_values gives each CG mass's effort as m * dv/dt."""
    arm = ArmParams(plane="vertical", initial_angles=(0.3, -0.5, 0.9))
    system = arm_system(arm, "exact")
    x = system.state_from(
        {f"theta{i + 1}": a for i, a in enumerate(arm.initial_angles)},
        flows={"armature1": 0.5, "armature2": -1.0, "armature3": 2.0},
    )
    assert system.input_names == ("tau1", "tau2", "tau3", "push_x", "push_y")
    tau = np.array([0.002, -0.001, 0.0005, 0.0, 0.0])  # the joint torques, no push
    dt = 1e-6
    ahead = system.flows(x + dt * system.derivative(x, tau))
    behind = system.flows(x - dt * system.derivative(x, tau))
    values = system.bond_values(x, tau)
    for name in ("m1_x", "m2_y", "m3_x"):
        (bond,) = system.graph.bonds_of(name)
        accel = (ahead[bond.index] - behind[bond.index]) / (2 * dt)
        mass = system.graph.element(name).value
        assert values.effort_of(name) == pytest.approx(mass * accel, rel=1e-5)


@pytest.mark.parametrize("links", [2, 3, 4, 5, 7])
def test_fig8_graph_torques_equal_the_controller_on_random_states(links: int) -> None:
    rng = np.random.default_rng(100 + links)
    for split in range(1, links):
        lengths = rng.uniform(0.02, 0.08, links)
        system = controller_system(lengths, split)
        for _ in range(10):
            q = rng.uniform(-math.pi, math.pi, links)
            qd = rng.uniform(-2.0, 2.0, links)
            force = rng.uniform(-1.0, 1.0, 2)
            ours = controller_torques(system, q, qd, force)
            theirs = virtual_link_torques(lengths, q, force, split)
            np.testing.assert_allclose(ours, theirs, rtol=1e-11, atol=1e-16)


def test_the_zeta1_modulus_is_one_half_for_three_equal_links() -> None:
    graph = controller_graph([0.044] * 3, split=1)
    assert [e.name for e in graph.elements if e.kind == "MTF" and e.name.startswith("mu_zeta")] == [
        "mu_zeta1"
    ]
    equal = VirtualArmModuli([0.044] * 3)
    unequal = VirtualArmModuli([0.03, 0.044, 0.06])
    rng = np.random.default_rng(5)
    for q in rng.uniform(-3.0, 3.0, (20, 3)):
        assert equal.values(list(q))[0] == pytest.approx(0.5, abs=1e-14)  # eq. (15)
        p = joint_positions([0.03, 0.044, 0.06], q)
        w = p[3] - p[1]
        assert unequal.values(list(q))[0] == pytest.approx(float(w @ (p[3] - p[2]) / (w @ w)))


def test_energy_is_conserved_without_damping() -> None:
    """Vertical plane, no joint damping, free motion from rest: kinetic + potential constant."""
    scenario = scenario_from_mapping(
        {
            "arm": {
                "links": 3,
                "plane": "vertical",
                "joint_damping": 0.0,
                "initial_angles": [0.3, 0.9, -0.4],
            },
            "sim": {"duration": 2.0, "window": [0.0]},
        }
    )
    arm = scenario.arm
    ref = simulate_reference(scenario, controller=False)
    lengths = np.asarray(arm.lengths)
    masses = np.asarray(arm.masses)
    p = joint_positions(lengths, ref.q)  # (K, N+1, 2)
    cg = 0.5 * (p[:, :-1] + p[:, 1:])
    omega = np.cumsum(ref.qd, axis=-1)  # absolute link rates
    # v_cg,k = sum_{i<=k} qd_i z x (cg_k - p_i)
    velocity = np.zeros_like(cg)
    for k in range(arm.links):
        for i in range(k + 1):
            lever = cg[:, k] - p[:, i]
            velocity[:, k] += ref.qd[:, i, None] * np.stack([-lever[:, 1], lever[:, 0]], axis=-1)
    kinetic = (
        0.5 * arm.joint_inertia * np.sum(ref.qd**2, axis=-1)
        + 0.5 * np.sum(masses * np.sum(velocity**2, axis=-1), axis=-1)
        + 0.5 * np.sum(np.asarray(arm.rod_inertias) * omega**2, axis=-1)
    )
    potential = arm.gravity * np.sum(masses * cg[:, :, 1], axis=-1)
    energy = kinetic + potential
    assert kinetic.max() > 1e-4  # it did swing: the check is not trivially satisfied
    drift = np.max(np.abs(energy - energy[0]))
    # measured 1.0e-12 and 2.9e-12 (the solver's rtol is 1e-12)
    assert drift / kinetic.max() <= 1e-10
    assert drift / abs(energy[0]) <= 1e-10


def test_pads_approach_the_exact_formulation_as_they_stiffen() -> None:
    scenario = scenario_from_mapping(
        {"arm": {"links": 3, "plane": "vertical"}, "sim": {"duration": 0.05, "window": [0.0]}}
    )
    exact = simulate_reference(scenario, controller=False)
    gaps = []
    for stiffness in (1e3, 1e5):
        pads = simulate_reference(
            scenario,
            formulation="pads",
            controller=False,
            pad_stiffness=stiffness,
            rtol=1e-10,
            atol=1e-12,
        )
        gaps.append(np.max(np.abs(pads.q - exact.q)))
    # the pads' error falls as 1/K: measured 6.4e-5 and 6.5e-7 rad, a ratio of 98
    assert gaps[1] < gaps[0] / 50
    assert gaps[1] < 2e-6


def test_reference_refuses_controllers_it_does_not_model() -> None:
    scenario = scenario_from_mapping({"sim": {"duration": 0.01, "window": [0.0]}})
    with pytest.raises(ConfigError, match=r"formulation must be one of exact, pads"):
        simulate_reference(scenario, formulation="springs")
    with pytest.raises(ConfigError, match=r"pad stiffness must be positive"):
        simulate_reference(scenario, formulation="pads", pad_stiffness=-1.0)
    with pytest.raises(ConfigError, match=r"rtol"):
        simulate_reference(scenario, rtol=0.0)


@pytest.mark.parametrize("method", ["Radau", "BDF"])
def test_the_implicit_methods_agree_with_lsoda(method: str) -> None:
    """Radau and BDF (with the Jacobian carried across steps) give LSODA's closed loop."""
    scenario = scenario_from_mapping(
        {
            "arm": {"plane": "vertical"},
            "controller": {"gains": "tuned"},
            "sim": {"duration": 0.01, "window": [0.0]},
        }
    )
    lsoda = simulate_reference(scenario, formulation="pads", rtol=1e-10, atol=1e-12)
    other = simulate_reference(scenario, formulation="pads", method=method, rtol=1e-10, atol=1e-12)
    assert other.settings.method == method
    np.testing.assert_allclose(other.q, lsoda.q, atol=1e-9)
    np.testing.assert_allclose(other.tip, lsoda.tip, atol=1e-10)
