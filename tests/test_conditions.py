"""The benchmark's conditions (``[conditions]``): each checked against something independent.

Payload against the same payload built another way; noise against a
controller that cannot feel it; torque limits against what MuJoCo applied;
delay against the law evaluated by hand on the recorded states; a push
against the same force applied as joint torques; and compiled against
Python, single against batched, under every condition.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import mujoco
import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.arm.kinematics import tip_jacobian, tip_velocity
from vlctrl.arm.model import compile_mjcf, render_mjcf
from vlctrl.control.base import Controller
from vlctrl.errors import ConfigError
from vlctrl.pipeline.runs import run_batch, run_scenario
from vlctrl.results.metrics import Metrics
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.loop import run_closed_loop
from vlctrl.sim.runner import prepare, run_prepared

TUNED = {"gains": "tuned"}
SHORT = {"duration": 0.4, "window": [0.1]}


def scenario(conditions: dict[str, Any], **overrides: Any) -> Scenario:
    overrides.setdefault("controller", TUNED)
    overrides.setdefault("sim", SHORT)
    return short_scenario(conditions=conditions, **overrides)


def test_a_payload_is_the_same_arm_as_its_mass_lumped_into_the_last_link() -> None:
    # Independent build: the payload's mass folded into link 3's inertial by hand (centre of
    # mass and parallel-axis theorem), no extra body; the same controller, the same steps.
    payload = 0.1
    plant = scenario({"payload_kg": payload})
    prepared = prepare(plant)
    arm = plant.arm
    m, length = arm.masses[-1], arm.lengths[-1]
    com = (m * length / 2 + payload * length) / (m + payload)
    rod = m * length**2 / 12
    izz = rod + m * (length / 2 - com) ** 2 + payload * (length - com) ** 2 + 1e-10
    nominal = render_mjcf(arm, plant.sim)
    old = f'<inertial pos="{length / 2} 0 0" mass="{m}"'
    last = nominal.rindex(old)
    lumped = (
        nominal[:last]
        + f'<inertial pos="{com!r} 0 0" mass="{m + payload!r}" '
        + f'diaginertia="{rod / 1000!r} {izz!r} {izz!r}"/>'
        + nominal[nominal.index("/>", last) + 2 :]
    )
    by_hand = compile_mjcf(lumped)
    assert by_hand.nbody == prepared.model.nbody - 1
    steps = plant.sim.steps
    ours = run_prepared(prepared)
    theirs = run_closed_loop(
        by_hand, prepare(plant).controller, steps, reference=prepared.reference
    )
    np.testing.assert_allclose(ours.q, theirs.q, rtol=0, atol=1e-10)
    nominal_run = run_scenario(scenario({})).recording
    assert np.max(np.abs(ours.q - nominal_run.q)) > 1e-6  # the payload did change the run


def _max_error(metrics: Metrics) -> float:
    return max(metrics.max_abs_error_mm.values())


def test_a_payload_hurts_the_model_based_controller_far_more_than_the_papers() -> None:
    # operational-space keeps the nominal model (its context has no payload)
    ratio = {}
    for name in ("virtual-link", "operational-space"):
        spec = {"name": name, "gains": "tuned"}
        nominal = run_scenario(scenario({}, controller=spec)).metrics
        loaded = run_scenario(scenario({"payload_kg": 0.1}, controller=spec)).metrics
        ratio[name] = _max_error(loaded) / _max_error(nominal)
    prepared = prepare(scenario({"payload_kg": 0.1}, controller={"name": "operational-space"}))
    assert prepared.nominal_model is not None and prepared.nominal_model.nbody == 4
    assert prepared.model.nbody == 5
    assert ratio["operational-space"] > 10 * ratio["virtual-link"]


class _Blind(Controller):
    """Torques from time alone: a controller that noise on what it sees cannot change."""

    name: ClassVar[str] = "blind"

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        pass

    def torques(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return 1e-3 * np.sin(30.0 * t + np.arange(q.shape[-1]))


def test_noise_is_on_what_the_controller_sees_not_on_the_plant() -> None:
    noisy = prepare(scenario({"noise_q_rad": 1e-3, "noise_qd_rad_s": 0.1, "seed": 4}))
    quiet = prepare(scenario({}))
    blind = [dataclasses.replace(p, controller=_Blind()) for p in (noisy, quiet)]
    a, b = (run_prepared(p) for p in blind)
    np.testing.assert_array_equal(a.q, b.q)  # the plant and the recording are untouched


def test_noise_is_reproducible_per_seed_and_differs_between_seeds() -> None:
    noise = {"noise_q_rad": 1e-5, "noise_qd_rad_s": 1e-3}
    one = run_scenario(scenario({**noise, "seed": 1})).metrics
    again = run_scenario(scenario({**noise, "seed": 1})).metrics
    other = run_scenario(scenario({**noise, "seed": 2})).metrics
    quiet = run_scenario(scenario({})).metrics
    assert one.max_abs_error_mm == again.max_abs_error_mm
    assert one.max_abs_error_mm != other.max_abs_error_mm
    assert one.max_abs_error_mm["x"] > 2 * quiet.max_abs_error_mm["x"]  # the noise is felt


def test_torque_limits_hold_and_are_what_mujoco_applied() -> None:
    limits = [0.05, 0.04, 0.03]
    prepared = prepare(scenario({"torque_limit_nm": limits}))
    np.testing.assert_array_equal(prepared.model.actuator_ctrlrange[:, 1], limits)
    recording = run_prepared(prepared)
    peak = np.max(np.abs(recording.tau), axis=0)
    assert np.all(peak <= limits) and np.allclose(peak, limits)  # saturated, and within
    # MuJoCo, stepped again with the recorded torques, applies exactly those
    data = mujoco.MjData(prepared.model)
    mujoco.mj_resetDataKeyframe(prepared.model, data, 0)
    for k in range(200):
        data.ctrl[:] = recording.tau[k]
        mujoco.mj_step(prepared.model, data)
        np.testing.assert_array_equal(data.actuator_force, recording.tau[k])
    np.testing.assert_array_equal(data.qpos, recording.q[200])


@pytest.mark.parametrize("delay", [1, 7])
@pytest.mark.parametrize("compiled", [True, False])
def test_a_delayed_controller_acts_on_the_state_delay_steps_back(
    delay: int, compiled: bool
) -> None:
    # With Ki = 0 the law is memoryless: tau_k = M(q_{k-K}) Kp (v_ref(t_k) - v_tip(k-K)).
    kp = 5.0
    s = scenario({"delay_steps": delay}, controller={"gains": {"kp": kp, "ki": 0.0}})
    prepared = prepare(s)
    recording = run_prepared(prepared, compiled=compiled, steps=300)
    assert recording.loop == ("compiled" if compiled else "python")
    lengths = np.asarray(s.arm.lengths)
    torque_map = prepared.controller.torque_map  # type: ignore[attr-defined]
    for k in (0, delay - 1, delay, 150, 299):
        seen = max(k - delay, 0)
        error = prepared.reference.velocity(recording.t[k]) - tip_velocity(
            lengths, recording.q[seen], recording.qd[seen]
        )
        expected = torque_map.torques(recording.q[seen], kp * error)
        np.testing.assert_allclose(recording.tau[k], expected, rtol=1e-10, atol=1e-15)


class _TipForceAsTorques(Controller):
    """Applies J(q)^T F for a constant tip force F over a window: the push, by hand."""

    name: ClassVar[str] = "push-by-hand"

    def __init__(self, lengths: np.ndarray, force: np.ndarray, window: tuple[float, float]):
        self.lengths, self.force, self.window = lengths, force, window

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        pass

    def torques(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        on = self.window[0] <= t < self.window[1]
        return tip_jacobian(self.lengths, q).T @ self.force if on else np.zeros_like(q)


def test_a_push_is_a_force_at_the_tip() -> None:
    force, window = np.array([0.02, -0.01]), (0.01, 0.03)
    pushed = prepare(scenario({"tip_force_n": list(force), "tip_force_window_s": list(window)}))
    free = prepare(scenario({}))
    lengths = np.asarray(free.scenario.arm.lengths)
    a = run_prepared(dataclasses.replace(pushed, controller=_Blind()), steps=500)
    by_hand = _TipForceAsTorques(lengths, force, window)
    blind_plus_hand = _Sum(_Blind(), by_hand)
    b = run_prepared(dataclasses.replace(free, controller=blind_plus_hand), steps=500)
    moved = np.max(np.abs(a.q - run_prepared(dataclasses.replace(free, controller=_Blind()),
                                             steps=500).q))  # fmt: skip
    assert moved > 1e-5  # the push moved the arm
    # within the step the tip force follows the arm (MuJoCo's Jacobian at every RK4 stage),
    # the torques J^T F are held: they agree to the step's first order
    assert np.max(np.abs(a.q - b.q)) < 1e-3 * moved


class _Sum(Controller):
    name: ClassVar[str] = "sum"

    def __init__(self, *parts: Controller) -> None:
        self.parts = parts

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        for part in self.parts:
            part.reset(q, qd)

    def torques(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return sum((part.torques(t, q, qd) for part in self.parts), np.zeros_like(q))


def test_push_metrics_see_the_push_and_the_recovery() -> None:
    s = scenario(
        {"tip_force_n": [0.0, 5.0], "tip_force_window_s": [0.2, 0.22]},
        sim={"duration": 0.6, "window": [0.05]},
    )
    push = run_scenario(s).metrics.push
    assert push is not None
    assert push.peak_error_mm > 3 * push.baseline_error_mm
    assert push.recovery_s is not None and 0.0 < push.recovery_s < 0.38
    assert run_scenario(scenario({})).metrics.push is None


def test_friction_is_mujocos_frictionloss_and_holds_a_small_torque() -> None:
    prepared = prepare(scenario({"friction_nm": 0.002}))
    np.testing.assert_array_equal(prepared.model.dof_frictionloss, 0.002)
    free = prepare(scenario({}))
    gentle = _Blind()  # 1e-3 N m, half the friction
    held = run_prepared(dataclasses.replace(prepared, controller=gentle), steps=1000)
    loose = run_prepared(dataclasses.replace(free, controller=gentle), steps=1000)
    assert np.max(np.abs(held.q - held.q[0])) < 0.05 * np.max(np.abs(loose.q - loose.q[0]))


def test_speed_sets_the_reference_rate_and_table_iii_gains_track_worse_faster() -> None:
    errors = []
    for speed in (5.0, 10.0, 20.0):
        s = scenario({"speed_rad_s": speed}, controller={"gains": "paper"})
        result = run_scenario(s)
        assert result.prepared.reference.parameters()["omega"] == speed
        errors.append(_max_error(result.metrics))
    assert errors[0] < errors[1] < errors[2]
    knot = prepare(scenario({"speed_rad_s": 8.0}, trajectory={"name": "knot"}))
    assert knot.reference.parameters()["b"] == 8.0 and knot.reference.parameters()["a"] == 4.0
    with pytest.raises(ConfigError, match="speed_rad_s sets the circle's omega"):
        scenario({"speed_rad_s": 8.0}, trajectory={"params": {"omega": 3.0}})


CONDITIONS: dict[str, dict[str, Any]] = {
    "payload": {"payload_kg": 0.1},
    "noise": {"noise_q_rad": 1e-5, "noise_qd_rad_s": 1e-3, "seed": 3},
    "limit": {"torque_limit_nm": [0.3]},
    "delay": {"delay_steps": 1},
    "friction": {"friction_nm": 1e-4},
    "push": {"tip_force_n": [0.1, 0.0], "tip_force_window_s": [0.2, 0.25]},
    "speed": {"speed_rad_s": 15.0},
}


@pytest.mark.parametrize("name", sorted(CONDITIONS))
def test_every_condition_runs_the_same_compiled_python_and_batched(name: str) -> None:
    s = scenario(CONDITIONS[name], sim={"duration": 0.25, "window": [0.05]})
    prepared = prepare(s)
    fast, slow = (
        run_prepared(prepared, steps=1200),
        run_prepared(prepared, compiled=False, steps=1200),
    )
    assert (fast.loop, slow.loop) == ("compiled", "python")
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-11)
    other = scenario(
        CONDITIONS[name], sim={"duration": 0.25, "window": [0.05]}, trajectory={"name": "knot"}
    )
    runs = run_batch([prepare(s), prepare(other)])
    single = run_scenario(s).metrics
    assert runs[0].mode == "batched" and runs[0].loop == "compiled"
    for axis in ("x", "y"):
        assert runs[0].metrics.max_abs_error_mm[axis] == pytest.approx(
            single.max_abs_error_mm[axis], rel=1e-12
        )
    assert runs[0].metrics.push == single.push


def test_conditions_the_continuous_pi_cannot_meet_are_refused() -> None:
    with pytest.raises(ConfigError, match="delay_steps needs a sampled controller"):
        scenario({"delay_steps": 2}, controller={"pi": "continuous"})
    with pytest.raises(ConfigError, match="torque_limit_nm has 2 values but the arm has 3"):
        scenario({"torque_limit_nm": [0.1, 0.2]})
