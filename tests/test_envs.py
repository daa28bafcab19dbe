"""The Gymnasium environment: it passes Gymnasium's checker, and it is the benchmark, not a copy."""

from __future__ import annotations

import math
import warnings
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from helpers import REPO

import vlctrl
import vlctrl.envs
from vlctrl.arm.kinematics import tip_position
from vlctrl.envs.arm_tracking import OBSERVATION_FIELDS, ArmTrackingEnv
from vlctrl.errors import ConfigError

ID = "vlctrl/ArmTracking-v0"
CASE1 = REPO / "scenarios" / "case1_circle.toml"
SHORT: dict[str, Any] = {"duration": 0.2, "window": 0.05}


def _env(scenario: Any = CASE1, **kwargs: Any) -> ArmTrackingEnv:
    env = gymnasium.make(ID, scenario=scenario, **kwargs).unwrapped
    assert isinstance(env, ArmTrackingEnv)
    return env


def test_import_registers_the_environment_and_it_passes_the_checker() -> None:
    assert vlctrl.envs.ENV_ID == ID and ID in gymnasium.registry
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for render_mode in (None, "rgb_array"):
            check_env(_env(duration=0.01, window=0.0, render_mode=render_mode))
    messages = {str(w.message) for w in caught}
    # unbounded observations (joint angles and rates have no bounds) are all it warns about
    assert all("Box observation space" in m and "infinity" in m for m in messages), messages


def _drive(env: ArmTrackingEnv, controller: vlctrl.Controller) -> tuple[list[Any], list[Any]]:
    """Step ``env`` with ``controller``'s torques on what it observes; the infos and rewards."""
    observation, info = env.reset()
    infos, rewards = [info], []
    controller.reset(info["q"], info["qd"])
    while True:
        parts = env.split_observation(observation)
        tau = controller.torques(info["t"], parts["q"], parts["qd"])
        observation, reward, terminated, truncated, info = env.step(tau)
        infos.append(info)
        rewards.append(reward)
        if terminated or truncated:
            return infos, rewards


CONDITIONS = [
    pytest.param({"gains": "tuned"}, id="nominal"),
    pytest.param(
        {
            "gains": "tuned",
            "noise_q": 2e-6,
            "noise_qd": 1e-4,
            "seed": 3,
            "delay": 1,
            "torque_limit": 0.6,
            "push": (0.05, 0.0),
            "push_window": (0.1, 0.12),
            "payload": 0.002,
            "friction": 1e-4,
        },
        id="every-condition",
    ),
    pytest.param(
        {
            "links": 5,
            "lengths": 0.0264,
            "plane": "vertical",
            "trajectory": "knot",
            "controller": "jacobian-transpose",
            "gains": "tuned",
            "substeps": 2,
        },
        id="five-links-vertical-knot",
    ),
]


