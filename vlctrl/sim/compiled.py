"""The compiled loop: control laws and ``mj_step`` in one numba loop, no Python per step.

A MuJoCo step of the paper's arm costs a few microseconds; a Python-level
control law around it costs many times that. A controller that offers a
`vlctrl.control.base.CompiledLaw` (the constants of
`vlctrl.control.kernels.tip_pi_law`) is instead run by `run_law_rows`, which
calls libmujoco's ``mj_step`` by symbol on the MjModel/MjData that the Python
bindings own, so the loop does not return to Python until a chunk of rows is
done, and runs without the GIL. The same function steps one arm (a single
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
the controls of the PI's integrator actuators to the tip-velocity error, which
MuJoCo integrates into their activations with the arm.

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
from numba.core import cgutils
from numba.extending import intrinsic
from numpy.typing import NDArray

from vlctrl.arm.model import MJ_MAXVAL
from vlctrl.control.kernels import tip_pi_law
from vlctrl.control.tip_pi import PARAMS_HEADER, STATE_HEADER
from vlctrl.jit import drop_stale_cache

__all__ = [
    "CALLBACK_MARK",
    "CallbackContext",
    "compiled_callback_installed",
    "compiled_loop_available",
    "control_callback",
    "run_law_rows",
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
    _QPOS,
    _QVEL,
    _ACT,
    _CTRL,
    _VREF,
    _VROWS,
    _ACTIVE,
    _TAU,
    _DIAG,
    _NDIAG,
    _SEEN,
    _NOISE_Q,
    _NOISE_QD,
    _NOISE_ROWS,
    _NOISE_FIRST,
) = range(27)
_CONTEXT_SIZE = 27


def _pointer_cast(kind: Any) -> Any:
    """An intrinsic turning an integer address into a ``kind*`` (numba has no cast for it)."""

    def cast(typingctx: Any, address: Any) -> Any:  # pragma: no cover - compiled
        pointer = types.CPointer(kind)
        sig = pointer(types.intp)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.inttoptr(args[0], context.get_value_type(pointer))

        return sig, codegen

    cast.__name__ = f"to_{kind}_pointer"
    return intrinsic(cast)


_float_pointer = _pointer_cast(types.float64)
_bool_pointer = _pointer_cast(types.boolean)


def _stack_floats_typing(typingctx: Any, size: Any) -> Any:  # pragma: no cover - compiled
    """Room for ``size`` (a literal int) float64 on the calling function's stack, as a pointer.

    For scratch that a compiled function needs on every call: ``np.empty`` would allocate
    from the heap, with an atomic reference count, each time (in the control callback, at
    every RK4 stage).
    """
    if not isinstance(size, types.IntegerLiteral):
        return None
    sig = types.CPointer(types.float64)(size)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        element = context.get_value_type(types.float64)
        return cgutils.alloca_once(builder, element, size=size.literal_value)

    return sig, codegen


_stack_floats: Any = intrinsic(_stack_floats_typing)  # (typed Any: called in compiled code)


# Rows of the loop's arrays as numba views without a reference count. A view numba takes of an
# array (``a[b]``, ``v[:n]``) is a new array object holding a reference to the array's memory,
# and taking and dropping that reference is an atomic operation each; the seven views of an arm
# and row cost about as much again as the law itself (docs/performance.md). `carray` over the
# same memory holds no reference, which is safe here: the arrays outlive the loop's call.
# They need the last axis contiguous: the loop's own arrays are, and
# `vlctrl.sim.loop.ArmSet.run_rows` checks the records it is given.


@numba.njit(cache=True, inline="always")
def _row(a, b):  # pragma: no cover - compiled
    """``a[b]`` of a 2-D float array, as a view without a reference count."""
    return numba.carray(_float_pointer(a.ctypes.data + b * a.strides[0]), (a.shape[1],))


@numba.njit(cache=True, inline="always")
def _cell(a, b, j):  # pragma: no cover - compiled
    """``a[b, j]`` of a 3-D float array (any strides but the last), as a view without a count."""
    address = a.ctypes.data + b * a.strides[0] + j * a.strides[1]
    return numba.carray(_float_pointer(address), (a.shape[2],))


@numba.njit(cache=True, inline="always")
def _span(a, start, size):  # pragma: no cover - compiled
    """``a[start:start + size]`` of a contiguous 1-D float array, without a count."""
    return numba.carray(_float_pointer(a.ctypes.data + start * a.itemsize), (size,))


@numba.njit(cache=True, nogil=True)
def _tip_position(params, q, tip):  # pragma: no cover - compiled
    """The tip [m] at joint angles q, from a law's link lengths, as `tip_pi_law` sums it."""
    n = q.shape[0]
    angle = 0.0
    x = 0.0
    y = 0.0
    for i in range(n):
        angle += q[i]
        x += params[PARAMS_HEADER + i] * np.cos(angle)
        y += params[PARAMS_HEADER + i] * np.sin(angle)
    tip[0] = x
    tip[1] = y


