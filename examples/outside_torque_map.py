r"""A torque map written outside vlctrl: a weighted Jacobian transpose, tau = W J(q)^T F.

The paper's PI on the tip-velocity error (Fig. 8) gives the tip effort F [N];
this map turns it into joint torques [N m] through the arm's Jacobian
transpose (eq. 6), each joint's share scaled by a weight (W diagonal), here
falling from 1 at the base to 0.5 at the tip. It runs in the compiled loop,
single runs and batches alike, because the map carries its own compiled
kernel; nothing in vlctrl is edited or registered::

    PYTHONPATH=examples vlctrl run --controller outside_torque_map:weighted_transpose \
        --kp 20 --ki 1000 --out runs/weighted

What a torque map gives (`vlctrl.control.tip_pi.TorqueMap`):

- ``torques(q, F)``: the readable numpy form, over any leading batch axes (the
  Python loop runs it, and the tests hold the kernel to it);
- ``kernel``: its tip-PI law, a numba ``cfunc`` of `vlctrl.control.law`'s
  signature that calls `vlctrl.control.kernels.tip_pi_step` with the map's
  ``@njit`` kernel ``(map_params, px, py, fx, fy, tau, diag)``, where px, py
  are the joint positions p_0 (base) .. p_N (tip) [m]; defined at module
  level, numba caches it on disk like vlctrl's own laws;
- ``kernel_params()``: the constants the kernel reads (here the weights).
"""

from __future__ import annotations

from typing import Any, ClassVar, cast

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

import vlctrl
from vlctrl.arm.kinematics import tip_jacobian
from vlctrl.control.base import ControllerContext
from vlctrl.control.kernels import tip_pi_step
from vlctrl.control.options import check_options
from vlctrl.control.pi import tip_pi_for
from vlctrl.control.pointers import LAW_SIGNATURE
from vlctrl.control.tip_pi import TipPIController, TorqueMap
from vlctrl.jit import drop_stale_cache

FloatArray = NDArray[np.float64]


@numba.njit(cache=True, inline="always")
def weighted_transpose_map(map_params, px, py, fx, fy, tau, diag):  # pragma: no cover
    """tau_i = w_i (p_tip - p_i) x F: column i of eq. (6), weighted (``map_params`` = w)."""
    n = tau.shape[0]
    for i in range(n):
        tau[i] = map_params[i] * ((px[n] - px[i]) * fy - (py[n] - py[i]) * fx)


# numba's cache sees a change in this file only: drop it when the law it inlines changes.
drop_stale_cache(
    cast(Any, weighted_transpose_map)._cache._cache_path,
    __file__,
    (__name__, "vlctrl.control.kernels", "vlctrl.control.pointers", "vlctrl.control.tip_pi"),
)


@numba.cfunc(LAW_SIGNATURE, cache=True, nogil=True)
def weighted_transpose_law(params, state, v_ref, seen, links, tau, diag, diag_size, z, rate, tip):
    """The tip-PI law with `weighted_transpose_map`, for the compiled loops."""
    out = (tau, diag, z, rate, tip)  # pragma: no cover - compiled
    tip_pi_step((params, state), v_ref, seen, links, out, diag_size, weighted_transpose_map)


class WeightedTransposeMap(TorqueMap):
    """tau = W J(q)^T F with W = diag(weights).

    Args:
        lengths: Link lengths [m], ``(N,)``.
        weights: Each joint's weight, ``(N,)``.
    """

    name: ClassVar[str] = "W J^T"
    kernel: ClassVar[object] = weighted_transpose_law

    def __init__(self, lengths: ArrayLike, weights: ArrayLike) -> None:
        super().__init__(lengths)
        self.weights = np.asarray(weights, dtype=float)

    def kernel_params(self) -> FloatArray:
        return self.weights

    def torques(self, q: ArrayLike, force: ArrayLike) -> FloatArray:
        jacobian = tip_jacobian(self.lengths, q)
        transpose = np.einsum("...ji,...j->...i", jacobian, np.asarray(force, dtype=float))
        return self.weights * transpose


@vlctrl.makes_controller  # a function that --controller MODULE:NAME may call
def weighted_transpose(context: ControllerContext) -> TipPIController:
    """The paper's tip PI with `WeightedTransposeMap` (weights from 1 at the base to 0.5)."""
    check_options(context.spec.options, {}, "weighted_transpose")
    weights = np.linspace(1.0, 0.5, context.arm.links)
    return TipPIController(
        "weighted-transpose",
        WeightedTransposeMap(context.arm.lengths, weights),
        context.reference,
        tip_pi_for(context.spec, context.dt),
    )