@pytest.mark.parametrize("overrides", CONDITIONS)
def test_driven_by_the_scenarios_controller_it_reproduces_vlctrl_run(
    overrides: dict[str, Any],
) -> None:
    scenario = vlctrl.load_scenario(None if "links" in overrides else CASE1, **SHORT, **overrides)
    env = _env(scenario)
    infos, _ = _drive(env, vlctrl.make_controller(scenario))
    compiled, python = vlctrl.run(scenario), vlctrl.run(scenario, compiled=False)
    assert (compiled.recording.loop, python.recording.loop) == ("compiled", "python")
    assert not compiled.diverged and len(infos) == scenario.sim.steps + 1
    # the tip errors the environment reports, scored by hand over the window
    t = np.array([info["t"] for info in infos[:-1]])
    error = np.array([info["tip_error_m"] for info in infos[:-1]]) * 1e3
    inside = t >= 0.05 - 1e-9
    env_metrics = env.metrics()
    for axis, name in enumerate("xy"):
        rms = float(np.sqrt(np.mean(error[inside, axis] ** 2)))
        worst = float(np.abs(error[inside, axis]).max())
        for run in (compiled, python):  # measured: equal to the Python run, 2e-11 to compiled
            assert math.isclose(rms, run.metrics["rms_error_mm"][name], rel_tol=1e-9)
            assert math.isclose(worst, run.metrics["max_abs_error_mm"][name], rel_tol=1e-9)
        # the environment is the Python loop step for step; the compiled loop agrees to rounding
        assert env_metrics["rms_error_mm"][name] == python.metrics["rms_error_mm"][name]
        assert math.isclose(
            compiled.metrics["rms_error_mm"][name], python.metrics["rms_error_mm"][name],
            rel_tol=1e-10,
        )  # fmt: skip
    np.testing.assert_allclose(compiled.recording.q, python.recording.q, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(env.recording().tau, python.recording.tau)
    np.testing.assert_array_equal(env.recording().q, python.recording.q)


def test_the_observation_is_what_the_controller_sees() -> None:
    plain = _env(**SHORT)
    observation, info = plain.reset()
    parts = plain.split_observation(observation)
    assert list(parts) == list(OBSERVATION_FIELDS) and observation.shape == (18,)
    np.testing.assert_array_equal(parts["q"], info["q"])
    np.testing.assert_array_equal(parts["qd"], info["qd"])
    np.testing.assert_allclose(parts["tip"], tip_position(plain.scenario.arm.lengths, info["q"]))
    np.testing.assert_allclose(parts["error"], parts["reference"] - parts["tip"])
    np.testing.assert_allclose(parts["error"], info["tip_error_m"], atol=1e-15)
    np.testing.assert_allclose(parts["reference_velocity"], [0.0, 0.1], atol=1e-15)  # circle start
    np.testing.assert_allclose(parts["velocity_error"], [0.0, 0.1], atol=1e-15)  # at rest
    late = _env(**SHORT, delay=3)
    observation, info = late.reset()
    true_q, seen_q = [info["q"]], [late.split_observation(observation)["q"]]
    for _ in range(20):
        observation, *_, info = late.step(np.full(3, 0.05))
        true_q.append(info["q"])
        seen_q.append(late.split_observation(observation)["q"])
    np.testing.assert_array_equal(seen_q[3:], true_q[:-3])  # 3 steps late, exactly
    np.testing.assert_array_equal(seen_q[:3], [true_q[0]] * 3)  # the initial state before that
    assert not np.array_equal(seen_q[3:], true_q[3:])
    noisy = _env(**SHORT, noise_q=1e-4, noise_qd=1e-3)
    observation, info = noisy.reset()
    noise = []
    for _ in range(400):
        parts = noisy.split_observation(observation)
        noise.append(np.concatenate([parts["q"] - info["q"], parts["qd"] - info["qd"]]))
        observation, *_, info = noisy.step(np.zeros(3))
    spread = np.std(noise, axis=0)
    assert np.all((0.85e-4 < spread[:3]) & (spread[:3] < 1.15e-4)), spread
    assert np.all((0.85e-3 < spread[3:]) & (spread[3:] < 1.15e-3)), spread


def test_reward_info_truncation_and_reset() -> None:
    env = _env(**SHORT, torque_weight=0.5)
    _, info = env.reset()
    assert set(info) >= {"t", "q", "qd", "tip_error_m", "tau", "status"}
    assert info["t"] == 0.0 and info["status"] == "running"
    np.testing.assert_array_equal(info["tau"], 0.0)
    steps = env.scenario.sim.steps
    tau = np.array([0.01, -0.02, 0.005])
    for k in range(steps):
        _, reward, terminated, truncated, info = env.step(tau)
        assert not terminated and truncated == (k == steps - 1)
    assert math.isclose(info["t"], 0.2) and info["status"] == "completed"
    assert math.isclose(
        reward,
        -1e3 * float(np.linalg.norm(info["tip_error_m"])) - 0.5 * float(tau @ tau),
        rel_tol=1e-12,
    )
    error = np.asarray(env.stepper.reference.position(0.2)) - tip_position(
        env.scenario.arm.lengths, info["q"]
    )
    np.testing.assert_allclose(info["tip_error_m"], error, atol=1e-15)
    with pytest.raises(ConfigError, match="the run is over"):
        env.step(tau)
    again, info = env.reset()
    assert info["t"] == 0.0 and np.array_equal(again[:3], env.scenario.arm.initial_angles)


@pytest.mark.parametrize(
    ("action", "reason"),
    [
        (np.array([np.nan, 0.0, 0.0]), "controller returned a non-finite torque at t = 0.0010 s"),
        (np.array([1e12, 0.0, 0.0]), "MuJoCo warned during the step at t = 0.0010 s"),
    ],
)
def test_a_diverging_step_terminates_the_episode(action: np.ndarray, reason: str) -> None:
    env = _env(**SHORT)
    env.reset()
    for _ in range(10):
        env.step(np.zeros(3))
    observation, reward, terminated, truncated, info = env.step(action)
    assert terminated and not truncated and info["status"] == "diverged"
    assert info["reason"].startswith(reason)
    assert np.all(np.isfinite(observation)) and reward == -132.0
    assert env.metrics()["status"] == "diverged"


def test_action_bounds_and_bad_arguments() -> None:
    space = _env(**SHORT).action_space
    assert isinstance(space, gymnasium.spaces.Box) and space.high.tolist() == [1.0, 1.0, 1.0]
    limited = _env(**SHORT, torque_limit=[0.5, 0.4, 0.3])
    assert isinstance(limited.action_space, gymnasium.spaces.Box)
    assert limited.action_space.low.tolist() == [-0.5, -0.4, -0.3]
    limited.reset()
    *_, info = limited.step(np.array([2.0, -2.0, 0.1]))
    np.testing.assert_array_equal(info["tau"], [0.5, -0.4, 0.1])  # the limits clip, as in a run
    for kwargs, message in (
        ({"pi": "continuous"}, "pi = 'continuous'"),
        ({"torque_weight": -1.0}, "torque_weight must be a finite number >= 0"),
        ({"duraton": 1.0}, "unknown scenario override 'duraton'"),
    ):
        with pytest.raises(ConfigError, match=message):
            _env(**SHORT, **kwargs)
    with pytest.raises(ConfigError, match="render_mode must be None or 'rgb_array'"):
        ArmTrackingEnv(CASE1, render_mode="human", **SHORT)
    default = gymnasium.make(ID, duration=0.3, window=0.1).unwrapped
    assert isinstance(default, ArmTrackingEnv) and default.scenario.name == "case1-circle"


def test_seeds_give_the_noise_and_episodes_differ() -> None:
    env = _env(**SHORT, noise_q=1e-4, seed=5)
    first, _ = env.reset()
    again, _ = env.reset(seed=5)
    np.testing.assert_array_equal(first, again)  # the scenario's seed first, then as asked
    other, _ = env.reset(seed=6)
    later, _ = env.reset()
    assert not np.array_equal(first, other) and not np.array_equal(first, later)


def test_render_draws_the_arm_where_it_is() -> None:
    env = _env(**SHORT, render_mode="rgb_array")
    env.reset()
    start = env.render()
    assert start is not None and start.shape == (320, 320, 3) and start.dtype == np.uint8
    for _ in range(300):
        env.step(np.array([0.02, 0.0, 0.0]))
    moved = env.render()
    assert moved is not None and (moved != start).any(axis=-1).mean() > 0.001
    assert _env(**SHORT).render() is None
