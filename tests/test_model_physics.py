"""The MuJoCo models against the physics derived by hand: mass matrix and joint damping.

The arm of the README's model table: N links in a plane about parallel hinges,
link k of length L_k and mass m_k concentrated at its midpoint, with the
rotational inertia of a uniform thin rod about its CG, I_k = m_k L_k^2 / 12,
and a joint inertia (armature) a and a viscous damping b on every joint's
relative rate. Every number here is written in this file (Table III, or the
test's own arm); nothing is read back from vlctrl, so a 1 % error in the
inertia or damping of models/planar3.xml or models/planar_n.xml.j2 fails.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from vlctrl.arm.model import compile_mjcf, models_dir, render_mjcf
from vlctrl.scenario.specs import ArmParams

# Table III, as printed in the paper.
LENGTH = 0.044  # m
MASS = 0.01  # kg
ARMATURE = 0.001  # kg m^2, "joint inertia"
DAMPING = 0.001  # N m s/rad, "joint resistance"

# A 5-link arm with unequal links, so the template's per-link values are exercised.
FIVE_LENGTHS = (0.05, 0.04, 0.03, 0.03, 0.02)
FIVE_MASSES = (0.02, 0.015, 0.01, 0.008, 0.005)


def planar3() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(models_dir() / "planar3.xml"))


def template(lengths: tuple[float, ...], masses: tuple[float, ...]) -> mujoco.MjModel:
    arm = ArmParams(lengths=lengths, masses=masses, joint_inertia=ARMATURE, joint_damping=DAMPING)
    return compile_mjcf(render_mjcf(arm))


MODELS = {
    "planar3.xml": lambda: (planar3(), (LENGTH,) * 3, (MASS,) * 3),
    "template-n3": lambda: (template((LENGTH,) * 3, (MASS,) * 3), (LENGTH,) * 3, (MASS,) * 3),
    "template-n5": lambda: (template(FIVE_LENGTHS, FIVE_MASSES), FIVE_LENGTHS, FIVE_MASSES),
}


def mass_matrix_3_links(
    q: np.ndarray, lengths: tuple[float, ...], masses: tuple[float, ...], armature: float
) -> np.ndarray:
    """The textbook closed form of the 3-link planar arm's M(q), entry by entry."""
    l1, l2, _ = lengths
    m1, m2, m3 = masses
    r1, r2, r3 = (length / 2 for length in lengths)  # CG distance from the link's joint
    i1, i2, i3 = (m * length**2 / 12 for m, length in zip(masses, lengths, strict=True))
    c2, c3, c23 = math.cos(q[1]), math.cos(q[2]), math.cos(q[1] + q[2])
    m33 = i3 + m3 * r3**2
    m23 = i3 + m3 * (r3**2 + l2 * r3 * c3)
    m13 = i3 + m3 * (r3**2 + l2 * r3 * c3 + l1 * r3 * c23)
    m22 = i2 + i3 + m2 * r2**2 + m3 * (l2**2 + r3**2 + 2 * l2 * r3 * c3)
    m12 = (
        i2
        + i3
        + m2 * (r2**2 + l1 * r2 * c2)
        + m3 * (l2**2 + r3**2 + 2 * l2 * r3 * c3 + l1 * l2 * c2 + l1 * r3 * c23)
    )
    m11 = (
        i1
        + i2
        + i3
        + m1 * r1**2
        + m2 * (l1**2 + r2**2 + 2 * l1 * r2 * c2)
        + m3 * (l1**2 + l2**2 + r3**2 + 2 * l1 * l2 * c2 + 2 * l2 * r3 * c3 + 2 * l1 * r3 * c23)
    )
    return np.array(
        [
            [m11 + armature, m12, m13],
            [m12, m22 + armature, m23],
            [m13, m23, m33 + armature],
        ]
    )


def mass_matrix_n_links(
    q: np.ndarray, lengths: tuple[float, ...], masses: tuple[float, ...], armature: float
) -> np.ndarray:
    """M(q) of the N-link arm from its Lagrangian, in plain loops.

    With absolute link angles phi_k = q_1 + ... + q_k, link k's CG moves at
    v_k = sum_{j<=k} d_jk phi_j' (-sin phi_j, cos phi_j), d_jk = L_j (j < k) or
    L_k / 2 (j = k), so T = 1/2 sum_k [m_k |v_k|^2 + I_k phi_k'^2] + 1/2 a |q'|^2.
    phi_j' = sum_{i<=j} q_i', so joint i moves every link j >= i.
    """
    n = len(lengths)
    phi = [sum(q[: k + 1]) for k in range(n)]
    mass = [[0.0] * n for _ in range(n)]
    for k in range(n):  # link k's contribution
        rod = masses[k] * lengths[k] ** 2 / 12
        lever = [lengths[j] if j < k else lengths[k] / 2 for j in range(k + 1)]
        for j in range(k + 1):
            for ll in range(k + 1):
                # m_k d_jk d_lk cos(phi_j - phi_l) on the absolute rates phi_j', phi_l'
                term = masses[k] * lever[j] * lever[ll] * math.cos(phi[j] - phi[ll])
                if j == ll == k:
                    term += rod
                # phi_j' = q_1' + ... + q_j': spread onto every joint pair (a <= j, b <= l)
                for a in range(j + 1):
                    for b in range(ll + 1):
                        mass[a][b] += term
    for i in range(n):
        mass[i][i] += armature
    return np.array(mass)


