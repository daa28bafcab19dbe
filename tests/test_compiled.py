"""The compiled law and loop against the readable numpy ones.

Every comparison first asserts that the compiled path ran (a recording's
``loop``), so that a switched-off compiled loop (VLCTRL_NO_COMPILED=1, or a
controller that stops offering its law) fails here instead of comparing the
Python loop with itself.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
import pytest
from helpers import short_scenario
from hypothesis import given, settings
from hypothesis import strategies as st

from vlctrl.arm.kinematics import tip_jacobian, tip_velocity
from vlctrl.control.null_space import Posture, null_space_posture_torque
from vlctrl.control.pi import DiscretePI
from vlctrl.control.tip_pi import JacobianTransposeMap, TipPIController, TorqueMap
from vlctrl.controller import VirtualLinkMap, virtual_link_torques
from vlctrl.pipeline.runs import run_batch
from vlctrl.references.trajectories import make_trajectory
from vlctrl.sim.batch import _Shard
from vlctrl.sim.loop import compiled_loop_enabled, run_closed_loop
from vlctrl.sim.runner import prepare
from vlctrl.sim.step import cell, row


def test_the_compiled_loop_is_available_here() -> None:
    # Every comparison below needs it; VLCTRL_NO_COMPILED=1 (or no libmujoco) fails them all.
    assert compiled_loop_enabled()


def _maps(lengths: np.ndarray) -> list[TorqueMap]:
    maps: list[TorqueMap] = [VirtualLinkMap(lengths, k) for k in range(1, lengths.shape[0])]
    return [*maps, JacobianTransposeMap(lengths)]


@pytest.mark.parametrize("seed", range(25))
def test_kernel_torques_equal_the_numpy_law(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 21))
    lengths = rng.uniform(0.005, 0.08, n)
    q, qd = rng.uniform(-np.pi, np.pi, n), rng.normal(size=n)
    integral = rng.normal(size=2) * 1e-3
    reference = make_trajectory("circle", {}, np.zeros(2))
    t = float(rng.uniform(0, 1))
    v_ref = reference.velocity(t)
    pi = DiscretePI.from_gains(float(rng.uniform(0.1, 500)), float(rng.uniform(0, 1e5)), 1e-4)
    error = v_ref - tip_velocity(lengths, q, qd)
    force = pi.output(error, integral)
    posture = Posture(float(rng.uniform(0, 2)), float(rng.uniform(0, 0.1)), rng.normal(size=n))
    for torque_map in _maps(lengths):
        for with_posture in (False, True):
            controller = TipPIController(
                "test", torque_map, reference, pi, posture if with_posture else None
            )
            controller.reset(q, qd)
            controller._integral = integral.copy()
            expected = controller.torques(t, q, qd)
            controller._integral = integral.copy()
            law = controller.compiled()  # continues from the controller's integral
            assert law is not None
            first = law.step(v_ref, q, qd)
            tau, named = first.tau, law.split_diagnostics(first.diagnostics)
            scale = np.max(np.abs(expected)) + 1e-300
            np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-12 * scale)
            np.testing.assert_allclose(named["force"], force, rtol=1e-12)
            np.testing.assert_allclose(named["integral"], integral, rtol=1e-15)
            # the next step starts from the integral advanced by dt * error
            second = law.split_diagnostics(law.step(v_ref, q, qd).diagnostics)
            np.testing.assert_allclose(second["integral"], integral + pi.dt * error, rtol=1e-12)
            # the numpy law's parts, written independently of the controller class
            by_hand = (
                virtual_link_torques(lengths, q, force, torque_map.split)
                if isinstance(torque_map, VirtualLinkMap)
                else tip_jacobian(lengths, q).T @ force
            )
            if with_posture:
                by_hand = by_hand + null_space_posture_torque(
                    tip_jacobian(lengths, q), q, qd, posture
                )
            np.testing.assert_allclose(tau, by_hand, rtol=1e-9, atol=1e-12 * scale)


CASES: list[dict[str, Any]] = [
    {},
    {
        "arm": {"links": 5, "lengths": [0.05, 0.04, 0.03, 0.03, 0.02], "plane": "vertical"},
        "controller": {"reduction": "virtual-virtual", "gains": "tuned"},
    },
    {"controller": {"name": "jacobian-transpose", "gains": "tuned"}},
    {"controller": {"name": "virtual-link-posture", "gains": "tuned"}},
]


@pytest.mark.parametrize("overrides", CASES, ids=["paper", "five-vv", "jt", "posture"])
def test_compiled_loop_runs_the_same_numbers_as_the_python_loop(overrides: dict) -> None:
    scenario = short_scenario(**overrides)
    prepared = prepare(scenario)
    steps = 2000
    fast = run_closed_loop(prepared.model, prepared.controller, steps, reference=prepared.reference)
    slow = run_closed_loop(
        prepared.model, prepared.controller, steps, reference=prepared.reference, compiled=False
    )
    assert (fast.loop, slow.loop) == ("compiled", "python")
    assert fast.steps == slow.steps == steps
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.tau, slow.tau, rtol=1e-9, atol=1e-15)


def test_batches_of_tip_pi_controllers_run_compiled() -> None:
    prepared = [prepare(short_scenario(**CASES[3])) for _ in range(2)]
    assert {run.loop for run in run_batch(prepared)} == {"compiled"}
    assert {run.loop for run in run_batch(prepared, compiled=False)} == {"python"}


@numba.njit
def _cells_of(a, b, j, out):  # pragma: no cover - compiled
    view = cell(a, b, j)
    for i in range(view.shape[0]):
        out[i] = view[i]
    view[0] = -1.0  # a view: writes reach the array


@numba.njit
def _rows_of(a, b, out):  # pragma: no cover - compiled
    part = row(a, b)
    for i in range(part.shape[0]):
        out[i] = part[i]


@settings(max_examples=40, deadline=None)
@given(
    arms=st.integers(1, 5),
    rows=st.integers(1, 6),
    width=st.integers(1, 7),
    steps_first=st.booleans(),
    data=st.data(),
)
def test_the_loops_row_views_are_numpys_rows(
    arms: int, rows: int, width: int, steps_first: bool, data: st.DataObject
) -> None:
    """`row` and `cell` (views without a reference count) index as numpy does,
    in both layouts the loop is given: arms first (a single run) and steps first (a batch)."""
    memory = np.arange(float(arms * rows * width))
    a = (
        memory.reshape(rows, arms, width).transpose(1, 0, 2)
        if steps_first
        else memory.reshape(arms, rows, width)
    )
    b = data.draw(st.integers(0, arms - 1))
    j = data.draw(st.integers(0, rows - 1))
    out = np.zeros(width)
    expected = a[b, j].copy()
    _cells_of(a, b, j, out)
    np.testing.assert_array_equal(out, expected)
    assert a[b, j, 0] == -1.0
    flat = np.ascontiguousarray(a[:, j])  # (arms, width), C
    out = np.zeros(width)
    _rows_of(flat, b, out)
    np.testing.assert_array_equal(out, flat[b])


def test_the_compiled_loop_refuses_records_whose_rows_are_not_contiguous() -> None:
    prepared = [prepare(short_scenario(sim={"duration": 0.01, "window": [0.0]}))]
    law = prepared[0].controller.compiled()
    assert law is not None
    shard = _Shard(prepared, [law])
    assert shard.arms.loop == "compiled"
    strided = np.zeros((1, shard.tau_rec.shape[1], 6))[:, :, ::2]  # every other float
    with pytest.raises(ValueError, match="last axis contiguous"):
        shard.arms.run_rows(
            first=0,
            last=1,
            t=shard.times,
            q=shard.q_rec,
            qd=shard.qd_rec,
            tau=strided,
            v_ref=shard.v_ref,
            diag=shard.diag,
        )
