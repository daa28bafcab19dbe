"""The bond-graph reference under a run's conditions, against MuJoCo (`vlctrl validate`).

The reference models the payload (an I on the tip's velocity junctions), the
push (effort sources there, switched at the control steps), torque limits
(the torque Se saturated), delay (the digital controller sees its own state
K steps back) and speed (the reference trajectory's rate); it refuses
friction and sensor noise with a one-line ConfigError.

Each case runs 0.1 s of the 3-link arm, circle. The agreement measured on
this machine is in the table (LSODA at rtol 1e-12 sets it for the digital
PI and for free motion; MuJoCo's RK4 for the continuous PI); each bound sits
30-110 times above it (7-10 times where MuJoCo's RK4 sets the agreement on a
fast transient, and where the continuous PI saturates, whose tests check the
convergence with dt instead), and every condition changes MuJoCo's own run
by at least 1e3 times its bound, so none is compared at rest or unchanged.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vlctrl.arm.kinematics import tip_position
from vlctrl.arm.model import PAYLOAD_INERTIA
from vlctrl.bondgraph import assign_causality
from vlctrl.bondgraph_ref import (
    PAYLOAD_ROTATIONAL_INERTIA,
    arm_graph,
    held_spans,
    push_schedule,
    simulate_reference,
)
from vlctrl.cli import main
from vlctrl.errors import ConfigError
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.scenario.specs import ArmParams, Conditions, Scenario
from vlctrl.studies.validation import run_mujoco, validate


def scenario(
    conditions: dict[str, Any],
    *,
    plane: str = "horizontal",
    gains: str | None = "paper",
    pi: str = "tustin",
    duration: float = 0.1,
    dt: float = 1e-4,
) -> Scenario:
    mapping: dict[str, Any] = {
        "arm": {"plane": plane},
        "sim": {"duration": duration, "window": [0.0], "dt": dt},
        "conditions": conditions,
    }
    if gains is not None:
        mapping["controller"] = {"gains": gains, "pi": pi}
    return scenario_from_mapping(mapping)


PAYLOAD = {"payload_kg": 0.1}
# off the control grid on purpose: on over the steps 0.0201 <= t_k <= 0.05 s, as MuJoCo's loop
PUSH = {"tip_force_n": [0.05, -0.05], "tip_force_window_s": [0.02004, 0.05004]}
HARD_PUSH = {"tip_force_n": [2.0, 1.0], "tip_force_window_s": [0.02004, 0.05004]}  # tuned gains

LIMIT = {"torque_limit_nm": [0.1]}
LIMITS = {"torque_limit_nm": [0.3, 0.2, 0.1]}
FAST = {"speed_rad_s": 20.0}

# id: (conditions, plane, gains (None: free motion), pi, tip bound [m], joint bound [rad]),
# with the tip and joint deviations measured above each
CASES: dict[str, tuple[dict[str, Any], str, str | None, str, float, float]] = {
    # 8.2e-14 m, 9.7e-13 rad
    "payload-free-vertical": (PAYLOAD, "vertical", None, "tustin", 5e-12, 5e-11),
    # 4.3e-12 m, 4.6e-11 rad
    "payload-digital-horizontal-paper": (PAYLOAD, "horizontal", "paper", "tustin", 3e-10, 3e-9),
    # 1.4e-11 m, 3.7e-10 rad
    "payload-digital-vertical-tuned": (PAYLOAD, "vertical", "tuned", "tustin", 1e-9, 3e-8),
    # 1.2e-11 m, 2.9e-10 rad, at t = 12 ms (the start-up transient: MuJoCo's RK4)
    "payload-continuous-horizontal-tuned": (
        PAYLOAD,
        "horizontal",
        "tuned",
        "continuous",
        1e-9,
        3e-8,
    ),
    # 9.4e-15 m, 1.6e-13 rad
    "payload-continuous-vertical-paper": (PAYLOAD, "vertical", "paper", "continuous", 1e-12, 1e-11),
    # 1.8e-13 m, 2.1e-13 rad: the push moves the arm that would rest in the horizontal plane
    "push-free-horizontal": (PUSH, "horizontal", None, "tustin", 1e-11, 1e-11),
    # 2.7e-13 m, 1.3e-12 rad
    "push-free-vertical": (PUSH, "vertical", None, "tustin", 1e-11, 5e-11),
    # 1.6e-11 m, 1.1e-10 rad
    "push-digital-vertical-paper": (PUSH, "vertical", "paper", "tustin", 1e-9, 1e-8),
    # 1.2e-11 m, 3.8e-11 rad
    "push-digital-horizontal-tuned": (HARD_PUSH, "horizontal", "tuned", "tustin", 1e-9, 3e-9),
    # 3.2e-14 m, 1.6e-13 rad
    "push-continuous-horizontal-paper": (PUSH, "horizontal", "paper", "continuous", 1e-12, 1e-11),
    # 3.9e-10 m, 2.0e-9 rad at t = 50.3 ms, just after the push ends: MuJoCo's RK4 on the fast
    # transient the jump excites (18.8 times smaller at dt/2; the reference's rtol changes nothing)
    "push-continuous-vertical-tuned": (HARD_PUSH, "vertical", "tuned", "continuous", 3e-9, 2e-8),
    # 1.1e-11 m, 1.8e-10 rad
    "payload+push-digital-vertical-tuned": (
        {**PAYLOAD, **HARD_PUSH},
        "vertical",
        "tuned",
        "tustin",
        1e-9,
        2e-8,
    ),
    # 1.5e-11 m, 1.4e-10 rad; saturated on most steps
    "limit-digital-horizontal-tuned": (LIMIT, "horizontal", "tuned", "tustin", 1e-9, 1e-8),
    # 5.6e-12 m, 3.9e-11 rad
    "limits-digital-vertical-tuned": (LIMITS, "vertical", "tuned", "tustin", 5e-10, 3e-9),
    # 2.0e-11 m, 6.8e-11 rad
    "delay1-digital-horizontal-tuned": (
        {"delay_steps": 1},
        "horizontal",
        "tuned",
        "tustin",
        1e-9,
        5e-9,
    ),
    # 9.4e-12 m, 8.2e-11 rad
    "delay3-digital-vertical-paper": (
        {"delay_steps": 3},
        "vertical",
        "paper",
        "tustin",
        5e-10,
        5e-9,
    ),
    # 2.4e-11 m, 6.1e-11 rad
    "speed-digital-horizontal-paper": (FAST, "horizontal", "paper", "tustin", 1e-9, 5e-9),
    # 7.3e-14 m, 2.8e-13 rad
    "speed-continuous-vertical-paper": (FAST, "vertical", "paper", "continuous", 3e-12, 2e-11),
}


@pytest.mark.parametrize(
    ("conditions", "plane", "gains", "pi", "tip_bound", "joint_bound"),
    list(CASES.values()),
    ids=list(CASES),
)
def test_the_reference_meets_mujoco_under_the_condition(
    conditions: dict[str, Any],
    plane: str,
    gains: str | None,
    pi: str,
    tip_bound: float,
    joint_bound: float,
) -> None:
    s = scenario(conditions, plane=plane, gains=gains, pi=pi)
    result = validate(s, controller=gains is not None)
    assert result.mujoco.status == "completed" and result.mujoco.steps == 1000
    assert result.max_tip_deviation_m <= tip_bound
    assert result.max_joint_deviation_rad <= joint_bound
    # the condition changed MuJoCo's run far beyond the bound (measured: tip 3e-6 to 5e-3 m,
    # joints 1.7e-5 to 0.1 rad): the reference models it, it does not merely sit near it
    nominal = run_mujoco(
        scenario({}, plane=plane, gains=gains, pi=pi), controller=gains is not None
    )
    tip = tip_position(s.arm.lengths, nominal.q)
    changed = np.max(np.linalg.norm(tip - result.mujoco_tip, axis=-1))
    assert changed >= 1e3 * tip_bound
    assert np.max(np.abs(nominal.q - result.mujoco.q)) >= 1e3 * joint_bound


def test_the_payload_is_an_inertia_on_the_tips_velocity_junctions() -> None:
    # exact: the payload's I is dependent on the joint inertias (the I-field takes it), its
    # weight is an Se there; pads: it hangs from the tip through a pad, in integral causality
    arm = ArmParams(plane="vertical")
    exact = arm_graph(arm, "exact", payload_kg=0.1)
    (bond,) = exact.bonds_of("payload_x")
    assert bond.tail == "v_tip_x"
    assert exact.element("gravity_payload").value == pytest.approx(-0.1 * arm.gravity)
    assert exact.element("J3").value == arm.rod_inertias[-1] + PAYLOAD_ROTATIONAL_INERTIA
    causality = assign_causality(exact)
    assert {"I:payload_x", "I:payload_y"} <= set(causality.derivative)
    pads = assign_causality(arm_graph(arm, "pads", payload_kg=0.1))
    assert pads.derivative == ()
    assert pads.storage["payload_x"] == "integral"
    assert "payload_x" not in [e.name for e in arm_graph(arm).elements]  # no payload: none
    # the plant's point mass: the same rotational inertia as MuJoCo's (not imported there)
    assert PAYLOAD_ROTATIONAL_INERTIA == PAYLOAD_INERTIA


def test_payload_pads_approach_the_exact_payload_as_they_stiffen() -> None:
    # 0.05 s, vertical plane, Table III gains: the payload lags the tip by its pad's give,
    # m g / K; measured 8.3e-6 m (K = 1e4) and 8.4e-7 m (K = 1e5): 1/K
    s = scenario(PAYLOAD, plane="vertical", duration=0.05)
    soft, stiff = (
        validate(s, formulation="pads", pad_stiffness=k).max_tip_deviation_m for k in (1e4, 1e5)
    )
    assert 1e-6 < soft <= 3e-5
    assert 6.0 <= soft / stiff <= 15.0


def test_the_push_is_on_over_the_control_steps_in_its_window() -> None:
    t = np.arange(1000) * 1e-4
    force = push_schedule(Conditions(**PUSH), t)  # type: ignore[arg-type]
    on = np.flatnonzero(force[:, 0])
    assert (on[0], on[-1]) == (201, 500)  # 0.02004 <= t_k < 0.05004: t_201 .. t_500
    np.testing.assert_array_equal(force[on], [[0.05, -0.05]] * on.size)
    assert not push_schedule(Conditions(), t).any()
    assert held_spans(force) == [(0, 201), (201, 501), (501, 999)]
    assert held_spans(np.zeros((1, 2))) == []
    assert held_spans(np.zeros((5, 2))) == [(0, 4)]
    reference = simulate_reference(scenario(PUSH, duration=0.06), controller=False)
    assert reference.tip_force is not None
    np.testing.assert_array_equal(reference.tip_force, force[:600])


def test_the_torque_limit_is_what_both_applied() -> None:
    # the reference's saturated torques are MuJoCo's recorded ones (the same law at states
    # 1e-10 rad apart); measured 4.4e-10 N m, with 53 % of the torques saturated at 0.1 N m
    result = validate(scenario({"torque_limit_nm": [0.1]}, gains="tuned", duration=0.03))
    tau = result.reference.tau
    assert np.max(np.abs(tau)) == 0.1
    assert np.mean(np.abs(tau) == 0.1) > 0.2  # saturated on many steps: the limit is felt
    np.testing.assert_allclose(tau, result.mujoco.tau, rtol=0, atol=1e-8)


def test_continuous_pi_saturation_is_met_to_mujocos_rk4_across_the_kinks() -> None:
    # the torque saturates for the first 12 ms (5 kinks, where the torque's slope jumps):
    # RK4 loses its order there, so the agreement falls 3-5 times per halving of dt, not 16.
    # Measured over 0.05 s: tip 1.9e-9 m, joints 1.4e-6 rad at dt; 2.9e-7 rad at dt/2
    # (ratio 4.8); the reference's tolerance (rtol 1e-13) changes nothing.
    limit = {"torque_limit_nm": [0.5]}
    coarse, fine = (
        validate(scenario(limit, gains="tuned", pi="continuous", duration=0.05, dt=dt))
        for dt in (1e-4, 5e-5)
    )
    assert np.max(np.abs(coarse.reference.tau)) == 0.5
    assert coarse.max_tip_deviation_m <= 2e-8
    assert coarse.max_joint_deviation_rad <= 1e-5
    assert 2.0 <= coarse.max_joint_deviation_rad / fine.max_joint_deviation_rad <= 10.0


@pytest.mark.parametrize(
    ("conditions", "condition"),
    [
        ({"friction_nm": 1e-4}, "friction_nm"),
        ({"noise_q_rad": 1e-5, "seed": 2}, "sensor noise"),
        ({"noise_qd_rad_s": 1e-3}, "sensor noise"),
    ],
)
def test_what_the_reference_does_not_model_is_refused(
    conditions: dict[str, Any], condition: str
) -> None:
    s = scenario(conditions, duration=0.01)
    for call in (simulate_reference, validate):
        with pytest.raises(ConfigError, match="does not model") as raised:
            call(s)
        message = str(raised.value)
        assert condition in message and "\n" not in message


def test_free_motion_accepts_what_only_a_controller_would_feel() -> None:
    # no controller: noise, delay and limits change nothing, on either side
    felt_by_a_controller = {"noise_q_rad": 1e-3, "delay_steps": 2, "torque_limit_nm": [0.01]}
    s = scenario(felt_by_a_controller, plane="vertical", duration=0.02)
    result = validate(s, controller=False)
    assert result.max_tip_deviation_m <= 5e-12  # measured 5.5e-14 m
    with pytest.raises(ConfigError, match="friction_nm"):
        validate(scenario({"friction_nm": 1e-3}, duration=0.01), controller=False)


def test_cli_validate_records_the_conditions(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "v"
    args = ["validate", "--duration", "0.02", "--payload", "0.1", "--push", "0.05,-0.05"]
    args += ["--push-window", "0.005", "0.01", "--out", str(out)]
    assert main(args) == 0
    record = json.loads((out / "validation.json").read_text())
    assert record["conditions"]["payload_kg"] == 0.1
    assert record["conditions"]["tip_force_n"] == [0.05, -0.05]
    assert record["conditions"]["tip_force_window_s"] == [0.005, 0.01]
    assert record["conditions"]["friction_nm"] == 0.0  # every key, defaults included
    assert record["max_tip_deviation_m"] <= 1e-9
    capsys.readouterr()
    code = main(
        ["validate", "--duration", "0.01", "--friction", "1e-4", "--out", str(tmp_path / "f")]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert "friction_nm" in err and len(err.strip().splitlines()) == 1
