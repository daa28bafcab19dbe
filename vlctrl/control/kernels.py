"""Scalar, numba-compiled twins of the tip-PI law, for the compiled loops.

`vlctrl.control.tip_pi.TipPIController` with its `TorqueMap` is the readable,
batched numpy law; this module writes the same equations out for one arm, so
that the compiled loops (`vlctrl.sim.compiled`) can run them between MuJoCo
steps without returning to Python. tests/test_compiled.py holds each to its
numpy twin on random states, and the loops' recordings say which one ran.

One law, `tip_pi_law`, serves every tip-PI controller: the PI on the
tip-velocity error (Fig. 8), then the map's kernel (`virtual_link_map`, eq. 18
and the chain rule; `jacobian_transpose_map`, eq. 6), then the optional
null-space posture term (`null_space_posture`). Its constants are packed by
`vlctrl.control.tip_pi.tip_pi_compiled_law` from the controller's own objects.

Layouts (float64 arrays):

- params: ``[kernel, split, d, g, step, Kn, Dn, L_1..L_N, q0_1..q0_N]``: the map's
  kernel id (`vlctrl.control.tip_pi`), its split, the PI's direct and integral
  gains and its integral step (`vlctrl.control.pi`), the posture stiffness and
  damping, the link lengths and the posture target;
- state: ``[x_x, x_y, e_x, e_y, px_0..px_N, py_0..py_N]``: the PI's integral
  state [m], the last tip-velocity error [m/s], joint-position scratch [m];
- a diagnostics row: the PI output F [N], the integral before the step [m],
  then the map's own (`TorqueMap.diagnostic_sizes`); written only when the
  row passed in has room for it (an empty row: no diagnostics).
"""

from __future__ import annotations

from typing import Any, cast

import numba
import numpy as np

from vlctrl.control.tip_pi import (
    JACOBIAN_TRANSPOSE_KERNEL,
    PARAMS_HEADER,
    STATE_HEADER,
    VIRTUAL_LINK_KERNEL,
)
from vlctrl.jit import drop_stale_cache

__all__ = ["jacobian_transpose_map", "null_space_posture", "tip_pi_law", "virtual_link_map"]


# The kernels index the law's arrays directly (no views of them: a numba view is a new array
# object, and the law's dozen of them cost about as much as its arithmetic): the link lengths
# are params[PARAMS_HEADER + i], and the joint positions p_i = (x, y) are state[X + i] and
# state[Y + i], with X = STATE_HEADER and Y = STATE_HEADER + N + 1 (`_positions`).


@numba.njit(cache=True, inline="always")
def _positions(n):  # pragma: no cover - compiled
    """Where the joint positions' x and y start in the state, for N = ``n`` links."""
    return STATE_HEADER, STATE_HEADER + n + 1


@numba.njit(cache=True, inline="always")
def virtual_link_map(params, state, n, split, fx, fy, tau, diag, d0):  # pragma: no cover
    """tau = S^T J_v^T F through the virtual 2-link arm (`vlctrl.controller.VirtualLinkMap`).

    Reads the link lengths [m] from ``params`` and the joint positions p_0
    (base) .. p_N (tip) [m] from ``state`` (layouts above); F = (fx, fy) [N];
    writes tau [N m] and, if ``diag`` has room from ``d0`` on, the virtual
    lengths [m] and angles [rad] there (no room: none, the trigonometry left out).
    """
    x, y = _positions(n)
    # The virtual 2-link arm: link 1 spans real links 1..split, link 2 the rest (Steps I-IV);
    # a folded run of links is the chord w1 from its first joint to its end, w2 likewise.
    w1x, w1y = state[x + split], state[y + split]
    w2x, w2y = state[x + n] - state[x + split], state[y + n] - state[y + split]
    if diag.shape[0] >= d0 + 4:
        phi1 = np.arctan2(w1y, w1x)
        diag[d0] = np.sqrt(w1x * w1x + w1y * w1y)
        diag[d0 + 1] = np.sqrt(w2x * w2x + w2y * w2y)
        diag[d0 + 2] = phi1
        diag[d0 + 3] = np.arctan2(w2y, w2x) - phi1
    # Eq. (18) without its angles: L1 (cos phi1, sin phi1) is w1 and Lv (cos, sin)(phi1 + phi2)
    # is w2, so mu13 = -(w1y + w2y) = -py_N, mu14 = px_N, mu15 = -w1y, mu16 = w1x; then
    # tau_v = J_v^T F: tau_v1 = mu13 fx + mu14 fy, tau_v2 = (mu13 - mu15) fx + (mu14 - mu16) fy.
    tau_v1 = state[x + n] * fy - state[y + n] * fx
    tau_v2 = w2x * fy - w2y * fx
    l1_sq = w1x * w1x + w1y * w1y
    lv_sq = w2x * w2x + w2y * w2y
    # Chain rule of the virtual angles (vlctrl.controller.virtual_angle_jacobian)
    for i in range(n):
        if i == 0:
            rate1 = 1.0
        elif i < split:
            rate1 = (
                w1x * (state[x + split] - state[x + i]) + w1y * (state[y + split] - state[y + i])
            ) / l1_sq
        else:
            rate1 = 0.0
        if i <= split:
            rate2 = 1.0
        else:
            rate2 = (
                w2x * (state[x + n] - state[x + i]) + w2y * (state[y + n] - state[y + i])
            ) / lv_sq
        tau[i] = rate1 * tau_v1 + (rate2 - rate1) * tau_v2