@numba.njit(cache=True, nogil=True)
def run_law_rows(  # pragma: no cover - compiled
    params,
    state,
    model_ptr,
    data_ptr,
    qpos,
    qvel,
    ctrl,
    warnings,
    v_ref,
    first,
    last,
    substeps,
    active,
    stop_row,
    redo,
    isolate,
    initial,
    q_rec,
    qd_rec,
    tau_rec,
    diag_rec,
    act,
    context,
    t,
    seen,
    row0,
    delays,
    history,
    noise_q,
    noise_qd,
    limits,
    pushes,
    tip_body,
    xfrc,
    diag_every,
    tip_rec,
):
    """Rows ``first``..``last``-1 for every active arm: the law, then ``substeps`` mj_steps.

    Arrays are per arm b: ``params[b]``, ``state[b]`` (the law's), ``qpos``,
    ``qvel`` ``(B, N)`` and ``ctrl`` ``(B, nu)`` (views of the MjData),
    ``v_ref[b, j]`` the reference tip velocity of row j [m/s], the records
    ``q_rec``, ``qd_rec``, ``tau_rec`` ``(B, rows, N)`` and ``diag_rec``
    ``(B, rows, D)``, and ``t[j]`` the row's time [s]; ``warnings`` is MuJoCo's
    warning counters. The law's diagnostics are written only in the rows j
    that are a multiple of ``diag_every`` (0: in none; the other rows of
    ``diag_rec`` are left as they were), which are the rows a recorder reads.
    ``tip_rec`` ``(B, rows, 2)``, if it has rows, gets each arm's tip position
    [m] at the recorded state, computed as `vlctrl.arm.kinematics.tip_position`
    computes it (the running sums of eq. 2): the law's own joint positions when
    it saw the true state, for the batch's scores.

    What the controller sees (`vlctrl.sim.disturbances`): the state
    ``delays[b]`` steps back, kept in the ring ``history[b]`` ``(W, 2N)``
    indexed by the absolute step ``row0 + j``, plus ``noise_q[b, j - first]``
    and ``noise_qd[b, j - first]`` (none if they hold no rows), in the scratch
    ``seen`` ``(B, 2N)``. The torque applied and recorded is the law's clipped
    to ``limits`` ``(B, N)``; ``pushes[b]`` = [Fx, Fy, t0, t1] acts on body
    ``tip_body[b]`` through ``xfrc`` (MuJoCo's xfrc_applied) while t0 <= t < t1.

    An arm whose torque is not finite stops there: it leaves ``active`` with
    its row in ``stop_row`` (that row holds its state but not a torque it
    applied). With ``isolate`` (a batch), so does an arm whose torque MuJoCo
    would warn about (beyond mjMAXVAL), marked in ``redo``: MuJoCo would zero
    every arm's ctrl for it, so it is kept out of the model, at rest with no
    torque, where it cannot make MuJoCo warn. Without ``isolate`` (one arm) the
    torque is applied and MuJoCo's warning stops the run.

    For the continuous PI, ``act`` ``(B, 2)`` holds the integral states MuJoCo
    integrates, copied into the law's state before each row (the law then
    gives the row's torque at t_j, as `control_callback` does at the step's
    first stage), and ``context`` is the `CallbackContext` array, told the row
    and its time ``t[j]``; otherwise both are empty.

    Returns:
        ``(rows done, warned)``: stops after the row in which MuJoCo warned,
        or before a row no arm is active in.
    """
    warned_before = 0
    for w in range(warnings.shape[0]):
        warned_before += warnings[w]
    arms, links = qpos.shape
    continuous = context.shape[0] > 0
    noisy = noise_q.shape[1] > 0
    window = history.shape[1]
    tips = tip_rec.shape[1] > 0
    seen_is_true = window == 1 and not noisy  # the law's joint positions are the true ones
    no_diag = _span(t, 0, 0)  # diagnostics of a row that records none: empty, no reference count
    for j in range(first, last):
        running = 0
        step = row0 + j
        for b in range(arms):
            if not active[b]:
                continue
            for i in range(links):
                q_rec[b, j, i] = qpos[b, i]
                qd_rec[b, j, i] = qvel[b, i]
            view = _row(seen, b)
            if window > 1:
                slot = _cell(history, b, step % window)
                for i in range(links):
                    slot[i] = qpos[b, i]
                    slot[links + i] = qvel[b, i]
                late = _cell(history, b, (step - delays[b]) % window)
                for i in range(2 * links):
                    view[i] = late[i]
            else:
                for i in range(links):
                    view[i] = qpos[b, i]
                    view[links + i] = qvel[b, i]
            if noisy:
                for i in range(links):
                    view[i] += noise_q[b, j - first, i]
                    view[links + i] += noise_qd[b, j - first, i]
            if continuous:
                state[b, 0] = act[b, 0]
                state[b, 1] = act[b, 1]
            recorded = diag_every > 0 and j % diag_every == 0
            law_state = _row(state, b)
            tip_pi_law(
                _row(params, b), law_state, _cell(v_ref, b, j), _span(view, 0, links),
                _span(view, links, links), _cell(tau_rec, b, j),
                _cell(diag_rec, b, j) if recorded else no_diag,
            )  # fmt: skip
            if tips:
                if seen_is_true:  # p_N of the law's scratch (`tip_pi_law`'s state layout)
                    tip_rec[b, j, 0] = law_state[STATE_HEADER + links]
                    tip_rec[b, j, 1] = law_state[STATE_HEADER + 2 * links + 1]
                else:
                    _tip_position(_row(params, b), _row(qpos, b), _cell(tip_rec, b, j))
            total = 0.0
            huge = False
            for i in range(links):
                total += tau_rec[b, j, i]
                tau_rec[b, j, i] = min(max(tau_rec[b, j, i], -limits[b, i]), limits[b, i])
                huge = huge or abs(tau_rec[b, j, i]) > MJ_MAXVAL
            if not np.isfinite(total) or (isolate and huge):
                active[b] = False
                stop_row[b] = j
                redo[b] = isolate and huge and np.isfinite(total)
                for i in range(links):
                    ctrl[b, i] = 0.0
                    qpos[b, i] = initial[b, i]
                    qvel[b, i] = 0.0
                continue
            running += 1
            for i in range(links):
                ctrl[b, i] = tau_rec[b, j, i]
            body = tip_body[b]
            if body >= 0:
                on = pushes[b, 2] <= t[j] < pushes[b, 3]
                xfrc[body, 0] = pushes[b, 0] if on else 0.0
                xfrc[body, 1] = pushes[b, 1] if on else 0.0
        if running == 0:
            return j, False
        if continuous:
            context[_ROW] = j
            context[_ROW_TIME] = t[j]
        for _ in range(substeps):
            _mj_step(model_ptr, data_ptr)
        warned = 0
        for w in range(warnings.shape[0]):
            warned += warnings[w]
        if warned != warned_before:
            return j + 1, True
    return last, False


