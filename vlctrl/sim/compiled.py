"""The compiled loop: control laws and ``mj_step`` in one numba loop, no Python per step.

A MuJoCo step of the paper's arm costs a few microseconds; a Python-level
control law around it costs many times that. A controller that offers a
`vlctrl.control.law.Law` is instead run by `step_rows`, the stages of
`vlctrl.sim.step` with the law called through its kernel's address, which
calls libmujoco's ``mj_step`` by symbol on the MjModel/MjData that the Python
bindings own, so the loop does not return to Python until a chunk of rows is
done, and runs without the GIL. The loop is the same compiled code for every
law, so numba compiles and caches it once. The same function steps one arm (a single
run) or many arms side by side in one combined model (a batch,
`vlctrl.sim.batch`); `vlctrl.sim.loop` drives it, and holds its numbers to the
Python loop's (tests/test_compiled.py).

The continuous PI (`vlctrl.control.pi.ContinuousPI`) must be evaluated at
every evaluation of the dynamics, i.e. at each RK4 stage, which MuJoCo allows
only through its control callback ``mjcb_control`` (called inside
``mj_forward`` after the state-dependent quantities and before actuation;
``mj_step1``/``mj_step2`` do not serve RK4). `control_callback` is that
callback, compiled: a numba ``cfunc`` that MuJoCo calls directly, without the
GIL. It finds the run a MjData belongs to through the MjData's ``userdata``
(`CALLBACK_MARK` and the address of a `CallbackContext`'s array), which it
reads, like the time, through MuJoCo's public ``mj_getState``; a MjData
without that mark (anyone else's) is left alone. At each call it sets every
active arm's motor torques from the law at the stage's time and state, and
the controls of the law's integrator actuators to their rates (the PI's
tip-velocity error), which MuJoCo integrates into their activations with the arm.

The loop is cached on disk by numba (``cache=True``), so only the first run on
a machine pays its compilation. libmujoco is loaded into LLVM's symbol table
when this module is imported, before numba links (or loads from its cache)
the loop that calls it.
"""

from __future__ import annotations

import contextlib
import glob
import os
import threading
from collections.abc import Iterator
from functools import lru_cache
from typing import Any, cast

import llvmlite.binding
import mujoco
import numba
import numpy as np
from numba import types
from numpy.typing import NDArray

from vlctrl.control.pointers import (
    bool_pointer,
    borrowed,
    float_pointer,
    int_pointer,
    stack_floats,
)
from vlctrl.jit import drop_stale_cache
from vlctrl.sim.arrays import ArmArrays, ConditionArrays, LawArrays
from vlctrl.sim.step import (
    actuate,
    cell,
    clip,
    disturb,
    row,
    run_law,
    sense,
    tip_position,
)

__all__ = [
    "CALLBACK_MARK",
    "CallbackContext",
    "compiled_callback_installed",
    "compiled_loop_available",
    "control_callback",
    "step_rows",
]


def _find_libmujoco() -> str | None:
    folder = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        found = sorted(glob.glob(os.path.join(folder, pattern)))
        if found:
            return found[0]
    return None


@lru_cache(maxsize=1)
def _load_libmujoco() -> bool:
    path = _find_libmujoco()
    if path is None:
        return False
    llvmlite.binding.load_library_permanently(path)
    return True


def compiled_loop_available() -> bool:
    """Whether the compiled loop can run (libmujoco found, not disabled by VLCTRL_NO_COMPILED=1)."""
    return os.environ.get("VLCTRL_NO_COMPILED", "") in ("", "0") and _load_libmujoco()


_load_libmujoco()  # before numba links (or loads from its cache) the loop below

# MuJoCo's C API, resolved by name in libmujoco; pointers passed as intp.
# (typed Any: they are called inside compiled code, where numba, not mypy, checks them)
_mj_step: Any = types.ExternalFunction("mj_step", types.void(types.intp, types.intp))
_mj_stateSize: Any = types.ExternalFunction("mj_stateSize", types.intc(types.intp, types.intc))
_mj_getState: Any = types.ExternalFunction(
    "mj_getState", types.void(types.intp, types.intp, types.intp, types.intc)
)
_STATE_TIME = int(mujoco.mjtState.mjSTATE_TIME)
_STATE_USERDATA = int(mujoco.mjtState.mjSTATE_USERDATA)


