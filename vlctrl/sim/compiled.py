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

The loop is cached on disk by numba (``cache=True``), so only the first run on
a machine pays its compilation. libmujoco is loaded into LLVM's symbol table
when this module is imported, before numba links (or loads from its cache)
the loop that calls it.
"""

from __future__ import annotations

import glob
import os
from functools import lru_cache

import llvmlite.binding
import mujoco
import numba
import numpy as np
from numba import types

from vlctrl.arm.model import MJ_MAXVAL
from vlctrl.control.kernels import tip_pi_law

__all__ = ["compiled_loop_available", "run_law_rows"]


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

# mj_step(const mjModel*, mjData*), resolved by name in libmujoco; pointers passed as intp.
_mj_step = types.ExternalFunction("mj_step", types.void(types.intp, types.intp))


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
):
    """Rows ``first``..``last``-1 for every active arm: the law, then ``substeps`` mj_steps.

    Arrays are per arm b: ``params[b]``, ``state[b]`` (the law's), ``qpos``,
    ``qvel`` ``(B, N)`` and ``ctrl`` ``(B, nu)`` (views of the MjData),
    ``v_ref[b, j]`` the reference tip velocity of row j [m/s], the records
    ``q_rec``, ``qd_rec``, ``tau_rec`` ``(B, rows, N)`` and ``diag_rec``
    ``(B, rows, D)``; ``warnings`` is MuJoCo's warning counters.

    An arm whose torque is not finite stops there: it leaves ``active`` with
    its row in ``stop_row`` (that row holds its state but not a torque it
    applied). With ``isolate`` (a batch), so does an arm whose torque MuJoCo
    would warn about (beyond mjMAXVAL), marked in ``redo``: MuJoCo would zero
    every arm's ctrl for it, so it is kept out of the model, at rest with no
    torque, where it cannot make MuJoCo warn. Without ``isolate`` (one arm) the
    torque is applied and MuJoCo's warning stops the run.

    Returns:
        ``(rows done, warned)``: stops after the row in which MuJoCo warned,
        or before a row no arm is active in.
    """
    warned_before = 0
    for w in range(warnings.shape[0]):
        warned_before += warnings[w]
    arms, links = qpos.shape
    for j in range(first, last):
        running = 0
        for b in range(arms):
            if not active[b]:
                continue
            for i in range(links):
                q_rec[b, j, i] = qpos[b, i]
                qd_rec[b, j, i] = qvel[b, i]
            tip_pi_law(
                params[b], state[b], v_ref[b, j], q_rec[b, j], qd_rec[b, j], tau_rec[b, j],
                diag_rec[b, j],
            )  # fmt: skip
            total = 0.0
            huge = False
            for i in range(links):
                total += tau_rec[b, j, i]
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
        if running == 0:
            return j, False
        for _ in range(substeps):
            _mj_step(model_ptr, data_ptr)
        warned = 0
        for w in range(warnings.shape[0]):
            warned += warnings[w]
        if warned != warned_before:
            return j + 1, True
    return last, False
