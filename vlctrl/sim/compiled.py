"""The compiled closed loop: control law and ``mj_step`` in one numba loop, no Python per step.

A MuJoCo step of the paper's arm costs a few microseconds; a Python-level
control law around it costs several times that. A controller that offers a
`CompiledLaw` (parameters for `vlctrl.control.kernels.tip_pi_law`) is instead run by
`run_chunk`, which calls libmujoco's ``mj_step`` by symbol on the
MjModel/MjData that the Python bindings own, so the loop does not return to
Python until a chunk (one recorder stride) is done. The numbers are those of
the Python loop, step for step (tests/test_compiled.py).

The loop is cached on disk by numba (``cache=True``), so only the first run on
a machine pays its compilation.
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
from numpy.typing import NDArray

from vlctrl.control.base import CompiledLaw
from vlctrl.control.kernels import tip_pi_law

__all__ = ["CompiledLaw", "compiled_loop_available", "run_chunk", "warm_up"]

FloatArray = NDArray[np.float64]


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


@numba.njit(cache=True)
def _run_steps(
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
    q_rec,
    qd_rec,
    tau_rec,
    diag_rec,
):
    # Returns (steps done, code): 0 ran to `last`, 1 non-finite torque, 2 MuJoCo warned.
    warned_before = 0
    for w in range(warnings.shape[0]):
        warned_before += warnings[w]
    for k in range(first, last):
        q_rec[k, :] = qpos
        qd_rec[k, :] = qvel
        tip_pi_law(params, state, v_ref[k], q_rec[k], qd_rec[k], tau_rec[k], diag_rec[k])
        total = 0.0
        for i in range(ctrl.shape[0]):
            total += tau_rec[k, i]
        if not np.isfinite(total):
            return k, 1
        ctrl[:] = tau_rec[k]
        for _ in range(substeps):
            _mj_step(model_ptr, data_ptr)
        warned = 0
        for w in range(warnings.shape[0]):
            warned += warnings[w]
        if warned != warned_before:
            return k + 1, 2
    return last, 0


def run_chunk(
    law: CompiledLaw,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    v_ref: FloatArray,
    first: int,
    last: int,
    substeps: int,
    q_rec: FloatArray,
    qd_rec: FloatArray,
    tau_rec: FloatArray,
    diag_rec: FloatArray,
) -> tuple[int, int]:
    """Run control steps ``first``..``last``-1 (``substeps`` mj_steps each) in compiled code.

    Returns:
        ``(steps_done, code)``: code 0 if the chunk finished, 1 if the law gave a
        non-finite torque at step ``steps_done``, 2 if MuJoCo warned during the
        step before ``steps_done``.
    """
    done, code = _run_steps(
        law.params,
        law.state,
        model._address,
        data._address,
        data.qpos,
        data.qvel,
        data.ctrl,
        np.asarray(data.warning.number),
        v_ref,
        first,
        last,
        substeps,
        q_rec,
        qd_rec,
        tau_rec,
        diag_rec,
    )
    return int(done), int(code)


def warm_up(law: CompiledLaw, model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Compile (or load from cache) the loop with a zero-step call, so run timings exclude it."""
    n = model.nq
    empty = np.zeros((1, n))
    run_chunk(
        law,
        model,
        data,
        np.zeros((1, 2)),
        0,
        0,
        1,
        empty,
        empty.copy(),
        empty.copy(),
        np.zeros((1, law.diagnostics_size)),
    )
