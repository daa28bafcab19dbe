"""The baseline controllers: tracking, their maths against MuJoCo, batches, options, bad input."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.arm.kinematics import tip_jacobian
from vlctrl.control.baselines.common import (
    reference_acceleration,
    tip_acceleration_bias,
)
from vlctrl.control.baselines.mink_ik import mink_available
from vlctrl.control.null_space import Posture, damped_inverse, null_space_posture_torque
from vlctrl.control.registry import controller_names
from vlctrl.control.tip_pi import TipPIController
from vlctrl.controller import VirtualLinkMap
from vlctrl.errors import ConfigError
from vlctrl.pipeline.runs import run_scenario
from vlctrl.references.trajectories import CsvTrajectory, make_trajectory
from vlctrl.scenario.gains import GAIN_SPACES, TUNED_GAINS, named_gains
from vlctrl.sim.runner import prepare
from vlctrl.studies.tuning import TuningRule

BASELINES = [
    "jacobian-transpose",
    "virtual-link-posture",
    "resolved-rate",
    "damped-least-squares",
    "operational-space",
    "mink",
]
UNEQUAL_LENGTHS = [0.04, 0.035, 0.025, 0.02, 0.012]
UNEQUAL_ARM: dict[str, Any] = {"links": 5, "lengths": UNEQUAL_LENGTHS}


def _needs(name: str) -> None:
    if name == "mink" and not mink_available():
        pytest.skip("mink is not installed (pip install 'vlctrl[mink]')")


def test_every_baseline_is_registered_with_a_gain_space() -> None:
    names = controller_names()
    for name in BASELINES:
        assert name in names
        assert name in GAIN_SPACES
        assert name in TUNED_GAINS, f"run `vlctrl tune {name}` and store it in vlctrl/gains.py"


# The larger of the x and y RMS errors [mm] of each baseline on the 0.6 s circle below, as
# measured; the test holds each within 1.5x either way.
MEASURED_RMS_MM = {
    "jacobian-transpose": 0.004735,
    "virtual-link-posture": 0.004819,
    "resolved-rate": 0.001019,
    "damped-least-squares": 0.001146,
    "operational-space": 3.918e-06,
    "mink": 0.002777,
}


@pytest.mark.parametrize("name", BASELINES)
def test_each_baseline_tracks_the_circle_with_tuned_gains(name: str) -> None:
    _needs(name)
    result = run_scenario(
        short_scenario(controller={"name": name, "gains": "tuned"}, sim={"duration": 0.6})
    )
    assert result.metrics.status == "completed"
    rms = result.metrics.rms_error_mm
    measured = MEASURED_RMS_MM[name]
    assert measured / 1.5 < max(rms.values()) < 1.5 * measured, rms
    parameters = result.prepared.controller.parameters()
    first, second = GAIN_SPACES[name].parameter_names
    assert parameters[first] == TUNED_GAINS[name].kp
    assert parameters[second] == pytest.approx(TUNED_GAINS[name].ki)


def test_operational_space_with_the_exact_model_tracks_to_ten_micrometres() -> None:
    result = run_scenario(
        short_scenario(
            controller={"name": "operational-space", "gains": "tuned"}, sim={"duration": 0.6}
        )
    )
    rms = result.metrics.rms_error_mm
    # measured 3.92e-6 / 3.34e-6 mm
    assert 2.6e-6 < rms["x"] < 5.9e-6 and 2.2e-6 < rms["y"] < 5.0e-6, rms
    # The same controller with a 20 % wrong model is measurably worse: the model matters.
    wrong = run_scenario(
        short_scenario(
            controller={
                "name": "operational-space",
                "gains": "tuned",
                "options": {"model_scale": 0.8},
            },
            sim={"duration": 0.6},
        )
    )
    # measured 0.00191 mm, 490 times the exact model's
    assert max(wrong.metrics.rms_error_mm.values()) > 200 * max(rms.values())


@pytest.mark.parametrize("arm", [{}, UNEQUAL_ARM])
def test_jacobian_transpose_torques_are_mujoco_jacobian_transpose_times_force(arm: dict) -> None:
    prepared = prepare(short_scenario(arm=arm, controller={"name": "jacobian-transpose"}))
    model, controller = prepared.model, prepared.controller
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")
    rng = np.random.default_rng(1)
    n = model.nv
    controller.reset(np.zeros(n), np.zeros(n))
    for step in range(20):
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.normal(size=n)
        tau = controller.torques(step * 1e-4, q, qd)
        force = controller.diagnostics()["force"]
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        jacp = np.zeros((3, n))
        mujoco.mj_jacSite(model, data, jacp, None, site)
        np.testing.assert_allclose(tau, jacp[:2].T @ force, rtol=1e-12, atol=1e-15)


def test_jacobian_transpose_runs_compiled_and_matches_its_numpy_law() -> None:
    from vlctrl.sim.loop import run_closed_loop

    prepared = prepare(short_scenario(controller={"name": "jacobian-transpose", "gains": "tuned"}))
    assert prepared.controller.compiled() is not None
    fast = run_closed_loop(prepared.model, prepared.controller, 2000, reference=prepared.reference)
    slow = run_closed_loop(
        prepared.model, prepared.controller, 2000, reference=prepared.reference, compiled=False
    )
    np.testing.assert_allclose(fast.tau, slow.tau, rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("name", BASELINES)
def test_baselines_broadcast_over_a_batch_of_arms(name: str) -> None:
    _needs(name)
    prepared = prepare(short_scenario(arm=UNEQUAL_ARM, controller={"name": name, "gains": "tuned"}))
    controller = prepared.controller
    rng = np.random.default_rng(2)
    q = np.asarray(prepared.scenario.arm.initial_angles) + rng.normal(size=(3, 5)) * 0.05
    qd = rng.normal(size=(3, 5)) * 0.3
    controller.reset(q, np.zeros_like(q))
    batch = [controller.torques(k * 1e-4, q, qd) for k in range(12)]
    assert batch[0].shape == (3, 5)
    for i in range(3):
        controller.reset(q[i], np.zeros(5))
        for k in range(12):
            np.testing.assert_allclose(
                controller.torques(k * 1e-4, q[i], qd[i]), batch[k][i], rtol=1e-12, atol=1e-15
            )


def test_damped_inverse_is_the_pseudoinverse_without_damping_and_shrinks_with_it() -> None:
    rng = np.random.default_rng(3)
    jac = tip_jacobian(rng.uniform(0.01, 0.05, (4, 6)), rng.uniform(-2, 2, (4, 6)))
    np.testing.assert_allclose(damped_inverse(jac), np.linalg.pinv(jac), rtol=1e-9, atol=1e-12)
    lam = 0.02
    expected = jac.swapaxes(-1, -2) @ np.linalg.inv(jac @ jac.swapaxes(-1, -2) + lam**2 * np.eye(2))
    np.testing.assert_allclose(damped_inverse(jac, lam), expected, rtol=1e-10)


def test_tip_acceleration_bias_equals_mujoco_jacobian_derivative() -> None:
    prepared = prepare(short_scenario(arm=UNEQUAL_ARM))
    model = prepared.model
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")
    body = model.site_bodyid[site]
    rng = np.random.default_rng(4)
    for _ in range(5):
        q, qd = rng.uniform(-2, 2, 5), rng.normal(size=5)
        data.qpos[:], data.qvel[:] = q, qd
        mujoco.mj_forward(model, data)
        jdot = np.zeros((3, 5))
        mujoco.mj_jacDot(model, data, jdot, None, data.site_xpos[site], body)
        np.testing.assert_allclose(
            tip_acceleration_bias(UNEQUAL_LENGTHS, q, qd),
            (jdot @ qd)[:2],
            rtol=1e-9,
            atol=1e-12,
        )


def test_reference_acceleration_is_the_velocitys_derivative(tmp_path: Path) -> None:
    start = np.array([0.02, 0.1])
    for name in ("circle", "eight", "knot"):
        reference = make_trajectory(name, {}, start)
        for t in (0.0, 0.3, 1.7):
            h = 1e-6
            numeric = (reference.velocity(t + h) - reference.velocity(t - h)) / (2 * h)
            np.testing.assert_allclose(reference_acceleration(reference, t), numeric, atol=1e-6)
    path = tmp_path / "path.csv"
    times = np.linspace(0, 1, 201)
    path.write_text("t,x,y\n" + "\n".join(f"{a},{0.02 + 0.01 * a * a},{0.1}" for a in times))
    csv = make_trajectory("csv", {"path": str(path)}, start)
    assert isinstance(csv, CsvTrajectory)
    np.testing.assert_allclose(reference_acceleration(csv, 0.5), [0.02, 0.0], atol=1e-6)


def test_null_space_posture_torque_exerts_no_static_tip_force() -> None:
    rng = np.random.default_rng(5)
    q = rng.uniform(-1, 1, (4, 5))
    qd = rng.normal(size=(4, 5))
    jac = tip_jacobian(UNEQUAL_LENGTHS, q)
    tau = null_space_posture_torque(jac, q, qd, Posture(0.7, 0.05, np.zeros(5)))
    tip_force = np.einsum("...ni,...n->...i", damped_inverse(jac), tau)  # (J^+)^T tau
    np.testing.assert_allclose(tip_force, 0.0, atol=1e-12)
    assert np.abs(tau).max() > 0.01


def test_virtual_link_posture_is_the_papers_law_plus_a_null_space_term() -> None:
    scenario = short_scenario(controller={"name": "virtual-link-posture"})
    prepared = prepare(scenario)
    paper_law = prepare(short_scenario()).controller
    assert isinstance(paper_law, TipPIController)
    assert isinstance(paper_law.torque_map, VirtualLinkMap) and paper_law.posture is None
    rng = np.random.default_rng(6)
    q, qd = rng.uniform(-1, 1, 3), rng.normal(size=3)
    prepared.controller.reset(q, qd)
    paper_law.reset(q, qd)
    extra = prepared.controller.torques(0.0, q, qd) - paper_law.torques(0.0, q, qd)
    jac = tip_jacobian(scenario.arm.lengths, q)
    np.testing.assert_allclose(damped_inverse(jac).T @ extra, 0.0, atol=1e-12)
    assert np.abs(extra).max() > 1e-3


@pytest.mark.parametrize(
    ("controller", "message"),
    [
        ({"name": "resolved-rate", "options": {"gain": 3}}, "unknown option 'gain'"),
        ({"name": "operational-space", "options": {"null_damping": -1}}, "must be >= 0"),
        ({"name": "damped-least-squares", "options": {"damping": "big"}}, "finite number"),
        ({"name": "resolved-rate", "gains": "paper"}, "has no 'paper' gains"),
        ({"name": "jacobian-transpose", "options": {"posture_stiffness": True}}, "finite number"),
    ],
)
def test_bad_controller_settings_are_one_line_errors(controller: dict, message: str) -> None:
    controller = {"gains": "tuned", **controller}
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        prepare(short_scenario(controller=controller))


def test_controllers_without_the_papers_pi_default_to_their_tuned_gains() -> None:
    assert (
        short_scenario(controller={"name": "operational-space"}).controller.gains
        == (TUNED_GAINS["operational-space"])
    )
    with pytest.raises(ConfigError) as info:
        short_scenario(controller={"name": "operational-space", "gains": "paper"})
    assert "Table III" in str(info.value) and "tuned" in str(info.value)
    assert named_gains("paper", "jacobian-transpose").name == "paper"


def test_mink_says_how_to_install_it_when_absent(monkeypatch: pytest.MonkeyPatch) -> None:
    import vlctrl.control.baselines.mink_ik as mink_ik

    monkeypatch.setattr(mink_ik, "mink_available", lambda: False)
    with pytest.raises(ConfigError, match=r"pip install 'vlctrl\[mink\]'"):
        prepare(short_scenario(controller={"name": "mink", "gains": "tuned"}))


def test_mink_refuses_an_ik_rate_that_does_not_divide_the_control_rate() -> None:
    _needs("mink")
    with pytest.raises(ConfigError, match="ik_rate_hz 3000 must divide"):
        prepare(
            short_scenario(
                controller={"name": "mink", "gains": "tuned", "options": {"ik_rate_hz": 3000}}
            )
        )


@pytest.mark.slow  # re-tunes every baseline; the quick twin is the next test
@pytest.mark.parametrize("name", BASELINES)
def test_stored_tuned_gains_are_the_procedures_result(name: str) -> None:
    from vlctrl.studies.tuning import tune

    _needs(name)
    result = tune(name)
    assert result.best is not None
    assert (result.best.gains.kp, result.best.gains.ki) == (
        TUNED_GAINS[name].kp,
        TUNED_GAINS[name].ki,
    )


def check_the_stored_gains_meet(rule: TuningRule) -> None:
    """Each stored tuned set is feasible under ``rule``, and completes with both gains doubled.

    One batch per controller (the stored and the doubled set share a model).
    """
    from vlctrl.studies.sweep import run_many
    from vlctrl.studies.tuning import Candidate, TuningResult

    names = [name for name in BASELINES if name != "mink" or mink_available()]
    scenarios = []
    for name in names:
        stored = TUNED_GAINS[name]
        doubled = replace(stored, kp=stored.kp * rule.gain_margin, ki=stored.ki * rule.gain_margin)
        scenarios += [
            rule.scenario(name).with_gains(stored),
            rule.scenario(name).with_gains(doubled),
        ]
    results = run_many(scenarios, workers=1)
    for i, name in enumerate(names):
        tuned = Candidate.from_sweep(TUNED_GAINS[name], results[2 * i])
        stressed = Candidate.from_sweep(TUNED_GAINS[name], results[2 * i + 1])
        assert TuningResult(name, rule, (), None).feasible(tuned), name
        assert stressed.completed, name


def test_every_stored_tuned_gain_set_meets_the_tuning_rule() -> None:
    """The cheap half of the re-tune above, over the first second of the rule's run.

    A set's peak torque comes in the start-up, where the reference sets off at A w from rest,
    and gains that destabilise the loop make the arm run away over the loop's fast time
    constants; the full run is the next test's.
    """
    check_the_stored_gains_meet(replace(TuningRule(), duration=1.0, window=(0.5, 1.0)))


@pytest.mark.slow  # the rule's full 3 s runs; the quick twin is the test above
def test_every_stored_tuned_gain_set_meets_the_tuning_rule_over_its_full_run() -> None:
    check_the_stored_gains_meet(TuningRule())