_float_pointer = float_pointer
_bool_pointer = bool_pointer
_int_pointer = int_pointer
_stack_floats = stack_floats

CALLBACK_MARK = 7.0e13 + 1753.0  # userdata[0] of a MjData whose run `control_callback` serves
_USERDATA_ON_STACK = 16  # `control_callback` reads a userdata up to this long without allocating

# A CallbackContext's array: sizes, the row being stepped, and the addresses of the arrays.
(
    _ARMS,
    _LINKS,
    _NU,
    _STAGES,
    _HALF_STEP,
    _ROW,
    _ROW_TIME,
    _FIRST,
    _PARAMS,
    _NPARAMS,
    _STATE,
    _NSTATE,
    _KERNELS,
    _QPOS,
    _QVEL,
    _ACT,
    _NACT,
    _CTRL,
    _VREF,
    _VROWS,
    _TIP_DIM,
    _ACTIVE,
    _TAU,
    _SEEN,
    _LIMITS,
    _NOISE_Q,
    _NOISE_QD,
    _NOISE_ROWS,
    _NOISE_FIRST,
) = range(29)
_CONTEXT_SIZE = 29


@numba.njit(cache=True, nogil=True)
def step_rows(model, data, arm, conditions, records, laws, span, context):  # pragma: no cover
    """Rows ``span.first``..``span.last``-1 for every active arm: the stages, then mj_steps.

    The records are `vlctrl.sim.step`'s (shapes in their docstrings); per row j
    and active arm b: the state recorded, `sense`, `run_law` (its diagnostics
    written only in the rows j that are a multiple of ``records.diag_every``,
    the rows a recorder reads; its tip recorded in ``records.tip`` if that has
    rows: the law's own when it saw the true state and its lengths are the
    arm's, else `tip_position` of the true state), `actuate` and `disturb`;
    then ``span.substeps`` mj_steps of the whole model.

    Without ``span.isolate`` (one arm) a torque MuJoCo would warn about is
    applied and MuJoCo's warning stops the run. For the continuous PI,
    ``arm.act`` holds the integral states MuJoCo integrates, which each law
    takes before its row (the law then gives the row's torque at t_j, as
    `control_callback` does at the step's first stage), and ``context`` is the
    `CallbackContext` array, told the row and its time; otherwise both are empty.

    Returns:
        ``(rows done, warned)``: stops after the row in which MuJoCo warned,
        or before a row no arm is active in.
    """
    # Every field read once here, as a view without a reference count (`borrowed`): a record's
    # field read takes and drops a reference to its array, and so does every array an inlined
    # stage is given, an atomic operation each, which in the rows' loop cost as much as the law.
    qpos, qvel, ctrl = borrowed(arm.qpos), borrowed(arm.qvel), borrowed(arm.ctrl)
    act, initial, active = borrowed(arm.act), borrowed(arm.initial), borrowed(arm.active)
    stop_row, redo, warnings = borrowed(arm.stop_row), borrowed(arm.redo), borrowed(arm.warnings)
    lengths = borrowed(arm.lengths)
    delays, history = borrowed(conditions.delays), borrowed(conditions.history)
    seen_rows, limits = borrowed(conditions.seen), borrowed(conditions.limits)
    noise_q, noise_qd = borrowed(conditions.noise_q), borrowed(conditions.noise_qd)
    pushes, tip_body = borrowed(conditions.pushes), borrowed(conditions.tip_body)
    xfrc = borrowed(conditions.xfrc)
    t, v_ref = borrowed(records.t), borrowed(records.v_ref)
    q_rec, qd_rec, tau_rec = borrowed(records.q), borrowed(records.qd), borrowed(records.tau)
    diag_rec, tip_rec = borrowed(records.diag), borrowed(records.tip)
    diag_every = records.diag_every
    params, state = borrowed(laws.params), borrowed(laws.state)
    kernels, own_tip = borrowed(laws.kernels), borrowed(laws.own_tip)
    first, last, row0, substeps, isolate = span
    warned_before = 0
    for w in range(warnings.shape[0]):
        warned_before += warnings[w]
    arms, links = qpos.shape
    continuous = act.shape[1] > 0
    tips = tip_rec.shape[1] > 0
    seen_is_true = history.shape[1] == 1 and noise_q.shape[1] == 0
    no_diag = numba.carray(_float_pointer(t.ctypes.data), (0,))  # a row recording none
    for j in range(first, last):
        running = 0
        for b in range(arms):
            if not active[b]:
                continue
            for i in range(links):
                q_rec[b, j, i] = qpos[b, i]
                qd_rec[b, j, i] = qvel[b, i]
            seen = sense(qpos, qvel, seen_rows, history, delays, noise_q, noise_qd, b, row0 + j,
                         j - first)  # fmt: skip
            recorded = diag_every > 0 and j % diag_every == 0
            tau = cell(tau_rec, b, j)
            z = _row_address(act, b) if continuous else 0
            tip = 0
            if tips:
                if seen_is_true and own_tip[b]:
                    tip = _cell_address(tip_rec, b, j)
                else:
                    tip_position(row(lengths, b), row(qpos, b), cell(tip_rec, b, j))
            diag = cell(diag_rec, b, j) if recorded else no_diag
            run_law(params, state, kernels[b], b, cell(v_ref, b, j), seen, tau, diag, (z, 0, tip))
            if actuate(tau, row(limits, b), ctrl, qpos, qvel, initial, active, stop_row, redo, b,
                       j, isolate):  # fmt: skip
                running += 1
                disturb(xfrc, pushes, tip_body, b, t[j])
        if running == 0:
            return j, False
        if continuous:
            context[_ROW] = j
            context[_ROW_TIME] = t[j]
        for _ in range(substeps):
            _mj_step(model, data)
        warned = 0
        for w in range(warnings.shape[0]):
            warned += warnings[w]
        if warned != warned_before:
            return j + 1, True
    return last, False