@numba.njit(cache=True, inline="always")
def jacobian_transpose_map(state, n, fx, fy, tau):  # pragma: no cover - compiled
    """tau_i = (p_tip - p_i) x F, the columns of eq. (6) (`JacobianTransposeMap`)."""
    x, y = _positions(n)
    for i in range(n):
        tau[i] = (state[x + n] - state[x + i]) * fy - (state[y + n] - state[y + i]) * fx


@numba.njit(cache=True, inline="always")
def null_space_posture(params, state, n, q, qd, stiffness, damping, tau):  # pragma: no cover
    """tau += (I - J^T J^{+T}) (-Kn (q - q0) - Dn q') (`vlctrl.control.null_space`).

    The posture target q0 [rad] is params[PARAMS_HEADER + N + i].
    """
    x, y = _positions(n)
    target = PARAMS_HEADER + n
    # J = [[-(py_N - py_i)], [px_N - px_i]]; J J^T = [[a, b], [b, c]]; J w
    a = b = c = jwx = jwy = 0.0
    for i in range(n):
        jx = -(state[y + n] - state[y + i])
        jy = state[x + n] - state[x + i]
        w = -stiffness * (q[i] - params[target + i]) - damping * qd[i]
        a += jx * jx
        b += jx * jy
        c += jy * jy
        jwx += jx * w
        jwy += jy * w
    det = a * c - b * b
    tip_x = (c * jwx - b * jwy) / det  # (J J^T)^-1 J w = (J^+)^T w
    tip_y = (a * jwy - b * jwx) / det
    for i in range(n):
        jx = -(state[y + n] - state[y + i])
        jy = state[x + n] - state[x + i]
        w = -stiffness * (q[i] - params[target + i]) - damping * qd[i]
        tau[i] += w - (jx * tip_x + jy * tip_y)


@numba.njit(cache=True, inline="always")
def tip_pi_law(params, state, v_ref, q, qd, tau, diag):  # pragma: no cover - compiled
    """One control step of a tip-PI controller (layouts in the module docstring).

    v_ref: reference tip velocity [m/s]; q, qd: the joint state the controller
    sees; tau: torques out [N m]; diag: the diagnostics row out, or an empty
    array for none (the loops ask for the rows they record, and the map then
    skips what only the diagnostics need). Advances the integral state by
    ``step * e`` (0 for a PI whose integral MuJoCo integrates).
    """
    kernel = int(params[0])
    split = int(params[1])
    direct, integral_gain, step = params[2], params[3], params[4]
    stiffness, damping = params[5], params[6]
    n = (params.shape[0] - PARAMS_HEADER) // 2
    x, y = _positions(n)  # joint positions p_0 .. p_N, eq. (2)
    state[x] = 0.0
    state[y] = 0.0
    angle = 0.0
    rate = 0.0
    vx = 0.0
    vy = 0.0
    for i in range(n):
        length = params[PARAMS_HEADER + i]
        angle += q[i]
        rate += qd[i]
        c, s = np.cos(angle), np.sin(angle)
        state[x + i + 1] = state[x + i] + length * c
        state[y + i + 1] = state[y + i] + length * s
        vx -= length * s * rate  # tip velocity, eq. (6)
        vy += length * c * rate
    # PI on the tip-velocity error (Fig. 8): F = d e + g x, then x += step e
    ex = v_ref[0] - vx
    ey = v_ref[1] - vy
    fx = direct * ex + integral_gain * state[0]
    fy = direct * ey + integral_gain * state[1]
    if diag.shape[0] >= 4:
        diag[0] = fx
        diag[1] = fy
        diag[2] = state[0]
        diag[3] = state[1]
    state[2] = ex
    state[3] = ey
    state[0] += step * ex
    state[1] += step * ey
    if kernel == VIRTUAL_LINK_KERNEL:
        virtual_link_map(params, state, n, split, fx, fy, tau, diag, 4)
    elif kernel == JACOBIAN_TRANSPOSE_KERNEL:
        jacobian_transpose_map(state, n, fx, fy, tau)
    else:
        for i in range(n):
            tau[i] = np.nan  # an unknown kernel: the loop stops on the non-finite torque
    if stiffness != 0.0 or damping != 0.0:
        null_space_posture(params, state, n, q, qd, stiffness, damping, tau)


drop_stale_cache(
    cast(Any, tip_pi_law)._cache._cache_path,
    __file__,
    ("vlctrl.control.kernels", "vlctrl.control.tip_pi"),
)