# Before any of this module's compiled code is loaded (the cfunc below compiles on import).
drop_stale_cache(
    cast(Any, run_law_rows)._cache._cache_path,
    __file__,
    ("vlctrl.sim.compiled", "vlctrl.control.kernels", "vlctrl.control.tip_pi", "vlctrl.arm.model"),
)


@numba.njit(cache=True)
def _floats(ctx, slot, shape):  # pragma: no cover - compiled
    return numba.carray(_float_pointer(np.intp(ctx[slot])), shape)


@numba.cfunc(types.void(types.intp, types.intp), cache=True)
def control_callback(model_ptr, data_ptr):  # pragma: no cover - compiled, called by MuJoCo
    """MuJoCo's ``mjcb_control``: the continuous law of every active arm at this stage."""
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
    params = _floats(ctx, _PARAMS, (arms, int(ctx[_NPARAMS])))
    state = _floats(ctx, _STATE, (arms, int(ctx[_NSTATE])))
    qpos = _floats(ctx, _QPOS, (arms, links))
    qvel = _floats(ctx, _QVEL, (arms, links))
    act = _floats(ctx, _ACT, (arms, 2))
    ctrl = _floats(ctx, _CTRL, (arms, nu))
    v_ref = _floats(ctx, _VREF, (arms, int(ctx[_VROWS]), 2))
    active = numba.carray(_bool_pointer(np.intp(ctx[_ACTIVE])), (arms,))
    tau = _floats(ctx, _TAU, (arms, links))
    diag = _floats(ctx, _DIAG, (arms, int(ctx[_NDIAG])))
    seen = _floats(ctx, _SEEN, (arms, 2 * links))
    noise_rows = int(ctx[_NOISE_ROWS])
    noise_q = _floats(ctx, _NOISE_Q, (arms, noise_rows, links))
    noise_qd = _floats(ctx, _NOISE_QD, (arms, noise_rows, links))
    noise_row = int(ctx[_ROW]) - int(ctx[_NOISE_FIRST])
    for b in range(arms):
        if not active[b]:
            continue
        view = seen[b]  # the state at this stage, with the step's sensor noise held over it
        for i in range(links):
            view[i] = qpos[b, i]
            view[links + i] = qvel[b, i]
        if noise_rows > 0:
            for i in range(links):
                view[i] += noise_q[b, noise_row, i]
                view[links + i] += noise_qd[b, noise_row, i]
        law_state = state[b]
        law_state[0] = act[b, 0]
        law_state[1] = act[b, 1]
        stage_diag = diag[b, :0]  # no diagnostics: nothing reads them at a stage
        tip_pi_law(
            params[b], law_state, v_ref[b, index], view[:links], view[links:], tau[b], stage_diag
        )
        for i in range(links):
            ctrl[b, i] = tau[b, i]
        ctrl[b, links] = law_state[2]  # the integrators' act' = the tip-velocity error
        ctrl[b, links + 1] = law_state[3]


