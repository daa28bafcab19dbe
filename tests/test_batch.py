"""Batched runs against the same scenarios run one by one."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, ClassVar

import mujoco
import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.arm.model import reset_to_initial
from vlctrl.control.base import Controller
from vlctrl.errors import ConfigError
from vlctrl.pipeline.runs import run_batch, run_scenario
from vlctrl.results.metrics import Metrics, compute_metrics
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.batch import CHUNK_STEPS, _Shard, batch_key, combined_model
from vlctrl.sim.loop import run_closed_loop
from vlctrl.sim.runner import Prepared, prepare

SHORT = {"duration": 0.25, "window": [0.05]}  # 2500 steps: two full chunks and a partial one
STIFF = {"kp": 300.0, "ki": 3e5}  # the virtual-link's tuned gains


def _scenarios(controller: str = "virtual-link") -> list[Scenario]:
    """Scenarios that differ in everything a batch lets differ."""
    spec: dict[str, Any] = {"name": controller}
    return [
        short_scenario(name="paper", sim=SHORT, controller=spec),
        short_scenario(name="stiff", sim=SHORT, controller={**spec, "gains": STIFF}),
        short_scenario(
            name="other-arm",
            sim={**SHORT, "window": [0.1, 0.2]},
            arm={"lengths": [0.05, 0.04, 0.03], "masses": [0.2, 0.1, 0.05], "joint_damping": 0.02},
            trajectory={"name": "eight"},
            controller={**spec, "gains": {"kp": 20.0, "ki": 400.0}},
        ),
        short_scenario(
            name="knot",
            sim=SHORT,
            arm={"initial_angles": [0.3, 0.9, 0.6], "joint_inertia": 0.002},
            trajectory={"name": "knot"},
            controller={**spec, "gains": {"kp": 50.0, "ki": 1000.0}},
        ),
    ]


def _assert_same(batched: Metrics, single: Metrics) -> None:
    a, b = batched.to_json(), single.to_json()
    a.pop("wall_time_s")
    b.pop("wall_time_s")
    for key in ("window_s", "samples_in_window", "diverged", "status", "reason"):
        assert a[key] == b[key], key
    for key in ("max_abs_error_mm", "rms_error_mm"):
        for axis in ("x", "y"):
            if b[key][axis] is None:
                assert a[key][axis] is None
            else:
                np.testing.assert_allclose(a[key][axis], b[key][axis], rtol=1e-12, atol=0)
    for key in ("peak_torque_nm", "rms_torque_nm"):
        np.testing.assert_allclose(a[key], b[key], rtol=1e-12, atol=0)


def test_combined_model_steps_each_arm_exactly_as_its_own_model() -> None:
    arms = [
        short_scenario(arm={"plane": "vertical"}),
        short_scenario(
            arm={"plane": "vertical", "lengths": [0.06, 0.05, 0.02], "masses": [0.3, 0.2, 0.1]}
        ),
        short_scenario(
            arm={"plane": "vertical", "joint_damping": 0.05, "initial_angles": [0.1, -0.4, 1.0]}
        ),
    ]
    alone = [prepare(s) for s in arms]
    model = combined_model([p.mjcf for p in alone])
    data = mujoco.MjData(model)
    datas = [mujoco.MjData(p.model) for p in alone]
    for p, d in zip(alone, datas, strict=True):
        reset_to_initial(p.model, d)
    data.qpos[:] = np.concatenate([d.qpos for d in datas])
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(0)
    for _ in range(300):
        torques = rng.normal(scale=0.05, size=(3, 3))
        data.ctrl[:] = torques.ravel()
        mujoco.mj_step(model, data)
        for b, (p, d) in enumerate(zip(alone, datas, strict=True)):
            d.ctrl[:] = torques[b]
            mujoco.mj_step(p.model, d)
    assert model.ngeom == 0
    for b, d in enumerate(datas):
        assert np.array_equal(data.qpos[3 * b : 3 * b + 3], d.qpos)
        assert np.array_equal(data.qvel[3 * b : 3 * b + 3], d.qvel)


@pytest.mark.parametrize("controller", ["virtual-link", "jacobian-transpose"])
def test_batched_metrics_equal_one_by_one_runs(controller: str) -> None:
    scenarios = _scenarios(controller)
    assert scenarios[0].sim.steps > 2 * CHUNK_STEPS
    runs = run_batch([prepare(s) for s in scenarios])
    assert [r.mode for r in runs] == ["batched"] * len(scenarios)
    for scenario, run in zip(scenarios, runs, strict=True):
        assert run.prepared.scenario is scenario
        _assert_same(run.metrics, run_scenario(scenario).metrics)


class _WithoutCompiledLaw(Controller):
    """A controller's numpy law alone: what a controller without a compiled twin offers."""

    name: ClassVar[str] = "numpy-only"

    def __init__(self, inner: Controller) -> None:
        self.inner = inner

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        self.inner.reset(q, qd)

    def torques(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return self.inner.torques(t, q, qd)


def _single_metrics(p: Prepared) -> Metrics:
    recording = run_closed_loop(p.model, p.controller, p.scenario.sim.steps, reference=p.reference)
    return compute_metrics(
        recording, p.scenario.arm.lengths, p.reference, p.scenario.sim.resolved_window()
    )


def test_arms_without_a_compiled_law_share_a_unit_with_arms_that_have_one() -> None:
    spec: dict[str, Any] = {"name": "jacobian-transpose", "gains": STIFF}
    posture = {**spec, "options": {"posture_stiffness": 1.0, "posture_damping": 0.06}}
    short = {"duration": 0.12, "window": [0.02]}
    scenarios = [
        short_scenario(name="plain", sim=short, controller=spec),
        short_scenario(name="posture", sim=short, controller=posture),
        short_scenario(name="knot", sim=short, trajectory={"name": "knot"}, controller=spec),
    ]

    def prepared() -> list[Prepared]:
        out = [prepare(s) for s in scenarios]
        out[1] = dataclasses.replace(out[1], controller=_WithoutCompiledLaw(out[1].controller))
        return out

    assert [p.controller.compiled() is None for p in prepared()] == [False, True, False]
    runs = run_batch(prepared())
    assert [r.prepared.scenario.name for r in runs] == ["plain", "posture", "knot"]
    assert [r.loop for r in runs] == ["compiled", "python", "compiled"]
    for single, run in zip(prepared(), runs, strict=True):
        assert run.mode == "batched"
        _assert_same(run.metrics, _single_metrics(single))


def test_shards_on_threads_give_the_same_numbers_as_one_shard() -> None:
    scenarios = _scenarios()
    one = run_batch([prepare(s) for s in scenarios], threads=1)
    two = run_batch([prepare(s) for s in scenarios], threads=2)
    for a, b in zip(one, two, strict=True):
        assert dataclasses.replace(a.metrics, wall_time_s=0) == dataclasses.replace(
            b.metrics, wall_time_s=0
        )


def test_diverging_arms_are_reported_as_alone_and_spare_the_others() -> None:
    scenarios = _scenarios()
    # torques beyond MuJoCo's limit from the first step; an unstable loop MuJoCo stops on qacc
    huge = short_scenario(name="huge", sim=SHORT, controller={"gains": {"kp": 1e9, "ki": 1e12}})
    unstable = short_scenario(
        name="unstable", sim=SHORT, controller={"gains": {"kp": 1e4, "ki": 0}}
    )
    scenarios[1:1] = [huge]
    scenarios.append(unstable)
    runs = run_batch([prepare(s) for s in scenarios], threads=2)
    wild = {1, len(scenarios) - 1}
    for i, (scenario, run) in enumerate(zip(scenarios, runs, strict=True)):
        single = run_scenario(scenario).metrics
        _assert_same(run.metrics, single)
        assert run.mode == ("single" if i in wild else "batched")
        assert single.diverged == (i in wild)
    assert "CTRL" in runs[1].metrics.reason
    assert "QACC" in runs[-1].metrics.reason


def _numpy_metrics(scenario: Scenario) -> Metrics:
    prepared = prepare(scenario)
    recording = run_closed_loop(
        prepared.model,
        prepared.controller,
        scenario.sim.steps,
        reference=prepared.reference,
        compiled=False,
    )
    return compute_metrics(
        recording, scenario.arm.lengths, prepared.reference, scenario.sim.resolved_window()
    )


@pytest.mark.parametrize(
    ("controller", "gains"),
    [("virtual-link", STIFF), ("resolved-rate", {"kp": 20.0, "ki": 0.05})],
)
def test_numpy_controllers_batched_equal_their_single_runs(
    controller: str, gains: dict[str, float]
) -> None:
    short = {"duration": 0.12, "window": [0.02]}
    spec: dict[str, Any] = {"name": controller, "gains": gains}
    scenarios = [
        short_scenario(name="a", sim=short, controller=spec),
        short_scenario(name="b", sim=short, trajectory={"name": "knot"}, controller=spec),
        short_scenario(
            name="c",
            sim=short,
            arm={"lengths": [0.05, 0.04, 0.03]},
            trajectory={"name": "eight"},
            controller=spec,
        ),
    ]
    runs = run_batch([prepare(s) for s in scenarios], compiled=False)
    for scenario, run in zip(scenarios, runs, strict=True):
        assert run.mode == "batched"
        _assert_same(run.metrics, _numpy_metrics(scenario))


class _JointDamper(Controller):
    """tau = -c qd: a controller with no compiled law, stackable over a batch axis."""

    name: ClassVar[str] = "joint-damper"
    stacked_calls = 0

    def __init__(self, damping: np.ndarray) -> None:
        self.damping = damping

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        pass

    def torques(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        if np.ndim(q) == 2:
            _JointDamper.stacked_calls += 1
        return -self.damping * qd + 1e-3 * np.sin(20.0 * t)

    @classmethod
    def stack(cls, controllers: Sequence[Controller]) -> Controller:
        return cls(np.stack([c.damping for c in controllers if isinstance(c, _JointDamper)]))


def test_any_controller_runs_batched_and_a_stackable_one_is_asked_once_a_step() -> None:
    base = [prepare(s) for s in _scenarios()[:3]]
    damping = [np.full(3, 0.01 * (b + 1)) for b in range(len(base))]

    def with_damper(p: Prepared, c: np.ndarray) -> Prepared:
        return dataclasses.replace(p, controller=_JointDamper(c))

    singles = []
    for p, c in zip(base, damping, strict=True):
        alone = with_damper(p, c)
        steps = p.scenario.sim.steps
        recording = run_closed_loop(alone.model, alone.controller, steps, reference=p.reference)
        singles.append(
            compute_metrics(
                recording, p.scenario.arm.lengths, p.reference, p.scenario.sim.resolved_window()
            )
        )
    _JointDamper.stacked_calls = 0
    runs = run_batch([with_damper(p, c) for p, c in zip(base, damping, strict=True)])
    assert _JointDamper.stacked_calls == base[0].scenario.sim.steps
    for run, single in zip(runs, singles, strict=True):
        _assert_same(run.metrics, single)


def test_scenarios_that_cannot_share_a_model_are_refused() -> None:
    a = short_scenario()
    b = short_scenario(sim={"integrator": "euler"})
    assert batch_key(a) != batch_key(b)
    assert batch_key(a) == batch_key(short_scenario(controller={"gains": "tuned"}))
    with pytest.raises(ConfigError, match="batch_key"):
        run_batch([prepare(a), prepare(b)])
    assert run_batch([]) == []


def test_arms_on_one_path_share_its_evaluation_and_others_do_not() -> None:
    """The paper and stiff arms track one circle: one evaluation; the eight and knot their own."""
    prepared = [prepare(s) for s in _scenarios()]
    for p in prepared:
        p.controller.reset(np.zeros(3), np.zeros(3))
    laws = [p.controller.compiled() for p in prepared]
    shard = _Shard(prepared, [law for law in laws if law is not None])
    assert len(shard.arms.laws or []) == len(prepared)
    groups = sorted(group.tolist() for _, group in shard.reference_groups)
    assert groups == [[0, 1], [2], [3]]


@pytest.mark.parametrize("arms", [1, 2])
def test_a_shards_warm_up_compiles_what_its_run_calls(arms: int) -> None:
    """Batch timings exclude numba's compilation: `warm_up` passes the arrays `run` passes
    (steps-first records, the tip record), so the run needs no new compiled signature."""
    from vlctrl.sim.compiled import step_rows

    prepared = [
        prepare(short_scenario(sim={"duration": 0.002, "window": [0.0]})) for _ in range(arms)
    ]
    laws = [p.controller.compiled() for p in prepared]
    shard = _Shard(prepared, [law for law in laws if law is not None])
    assert shard.tip_rec is not None
    shard.warm_up()
    compiled = set(step_rows.signatures)
    shard.run()
    assert set(step_rows.signatures) == compiled