def mujoco_mass_matrix(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    dense = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, dense)  # MuJoCo 4.1: (m, d, dst), from the sparse data.M
    return dense


def test_the_two_hand_derivations_agree() -> None:
    rng = np.random.default_rng(3)
    lengths, masses = (0.03, 0.044, 0.05), (0.02, 0.01, 0.005)
    for q in rng.uniform(-math.pi, math.pi, (10, 3)):
        np.testing.assert_allclose(
            mass_matrix_n_links(q, lengths, masses, ARMATURE),
            mass_matrix_3_links(q, lengths, masses, ARMATURE),
            rtol=1e-13,
            atol=1e-18,
        )


@pytest.mark.parametrize("name", list(MODELS))
def test_mass_matrix_is_the_hand_derived_one(name: str) -> None:
    model, lengths, masses = MODELS[name]()
    assert model.nv == len(lengths)
    rng = np.random.default_rng(17)
    for q in rng.uniform(-math.pi, math.pi, (8, model.nv)):
        expected = mass_matrix_n_links(q, lengths, masses, ARMATURE)
        if model.nv == 3:
            expected_closed_form = mass_matrix_3_links(q, lengths, masses, ARMATURE)
            np.testing.assert_allclose(expected, expected_closed_form, rtol=1e-13, atol=1e-18)
        # The rod inertia is ~1.6e-3 of an entry: a 1 % error in it moves M by ~1e-5 relative.
        np.testing.assert_allclose(mujoco_mass_matrix(model, q), expected, rtol=1e-10, atol=1e-16)


@pytest.mark.parametrize("name", list(MODELS))
def test_joint_damping_is_minus_b_times_each_joint_rate(name: str) -> None:
    model, _, _ = MODELS[name]()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(5)
    for _ in range(5):
        data.qpos[:] = rng.uniform(-math.pi, math.pi, model.nv)
        data.qvel[:] = rng.uniform(-3.0, 3.0, model.nv)
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(data.qfrc_passive, -DAMPING * data.qvel, rtol=1e-12, atol=0)


@pytest.mark.parametrize("name", ["planar3.xml", "template-n5"])
def test_free_motion_dissipates_exactly_the_damping_power(name: str) -> None:
    """Horizontal free motion: 1/2 q'^T M q' falls by the integral of b |q'|^2, nothing else.

    The kinetic energy uses the hand-derived M, so this checks damping and inertia
    together on the moving arm, not only at one instant.
    """
    model, lengths, masses = MODELS[name]()
    assert np.allclose(model.opt.gravity, [0.0, 0.0, -9.81])  # along the hinges: no work
    data = mujoco.MjData(model)
    rng = np.random.default_rng(11)
    data.qpos[:] = rng.uniform(-1.0, 1.0, model.nv)
    data.qvel[:] = rng.uniform(-4.0, 4.0, model.nv)
    mujoco.mj_forward(model, data)

    def kinetic() -> float:
        qd = data.qvel
        return float(0.5 * qd @ mass_matrix_n_links(data.qpos, lengths, masses, ARMATURE) @ qd)

    steps = 5000  # 0.5 s, half the armature/damping time constant a/b = 1 s
    dt = model.opt.timestep
    start = kinetic()
    power = [DAMPING * float(data.qvel @ data.qvel)]
    for _ in range(steps):
        mujoco.mj_step(model, data)
        power.append(DAMPING * float(data.qvel @ data.qvel))
    # trapezoid rule on the dissipated power
    dissipated = dt * (sum(power) - 0.5 * (power[0] + power[-1]))
    lost = start - kinetic()
    assert dissipated > 0.3 * start  # a large share of the energy went: damping is at work
    # Measured 1 - 2.7e-9 (3 links) and 1 - 3.2e-9 (5): the trapezoid rule's error. A 1 % error
    # in b moves the ratio by 1e-2.
    assert lost / dissipated == pytest.approx(1.0, abs=1e-8)