class CallbackContext:
    """What `control_callback` needs of a run: the arms' arrays, and the reference per stage.

    Arm b's law runs on ``params[b]``/``state[b]`` (the loop's own), its state
    and controls are views of the MjData; the reference tip velocity is a table
    of every half physics step of the rows being stepped, `set_reference`.

    Args:
        data: The MjData (its userdata is marked here).
        params, state: The laws' arrays, ``(B, P)`` and ``(B, S)``.
        qpos, qvel, act, ctrl: Views of the MjData, ``(B, N)``, ``(B, N)``, ``(B, 2)``, ``(B, nu)``.
        active: Which arms run, ``(B,)`` bool.
        diagnostics: Width of a law's diagnostics row.
        substeps: MuJoCo steps per control step.
        physics_dt: MuJoCo's timestep [s].
    """

    def __init__(
        self,
        data: mujoco.MjData,
        params: NDArray[np.float64],
        state: NDArray[np.float64],
        qpos: NDArray[np.float64],
        qvel: NDArray[np.float64],
        act: NDArray[np.float64],
        ctrl: NDArray[np.float64],
        active: NDArray[np.bool_],
        diagnostics: int,
        substeps: int,
        physics_dt: float,
    ) -> None:
        arms, links = qpos.shape
        self.stages = 2 * substeps
        self.tau = np.zeros((arms, links))
        self.diag = np.zeros((arms, max(diagnostics, 1)))
        self.seen = np.zeros((arms, 2 * links))
        self.v_ref = np.zeros((arms, 1, 2))
        self.noise = (np.zeros((arms, 0, links)), np.zeros((arms, 0, links)))
        self.array = np.zeros(_CONTEXT_SIZE)
        self._keep = (params, state, qpos, qvel, act, ctrl, active)
        a = self.array
        a[_ARMS], a[_LINKS], a[_NU] = arms, links, ctrl.shape[1]
        a[_STAGES], a[_HALF_STEP] = self.stages, physics_dt / 2
        a[_NPARAMS], a[_NSTATE], a[_NDIAG] = params.shape[1], state.shape[1], self.diag.shape[1]
        for slot, array in (
            (_PARAMS, params),
            (_STATE, state),
            (_QPOS, qpos),
            (_QVEL, qvel),
            (_ACT, act),
            (_CTRL, ctrl),
            (_ACTIVE, active),
            (_TAU, self.tau),
            (_DIAG, self.diag),
            (_SEEN, self.seen),
        ):
            if not array.flags.c_contiguous:
                raise ValueError("the control callback needs C-contiguous arrays")
            a[slot] = float(array.ctypes.data)
        self.set_reference(0, np.zeros((arms, self.stages + 1, 2)))
        self.set_noise(0, *self.noise)
        data.userdata[:2] = (CALLBACK_MARK, float(a.ctypes.data))

    def set_reference(self, first: int, v_ref: NDArray[np.float64]) -> None:
        """The reference tip velocity [m/s] at every half physics step from row ``first`` on.

        ``v_ref[b, i]`` is at t = t_first + i h/2, ``(B, rows * 2 * substeps + 1, 2)``.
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
