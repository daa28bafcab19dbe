"""The stages of one control step (`vlctrl.sim.step`), each against numpy by hand.

The compiled loop and the continuous PI's callback are these stages in order;
tests/test_compiled.py and tests/test_conditions.py hold whole runs to the
Python loop and to independent builds. Here each stage alone: what the
controller sees (delay ring and noise), what of a torque is applied (clip,
stop), and a push. And the shape rule that keeps records from growing back
into long argument lists: no function in vlctrl/ takes more than 12 parameters.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import numba
import numpy as np
import pytest

from vlctrl.arm.model import MJ_MAXVAL
from vlctrl.control.pointers import borrowed
from vlctrl.sim.arrays import ArmArrays, ConditionArrays
from vlctrl.sim.step import actuate, disturb, sense


def _sense(arm: ArmArrays, c: ConditionArrays, b: int, step: int, row: int) -> np.ndarray:
    return sense(
        arm.qpos, arm.qvel, c.seen, c.history, c.delays, c.noise_q, c.noise_qd, b, step, row
    )


def _actuate(
    arm: ArmArrays, c: ConditionArrays, b: int, tau: np.ndarray, j: int, isolate: bool
) -> bool:
    fields = (arm.ctrl, arm.qpos, arm.qvel, arm.initial, arm.active, arm.stop_row, arm.redo)
    return bool(actuate(tau, c.limits[b], *fields, b, j, isolate))


PACKAGE = Path(__file__).resolve().parents[1] / "vlctrl"
MAX_PARAMETERS = 12


def _parameters(node: ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda) -> int:
    a = node.args
    extra = (a.vararg is not None) + (a.kwarg is not None)
    return len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + extra


def long_signatures(package: Path) -> list[str]:
    """Every function under ``package`` with more than `MAX_PARAMETERS` parameters."""
    found = []
    for path in sorted(package.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                if _parameters(node) > MAX_PARAMETERS:
                    name = getattr(node, "name", "<lambda>")
                    found.append(f"{path.relative_to(package)}:{node.lineno} {name}")
    return found


def test_no_function_takes_more_than_twelve_parameters() -> None:
    assert long_signatures(PACKAGE) == []


def test_the_signature_check_counts_every_kind_of_parameter(tmp_path: Path) -> None:
    (tmp_path / "m.py").write_text(
        "def ok(a, b, c, d, e, f, g, h, i, j, k, l): pass\n"
        "def long(a, /, b, *c, d, e, f, g, h, i, j, k, l, **m): pass\n"
        "class C:\n    def method(self, a, b, c, d, e, f, g, h, i, j, k, l): pass\n"
    )
    assert long_signatures(tmp_path) == ["m.py:2 long", "m.py:4 method"]


ARMS, LINKS = 3, 2


def _arm() -> ArmArrays:
    rng = np.random.default_rng(2)
    qpos, qvel = rng.normal(size=(ARMS, LINKS)), rng.normal(size=(ARMS, LINKS))
    return ArmArrays(
        qpos=qpos,
        qvel=qvel,
        ctrl=np.zeros((ARMS, LINKS + 2)),
        act=np.zeros((ARMS, 0)),
        initial=rng.normal(size=(ARMS, LINKS)),
        active=np.ones(ARMS, dtype=np.bool_),
        stop_row=np.zeros(ARMS, dtype=np.int64),
        redo=np.zeros(ARMS, dtype=np.bool_),
        warnings=np.zeros(8, dtype=np.int32),
        lengths=np.ones((ARMS, LINKS)),
    )


def _conditions(window: int, noise_rows: int, **kw: np.ndarray) -> ConditionArrays:
    rng = np.random.default_rng(3)
    fields = {
        "delays": np.array([0, 1, 2], dtype=np.int64),
        "history": np.zeros((ARMS, window, 2 * LINKS)),
        "noise_q": rng.normal(size=(ARMS, noise_rows, LINKS)),
        "noise_qd": rng.normal(size=(ARMS, noise_rows, LINKS)),
        "seen": np.zeros((ARMS, 2 * LINKS)),
        "limits": np.full((ARMS, LINKS), np.inf),
        "pushes": np.zeros((ARMS, 4)),
        "tip_body": np.full(ARMS, -1, dtype=np.int64),
        "xfrc": np.zeros((5, 6)),
    }
    fields.update(kw)
    return ConditionArrays(**fields)


def test_sense_gives_the_true_state_without_delay_or_noise() -> None:
    arm, conditions = _arm(), _conditions(1, 0)
    for b in range(ARMS):
        seen = _sense(arm, conditions, b, 7, 0)
        np.testing.assert_array_equal(seen, np.concatenate([arm.qpos[b], arm.qvel[b]]))
        np.testing.assert_array_equal(conditions.seen[b], seen)


def test_sense_adds_the_rows_noise() -> None:
    arm, conditions = _arm(), _conditions(1, 4)
    for row in (0, 3):
        for b in range(ARMS):
            seen = _sense(arm, conditions, b, 0, row).copy()
            truth = np.concatenate([arm.qpos[b], arm.qvel[b]])
            noise = np.concatenate([conditions.noise_q[b, row], conditions.noise_qd[b, row]])
            np.testing.assert_array_equal(seen, truth + noise)


def test_sense_gives_the_state_delay_steps_back() -> None:
    arm, conditions = _arm(), _conditions(3, 0)
    states = []
    for step in range(6):
        arm.qpos[:] = step + np.arange(LINKS)
        arm.qvel[:] = -step
        states.append(np.concatenate([arm.qpos[0], arm.qvel[0]]))
        for b in range(ARMS):
            seen = _sense(arm, conditions, b, step, 0)
            late = max(step - int(conditions.delays[b]), 0)
            if step >= conditions.delays[b]:
                np.testing.assert_array_equal(seen, states[late], err_msg=f"arm {b} step {step}")


def test_actuate_clips_to_the_limits_and_applies() -> None:
    arm = _arm()
    conditions = _conditions(1, 0, limits=np.full((ARMS, LINKS), 0.5))
    tau = np.array([2.0, -0.25])
    assert _actuate(arm, conditions, 1, tau, 4, False)
    np.testing.assert_array_equal(tau, [0.5, -0.25])
    np.testing.assert_array_equal(arm.ctrl[1, :LINKS], [0.5, -0.25])
    assert arm.active.all()


@pytest.mark.parametrize(
    ("torque", "isolate", "stops", "redo"),
    [
        ([np.nan, 0.0], False, True, False),
        ([np.inf, 0.0], True, True, False),
        ([2 * MJ_MAXVAL, 0.0], True, True, True),
        ([2 * MJ_MAXVAL, 0.0], False, False, False),  # one arm: MuJoCo's warning stops it
    ],
)
def test_actuate_stops_an_arm_whose_torque_is_not_finite_or_too_large(
    torque: list[float], isolate: bool, stops: bool, redo: bool
) -> None:
    arm, conditions = _arm(), _conditions(1, 0)
    arm.ctrl[:] = 9.0
    runs = _actuate(arm, conditions, 2, np.array(torque), 5, isolate)
    assert runs is not stops
    assert list(arm.active) == [True, True, not stops]
    if stops:
        assert (arm.stop_row[2], arm.redo[2]) == (5, redo)
        np.testing.assert_array_equal(arm.qpos[2], arm.initial[2])
        np.testing.assert_array_equal(arm.qvel[2], 0.0)
        np.testing.assert_array_equal(arm.ctrl[2, :LINKS], 0.0)
    np.testing.assert_array_equal(arm.ctrl[:2], 9.0)  # the other arms are untouched


def test_disturb_pushes_the_tip_body_while_the_push_lasts() -> None:
    pushes = np.zeros((ARMS, 4))
    pushes[1] = [3.0, -2.0, 0.1, 0.3]
    tip_body = np.array([-1, 4, -1], dtype=np.int64)
    conditions = _conditions(1, 0, pushes=pushes, tip_body=tip_body)
    for t, on in ((0.05, False), (0.1, True), (0.2999, True), (0.3, False)):
        for b in range(ARMS):
            disturb(conditions.xfrc, conditions.pushes, conditions.tip_body, b, t)
        expected = [3.0, -2.0] if on else [0.0, 0.0]
        np.testing.assert_array_equal(conditions.xfrc[4, :2], expected, err_msg=f"t = {t}")
        assert not conditions.xfrc[:4].any() and not conditions.xfrc[4, 2:].any()


# `borrowed`: the views the compiled loop works on, which take and drop no reference per arm
# and row (numba counts a reference for each array an inlined stage is given).


@numba.njit
def _sense_loop(qpos, qvel, seen, history, delays, noise_q, noise_qd):  # pragma: no cover
    total = 0.0
    for j in range(noise_q.shape[1]):
        for b in range(qpos.shape[0]):
            total += sense(qpos, qvel, seen, history, delays, noise_q, noise_qd, b, j, j)[0]
    return total


@numba.njit
def _borrowed_sense_loop(qpos, qvel, seen, history, delays, noise_q, noise_qd):  # pragma: no cover
    qpos, qvel, seen, history = borrowed(qpos), borrowed(qvel), borrowed(seen), borrowed(history)
    delays, noise_q, noise_qd = borrowed(delays), borrowed(noise_q), borrowed(noise_qd)
    total = 0.0
    for j in range(noise_q.shape[1]):
        for b in range(qpos.shape[0]):
            total += sense(qpos, qvel, seen, history, delays, noise_q, noise_qd, b, j, j)[0]
    return total


@numba.njit
def _borrowed_sum_and_write(a):  # pragma: no cover - compiled
    view = borrowed(a)
    view[1, 2, 0] = -5.0
    return view.shape, view.strides, view.sum()


def test_borrowed_is_the_same_array_with_any_strides() -> None:
    base = np.arange(4 * 6 * 5, dtype=float).reshape(4, 6, 5)
    strided = base[::-1, ::2, 1:4]  # no axis contiguous in memory order
    expected = strided.copy()
    expected[1, 2, 0] = -5.0
    shape, strides, total = _borrowed_sum_and_write(strided)
    assert (shape, strides) == (strided.shape, strided.strides)
    np.testing.assert_array_equal(strided, expected)  # the write went to the array's memory
    assert total == expected.sum()


def _references_taken(function: Any) -> int:
    return sum(ir.count("call void @NRT_incref") for ir in function.inspect_llvm().values())


def test_a_loop_of_stages_on_borrowed_views_takes_no_reference() -> None:
    arm, c = _arm(), _conditions(3, 4)
    fields = (arm.qpos, arm.qvel, c.seen, c.history, c.delays, c.noise_q, c.noise_qd)
    copies = [a.copy() for a in fields]  # the ring is written as it is read: each loop its own
    assert _borrowed_sense_loop(*fields) == _sense_loop(*copies)
    np.testing.assert_array_equal(c.history, copies[3])
    assert _references_taken(_sense_loop) > 0  # what the loop pays on the arrays themselves
    assert _references_taken(_borrowed_sense_loop) == 0
