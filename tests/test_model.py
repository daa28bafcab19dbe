"""The MJCF models: planar3.xml against the template; rendered models compile and step cleanly."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from vlctrl.arm.model import build_model, compile_mjcf, models_dir, render_mjcf, reset_to_initial
from vlctrl.errors import ModelError
from vlctrl.scenario import paper
from vlctrl.scenario.specs import ArmParams, SimParams, default_initial_angles
from vlctrl.sim.loop import capture_mujoco_warnings


def planar3() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(models_dir() / "planar3.xml"))


def full_mass_matrix(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    dense = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, dense)
    return dense


def test_planar3_has_the_papers_parameters() -> None:
    m = planar3()
    assert m.nq == m.nu == 3
    np.testing.assert_allclose(m.dof_armature, paper.JOINT_INERTIA)
    np.testing.assert_allclose(m.dof_damping, paper.JOINT_RESISTANCE)
    np.testing.assert_allclose(m.body_mass[1:], paper.LINK_MASS)
    np.testing.assert_allclose(m.body_ipos[1:, 0], paper.LINK_LENGTH / 2)
    np.testing.assert_allclose(m.body_inertia[1:, 2], paper.LINK_MASS * paper.LINK_LENGTH**2 / 12)
    np.testing.assert_allclose(m.key_qpos[0], paper.INITIAL_JOINT_ANGLE)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tip")
    data = mujoco.MjData(m)
    data.qpos[:] = 0
    mujoco.mj_forward(m, data)
    np.testing.assert_allclose(data.site_xpos[site], [3 * paper.LINK_LENGTH, 0, 0], atol=1e-15)


def test_template_at_n3_has_planar3s_mass_matrix() -> None:
    rendered = build_model(ArmParams())
    reference = planar3()
    rng = np.random.default_rng(0)
    for q in rng.uniform(-np.pi, np.pi, size=(20, 3)):
        np.testing.assert_allclose(
            full_mass_matrix(rendered, q), full_mass_matrix(reference, q), rtol=1e-12, atol=1e-15
        )


def test_template_at_n3_follows_planar3s_trajectory() -> None:
    rendered = build_model(ArmParams())
    reference = planar3()
    runs = []
    for model in (rendered, reference):
        data = mujoco.MjData(model)
        reset_to_initial(model, data)
        qs = []
        for k in range(4000):  # 0.4 s of free motion under a varying torque
            data.ctrl[:] = 1e-3 * np.sin(7.0 * k * model.opt.timestep + np.arange(3))
            mujoco.mj_step(model, data)
            qs.append(data.qpos.copy())
        runs.append(np.array(qs))
    assert np.ptp(runs[0], axis=0).min() > 1e-3  # the arm really moved
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-12)


def test_a_mass_matrix_entry_by_hand() -> None:
    # M[2,2] = armature + rod inertia + m (L/2)^2 for the last link alone.
    m = build_model(ArmParams())
    expected = paper.JOINT_INERTIA + paper.LINK_MASS * paper.LINK_LENGTH**2 * (1 / 12 + 1 / 4)
    assert full_mass_matrix(m, np.zeros(3))[2, 2] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("links", [2, 3, 5, 8, 12, 20])
@pytest.mark.parametrize("plane", ["horizontal", "vertical"])
def test_rendered_models_compile_and_step_without_warnings(links: int, plane: str) -> None:
    rng = np.random.default_rng(links)
    arm = ArmParams(
        lengths=tuple(rng.uniform(0.01, 0.06, links)),
        masses=tuple(rng.uniform(0.005, 0.02, links)),
        plane=plane,
        initial_angles=default_initial_angles(links),
    )
    model = build_model(arm, SimParams())
    assert model.nq == model.nu == links
    data = mujoco.MjData(model)
    reset_to_initial(model, data)
    with capture_mujoco_warnings() as warnings:
        for _ in range(2000):
            data.ctrl[:] = rng.normal(0, 1e-3, links)
            mujoco.mj_step(model, data)
    assert warnings == []
    assert not np.asarray(data.warning.number).any()
    assert np.all(np.isfinite(data.qpos))


def test_gravity_works_only_in_the_vertical_plane() -> None:
    def fall(plane: str) -> float:
        model = build_model(ArmParams(plane=plane))
        data = mujoco.MjData(model)
        reset_to_initial(model, data)
        q0 = data.qpos.copy()
        mujoco.mj_step(model, data, 2000)
        return float(np.abs(data.qpos - q0).max())

    assert fall("horizontal") == 0.0
    assert fall("vertical") > 1e-3


def test_template_renders_per_link_values() -> None:
    arm = ArmParams(lengths=(0.05, 0.04), masses=(0.02, 0.01), initial_angles=(0.1, 0.2))
    m = build_model(arm)
    np.testing.assert_allclose(m.body_mass[1:], [0.02, 0.01])
    np.testing.assert_allclose(m.body_pos[2, 0], 0.05)
    np.testing.assert_allclose(m.key_qpos[0], [0.1, 0.2])


def test_compile_error_is_a_model_error() -> None:
    with pytest.raises(ModelError, match="cannot compile"):
        compile_mjcf(
            "<mujoco><worldbody><body><joint type='nonsense'/></body></worldbody></mujoco>"
        )


def test_render_is_plain_mjcf() -> None:
    xml = render_mjcf(ArmParams())
    assert xml.startswith("<mujoco")
    assert 'integrator="RK4"' in xml
