"""One control step, written once: sense, law, actuate, disturb, as compiled stages.

Every compiled loop is these stages in this order, for each active arm b of a
row j, before MuJoCo's steps:

- `sense`: the state the controller sees (`vlctrl.sim.disturbances`): the true
  state ``delays[b]`` steps back from the ring ``history[b]``, plus the row's
  sensor noise, into the scratch ``seen[b]`` (joint angles, then rates);
- `run_law`: the arm's law (`vlctrl.control.law.Law`), called through its
  kernel's address, so these loops are compiled once for every law;
- `actuate`: the torque clipped to the limits; an arm whose torque is not
  finite (or, with ``isolate``, beyond mjMAXVAL) is stopped instead, else its
  torque goes into ``ctrl``;
- `disturb`: a push at the tip through ``xfrc_applied`` while it lasts.

`step_rows` (the compiled loop of single runs and batches) and
`vlctrl.sim.compiled.control_callback` (the continuous PI at each RK4 stage)
call them. Arguments travel as records grouped by role (`vlctrl.sim.arrays`:
arm state, conditions, records, laws, the rows stepped), which
`vlctrl.sim.loop.ArmSet` builds and checks once.
"""

from __future__ import annotations

import numba
import numpy as np

from vlctrl.arm.model import MJ_MAXVAL
from vlctrl.control.pointers import call_law, float_pointer
from vlctrl.sim.arrays import ArmArrays, ConditionArrays, LawArrays, RecordArrays, RowSpan

__all__ = [
    "ArmArrays",
    "ConditionArrays",
    "LawArrays",
    "RecordArrays",
    "RowSpan",
    "actuate",
    "clip",
    "disturb",
    "run_law",
    "sense",
    "tip_position",
]


# Rows of the loop's arrays as numba views without a reference count. A view numba takes of an
# array (``a[b]``, ``v[:n]``) is a new array object holding a reference to the array's memory,
# and taking and dropping that reference is an atomic operation each; the views of an arm and
# row cost about as much again as the law itself. `carray` over the same memory holds no
# reference, which is safe here: the arrays outlive the loop's call. They need the last axis
# contiguous, which `vlctrl.sim.loop.ArmSet.run_rows` checks.


@numba.njit(cache=True, inline="always")
def row(a, b):  # pragma: no cover - compiled
    """``a[b]`` of a 2-D float array, as a view without a reference count."""
    return numba.carray(float_pointer(a.ctypes.data + b * a.strides[0]), (a.shape[1],))


@numba.njit(cache=True, inline="always")
def cell(a, b, j):  # pragma: no cover - compiled
    """``a[b, j]`` of a 3-D float array (any strides but the last), as a view without a count."""
    return numba.carray(float_pointer(_address(a, b, j)), (a.shape[2],))


@numba.njit(cache=True, inline="always")
def _address(a, b, j):  # pragma: no cover - compiled
    return a.ctypes.data + b * a.strides[0] + j * a.strides[1]


@numba.njit(cache=True, inline="always")
def sense(
    qpos, qvel, seen, history, delays, noise_q, noise_qd, b, step, noise_row
):  # pragma: no cover
    """Arm b's seen state at ``step`` (late by its delay, with noise row ``noise_row``).

    The arrays are the fields of `ConditionArrays` and `ArmArrays` (the loops
    read each field once per call: a record's field read takes and drops a
    reference to its array, an atomic operation each).
    """
    links = qpos.shape[1]
    view = row(seen, b)
    window = history.shape[1]
    if window > 1:
        slot = cell(history, b, step % window)
        for i in range(links):
            slot[i] = qpos[b, i]
            slot[links + i] = qvel[b, i]
        late = cell(history, b, (step - delays[b]) % window)
        for i in range(2 * links):
            view[i] = late[i]
    else:
        for i in range(links):
            view[i] = qpos[b, i]
            view[links + i] = qvel[b, i]
    if noise_q.shape[1] > 0:
        for i in range(links):
            view[i] += noise_q[b, noise_row, i]
            view[links + i] += noise_qd[b, noise_row, i]
    return view


@numba.njit(cache=True, inline="always")
def run_law(params, state, kernel, b, v_ref, seen, tau, diag, continuous):  # pragma: no cover
    """Arm b's law (rows b of ``params``, ``state``) through its kernel's address ``kernel``.

    ``continuous`` = (z, rate, tip) addresses (0: none); ``v_ref``, ``seen``,
    ``tau`` and ``diag`` are views (their addresses are passed).
    """
    z, rate, tip = continuous
    arguments = (
        params.ctypes.data + b * params.strides[0],
        state.ctypes.data + b * state.strides[0],
        v_ref.ctypes.data,
        seen.ctypes.data,
        seen.shape[0] // 2,
        tau.ctypes.data,
        diag.ctypes.data,
        diag.shape[0],
        z,
        rate,
        tip,
    )
    call_law(kernel, arguments)


@numba.njit(cache=True, inline="always")
def tip_position(lengths, q, tip):  # pragma: no cover - compiled
    """The tip [m] at joint angles q, as `vlctrl.arm.kinematics.tip_position` sums it (eq. 2)."""
    angle = 0.0
    x = 0.0
    y = 0.0
    for i in range(q.shape[0]):
        angle += q[i]
        x += lengths[i] * np.cos(angle)
        y += lengths[i] * np.sin(angle)
    tip[0] = x
    tip[1] = y


@numba.njit(cache=True, inline="always")
def clip(tau, limits):  # pragma: no cover - compiled
    """tau clipped to +-limits in place; returns (sum before clipping, any |tau| > mjMAXVAL)."""
    total = 0.0
    huge = False
    for i in range(tau.shape[0]):
        total += tau[i]
        tau[i] = min(max(tau[i], -limits[i]), limits[i])
        huge = huge or abs(tau[i]) > MJ_MAXVAL
    return total, huge


@numba.njit(cache=True, inline="always")
def actuate(  # pragma: no cover - compiled
    tau, limits, ctrl, qpos, qvel, initial, active, stop_row, redo, b, j, isolate
):
    """Arm b's torque clipped to ``limits`` (its row), then applied; or the arm stopped.

    The arrays are the fields of `ArmArrays`; ``j`` is the row. An arm whose torque is not
    finite stops: it leaves ``active`` with its row in ``stop_row``, at rest at
    its initial pose with no torque. With ``isolate`` (a batch), so does an arm
    whose torque MuJoCo would warn about, marked in ``redo``. Returns whether
    the arm runs on.
    """
    links = tau.shape[0]
    total, huge = clip(tau, limits)
    if not np.isfinite(total) or (isolate and huge):
        active[b] = False
        stop_row[b] = j
        redo[b] = isolate and huge and np.isfinite(total)
        for i in range(links):
            ctrl[b, i] = 0.0
            qpos[b, i] = initial[b, i]
            qvel[b, i] = 0.0
        return False
    for i in range(links):
        ctrl[b, i] = tau[i]
    return True


@numba.njit(cache=True, inline="always")
def disturb(xfrc, pushes, tip_body, b, t):  # pragma: no cover - compiled
    """Arm b's push on its tip body at time t [s], through xfrc_applied, while it lasts."""
    body = tip_body[b]
    if body >= 0:
        on = pushes[b, 2] <= t < pushes[b, 3]
        xfrc[body, 0] = pushes[b, 0] if on else 0.0
        xfrc[body, 1] = pushes[b, 1] if on else 0.0