@numba.njit(cache=True, inline="always")
def _row_address(a, b):  # pragma: no cover - compiled
    return a.ctypes.data + b * a.strides[0]


@numba.njit(cache=True, inline="always")
def _cell_address(a, b, j):  # pragma: no cover - compiled
    return a.ctypes.data + b * a.strides[0] + j * a.strides[1]


# Before any of this module's compiled code is loaded (the cfunc below compiles on import).
drop_stale_cache(
    cast(Any, step_rows)._cache._cache_path,
    __file__,
    ("vlctrl.sim.compiled", "vlctrl.sim.step", "vlctrl.control.pointers", "vlctrl.arm.model"),
)


@numba.njit(cache=True)
def _floats(ctx, slot, shape):  # pragma: no cover - compiled
    return numba.carray(_float_pointer(np.intp(ctx[slot])), shape)


@numba.cfunc(types.void(types.intp, types.intp), cache=True)
def control_callback(model_ptr, data_ptr):  # pragma: no cover - compiled, called by MuJoCo
    """MuJoCo's ``mjcb_control``: the continuous law of every active arm at this stage.

    The stages of a row, at the stage's time and state: `sense` (no delay with
    the continuous PI; the row's sensor noise held over the step), `run_law`
    (taking the integral states MuJoCo integrates, writing their rates into the
    integrator actuators' controls) and the torque clipped as `actuate` clips
    it; an arm is stopped, if it must be, at its next row (`step_rows`).
    """
    size = _mj_stateSize(model_ptr, _STATE_USERDATA)
    if size < 2:
        return
    # mj_getState writes all of the userdata: any MjData stepped while the callback is
    # installed calls it, including one of the user's own with a longer userdata than ours.
    if size <= _USERDATA_ON_STACK:
        head = numba.carray(_stack_floats(_USERDATA_ON_STACK), (size,))
    else:
        head = np.empty(size)
    _mj_getState(model_ptr, data_ptr, head.ctypes.data, _STATE_USERDATA)
    if head[0] != CALLBACK_MARK:
        return
    ctx = numba.carray(_float_pointer(np.intp(head[1])), (_CONTEXT_SIZE,))
    clock = numba.carray(_stack_floats(1), (1,))
    _mj_getState(model_ptr, data_ptr, clock.ctypes.data, _STATE_TIME)
    arms, links, nu = int(ctx[_ARMS]), int(ctx[_LINKS]), int(ctx[_NU])
    stages = int(ctx[_STAGES])  # half physics steps per control step
    stage = int(np.round((clock[0] - ctx[_ROW_TIME]) / ctx[_HALF_STEP]))
    stage = min(max(stage, 0), stages)
    index = (int(ctx[_ROW]) - int(ctx[_FIRST])) * stages + stage
    active = numba.carray(_bool_pointer(np.intp(ctx[_ACTIVE])), (arms,))
    kernels = numba.carray(_int_pointer(np.intp(ctx[_KERNELS])), (arms,))
    params = _floats(ctx, _PARAMS, (arms, int(ctx[_NPARAMS])))
    state = _floats(ctx, _STATE, (arms, int(ctx[_NSTATE])))
    qpos = _floats(ctx, _QPOS, (arms, links))
    act = _floats(ctx, _ACT, (arms, int(ctx[_NACT])))
    ctrl = _floats(ctx, _CTRL, (arms, nu))
    v_ref = _floats(ctx, _VREF, (arms, int(ctx[_VROWS]), int(ctx[_TIP_DIM])))
    tau = _floats(ctx, _TAU, (arms, links))
    seen = _floats(ctx, _SEEN, (arms, 2 * links))
    limits = _floats(ctx, _LIMITS, (arms, links))
    noise_rows = int(ctx[_NOISE_ROWS])
    noise_q = _floats(ctx, _NOISE_Q, (arms, noise_rows, links))
    noise_qd = _floats(ctx, _NOISE_QD, (arms, noise_rows, links))
    qvel = _floats(ctx, _QVEL, (arms, links))
    ring = seen.reshape((arms, 1, 2 * links))  # no delay with the continuous PI: never read
    noise_row = int(ctx[_ROW]) - int(ctx[_NOISE_FIRST])
    no_diag = numba.carray(_float_pointer(np.intp(ctx[_TAU])), (0,))  # none at a stage
    for b in range(arms):
        if not active[b]:
            continue
        view = sense(qpos, qvel, seen, ring, kernels, noise_q, noise_qd, b, 0, noise_row)
        integrators = (_row_address(act, b), _row_address(ctrl, b) + 8 * links, 0)
        torque = row(tau, b)
        run_law(params, state, kernels[b], b, cell(v_ref, b, index), view, torque, no_diag,
                integrators)  # fmt: skip
        clip(torque, row(limits, b))  # as `actuate` clips it (MuJoCo's ctrlrange would too)
        for i in range(links):
            ctrl[b, i] = torque[i]


