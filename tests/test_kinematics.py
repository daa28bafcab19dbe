"""Forward kinematics against MuJoCo's site position and Jacobian, and finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from vlctrl.arm.kinematics import joint_positions, reach, tip_jacobian, tip_position, tip_velocity
from vlctrl.arm.model import build_model
from vlctrl.scenario.specs import ArmParams


def test_tip_and_jacobian_match_mujoco() -> None:
    rng = np.random.default_rng(1)
    lengths = tuple(rng.uniform(0.01, 0.06, 6))
    model = build_model(ArmParams(lengths=lengths, masses=(0.01,) * 6, initial_angles=(0.0,) * 6))
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")
    jacp = np.zeros((3, model.nv))
    for q in rng.uniform(-np.pi, np.pi, (10, 6)):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        mujoco.mj_jacSite(model, data, jacp, None, site)
        np.testing.assert_allclose(tip_position(lengths, q), data.site_xpos[site][:2], atol=1e-15)
        np.testing.assert_allclose(tip_jacobian(lengths, q), jacp[:2], atol=1e-15)


def test_tip_velocity_is_the_derivative_of_the_tip() -> None:
    rng = np.random.default_rng(2)
    lengths = rng.uniform(0.01, 0.06, 4)
    q, qd = rng.uniform(-2, 2, 4), rng.normal(size=4)
    h = 1e-6
    numeric = (tip_position(lengths, q + h * qd) - tip_position(lengths, q - h * qd)) / (2 * h)
    np.testing.assert_allclose(tip_velocity(lengths, q, qd), numeric, rtol=1e-8, atol=1e-12)


def test_batches_broadcast() -> None:
    rng = np.random.default_rng(3)
    lengths = rng.uniform(0.01, 0.06, 3)
    q = rng.uniform(-2, 2, (5, 3))
    batched = tip_position(lengths, q)
    for i in range(5):
        np.testing.assert_allclose(batched[i], tip_position(lengths, q[i]))
    assert joint_positions(lengths, q).shape == (5, 4, 2)


def test_reach() -> None:
    assert reach([0.044] * 3) == (0.0, 0.132)
    inner, outer = reach([0.1, 0.02, 0.03])
    assert (inner, outer) == pytest.approx((0.05, 0.15), abs=1e-15)