class CallbackContext:
    """What `control_callback` needs of a run: the arms' arrays, and the reference per stage.

    Arm b's law runs on the loop's own law arrays; its state and controls are
    views of the MjData; the reference tip velocity is a table of every half
    physics step of the rows being stepped, `set_reference`.

    Args:
        data: The MjData (its userdata is marked here).
        arm: The arms' arrays (`vlctrl.sim.step.ArmArrays`, ``act`` the integral states).
        conditions: Their conditions (the torque limits and the seen-state scratch).
        laws: Their laws (`vlctrl.sim.step.LawArrays`).
        tip_dim: Width of the reference tip velocity.
        substeps: MuJoCo steps per control step.
        physics_dt: MuJoCo's timestep [s].
    """

    def __init__(
        self,
        data: mujoco.MjData,
        *,
        arm: ArmArrays,
        conditions: ConditionArrays,
        laws: LawArrays,
        tip_dim: int,
        substeps: int,
        physics_dt: float,
    ) -> None:
        arms, links = arm.qpos.shape
        self.stages = 2 * substeps
        self.tip_dim = tip_dim
        self.tau = np.zeros((arms, links))
        self.v_ref = np.zeros((arms, 1, tip_dim))
        self.noise = (np.zeros((arms, 0, links)), np.zeros((arms, 0, links)))
        self.array = np.zeros(_CONTEXT_SIZE)
        self._keep = (arm, conditions, laws)
        a = self.array
        a[_ARMS], a[_LINKS], a[_NU] = arms, links, arm.ctrl.shape[1]
        a[_STAGES], a[_HALF_STEP] = self.stages, physics_dt / 2
        a[_NPARAMS], a[_NSTATE] = laws.params.shape[1], laws.state.shape[1]
        a[_NACT], a[_TIP_DIM] = arm.act.shape[1], tip_dim
        for slot, array in (
            (_PARAMS, laws.params),
            (_STATE, laws.state),
            (_KERNELS, laws.kernels),
            (_QPOS, arm.qpos),
            (_QVEL, arm.qvel),
            (_ACT, arm.act),
            (_CTRL, arm.ctrl),
            (_ACTIVE, arm.active),
            (_TAU, self.tau),
            (_SEEN, conditions.seen),
            (_LIMITS, conditions.limits),
        ):
            if not array.flags.c_contiguous:
                raise ValueError("the control callback needs C-contiguous arrays")
            a[slot] = float(array.ctypes.data)
        if laws.kernels.dtype != np.int64 or arm.active.dtype != np.bool_:
            raise ValueError("the control callback needs int64 kernels and a bool active")
        self.set_reference(0, np.zeros((arms, self.stages + 1, tip_dim)))
        self.set_noise(0, *self.noise)
        data.userdata[:2] = (CALLBACK_MARK, float(a.ctypes.data))

    def set_reference(self, first: int, v_ref: NDArray[np.float64]) -> None:
        """The reference tip velocity [m/s] at every half physics step from row ``first`` on.

        ``v_ref[b, i]`` is at t = t_first + i h/2, ``(B, rows * 2 * substeps + 1, T)``.
        """
        self.v_ref = np.ascontiguousarray(v_ref, dtype=float)
        self.array[_FIRST] = first
        self.array[_VREF] = float(self.v_ref.ctypes.data)
        self.array[_VROWS] = self.v_ref.shape[1]

    def set_noise(
        self, first: int, angles: NDArray[np.float64], rates: NDArray[np.float64]
    ) -> None:
        """The sensor noise of rows ``first`` on, ``(B, rows, N)`` each (0 rows: none)."""
        self.noise = (np.ascontiguousarray(angles), np.ascontiguousarray(rates))
        self.array[_NOISE_FIRST] = first
        self.array[_NOISE_ROWS] = self.noise[0].shape[1]
        self.array[_NOISE_Q] = float(self.noise[0].ctypes.data)
        self.array[_NOISE_QD] = float(self.noise[1].ctypes.data)


class _Installation:
    """How many loops use `control_callback` now (it is one global of MuJoCo's)."""

    users = 0
    lock = threading.Lock()


@contextlib.contextmanager
def compiled_callback_installed() -> Iterator[None]:
    """`control_callback` as MuJoCo's ``mjcb_control`` for the duration (re-entrant)."""
    with _Installation.lock:
        if _Installation.users == 0:
            if mujoco.get_mjcb_control() is not None:
                raise RuntimeError(
                    "another mjcb_control is installed; cannot run the continuous PI"
                )
            mujoco.set_mjcb_control(control_callback.ctypes)
        _Installation.users += 1
    try:
        yield
    finally:
        with _Installation.lock:
            _Installation.users -= 1
            if _Installation.users == 0:
                mujoco.set_mjcb_control(None)
