"""Scalar, numba-compiled twins of the tip-PI law, for the compiled loops.

`vlctrl.control.tip_pi.TipPIController` with its `TorqueMap` is the readable,
batched numpy law; this module writes the same equations out for one arm, so
that the compiled loops (`vlctrl.sim.step`) can run them between MuJoCo steps
without returning to Python. tests/test_compiled.py holds each to its numpy
twin on random states, and the loops' recordings say which one ran.

`tip_pi_step` is the law of every tip-PI controller: the PI on the
tip-velocity error (Fig. 8), then the map's kernel, then the optional
null-space posture term (`null_space_posture`). A torque map's kernel is an
``@njit(inline="always")`` function ``kernel(map_params, px, py, fx, fy, tau,
diag)`` (``px``, ``py`` the joint positions p_0 (base) .. p_N (tip) [m], F =
(fx, fy) [N], tau [N m] out, ``diag`` the map's diagnostics row, empty for
none); its law is a ``cfunc`` of `vlctrl.control.law`'s signature that calls
`tip_pi_step` with it: `virtual_link_law` and `jacobian_transpose_law` here
(module level, so numba caches them on disk), or `tip_pi_law_for` for a map
defined elsewhere.

Layouts (float64 arrays, made by `vlctrl.control.tip_pi.tip_pi_compiled_law`):

- params: ``[m, d, g, step, Kn, Dn, L_1..L_N, q0_1..q0_N, map_1..map_m]``: the
  number of the map's own constants, the PI's direct and integral gains and
  its integral step (`vlctrl.control.pi`), the posture stiffness and damping,
  the link lengths, the posture target, then the map's constants
  (`TorqueMap.kernel_params`);
- state: ``[x_x, x_y, e_x, e_y, px_0..px_N, py_0..py_N]``: the PI's integral
  state [m], the last tip-velocity error [m/s], the joint positions [m];
- a diagnostics row: the PI output F [N], the integral before the step [m],
  then the map's own (`TorqueMap.diagnostic_sizes`); written only when the
  row passed in has room for it.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from typing import Any, cast

import numba
import numpy as np

from vlctrl.control.pointers import LAW_SIGNATURE, floats
from vlctrl.control.tip_pi import PARAMS_HEADER, STATE_HEADER
from vlctrl.jit import drop_stale_cache

__all__ = [
    "jacobian_transpose_law",
    "jacobian_transpose_map",
    "null_space_posture",
    "tip_pi_law_for",
    "tip_pi_step",
    "virtual_link_law",
    "virtual_link_map",
]


@numba.njit(cache=True, inline="always")
def virtual_link_map(map_params, px, py, fx, fy, tau, diag):  # pragma: no cover - compiled
    """tau = S^T J_v^T F through the virtual 2-link arm (`vlctrl.controller.VirtualLinkMap`).

    ``map_params`` = [split]; writes tau [N m] and, if ``diag`` has room, the
    virtual lengths [m] and angles [rad] there (no room: none, the
    trigonometry left out).
    """
    n = tau.shape[0]
    split = int(map_params[0])
    # The virtual 2-link arm: link 1 spans real links 1..split, link 2 the rest (Steps I-IV);
    # a folded run of links is the chord w1 from its first joint to its end, w2 likewise.
    w1x, w1y = px[split], py[split]
    w2x, w2y = px[n] - px[split], py[n] - py[split]
    if diag.shape[0] >= 4:
        phi1 = np.arctan2(w1y, w1x)
        diag[0] = np.sqrt(w1x * w1x + w1y * w1y)
        diag[1] = np.sqrt(w2x * w2x + w2y * w2y)
        diag[2] = phi1
        diag[3] = np.arctan2(w2y, w2x) - phi1
    # Eq. (18) without its angles: L1 (cos phi1, sin phi1) is w1 and Lv (cos, sin)(phi1 + phi2)
    # is w2, so mu13 = -(w1y + w2y) = -py_N, mu14 = px_N, mu15 = -w1y, mu16 = w1x; then
    # tau_v = J_v^T F: tau_v1 = mu13 fx + mu14 fy, tau_v2 = (mu13 - mu15) fx + (mu14 - mu16) fy.
    tau_v1 = px[n] * fy - py[n] * fx
    tau_v2 = w2x * fy - w2y * fx
    l1_sq = w1x * w1x + w1y * w1y
    lv_sq = w2x * w2x + w2y * w2y
    # Chain rule of the virtual angles (vlctrl.controller.virtual_angle_jacobian)
    for i in range(n):
        if i == 0:
            rate1 = 1.0
        elif i < split:
            rate1 = (w1x * (px[split] - px[i]) + w1y * (py[split] - py[i])) / l1_sq
        else:
            rate1 = 0.0
        if i <= split:
            rate2 = 1.0
        else:
            rate2 = (w2x * (px[n] - px[i]) + w2y * (py[n] - py[i])) / lv_sq
        tau[i] = rate1 * tau_v1 + (rate2 - rate1) * tau_v2


@numba.njit(cache=True, inline="always")
def jacobian_transpose_map(map_params, px, py, fx, fy, tau, diag):  # pragma: no cover
    """tau_i = (p_tip - p_i) x F, the columns of eq. (6) (`JacobianTransposeMap`)."""
    n = tau.shape[0]
    for i in range(n):
        tau[i] = (px[n] - px[i]) * fy - (py[n] - py[i]) * fx


@numba.njit(cache=True, inline="always")
def null_space_posture(target, px, py, q, qd, stiffness, damping, tau):  # pragma: no cover
    """tau += (I - J^T J^{+T}) (-Kn (q - q0) - Dn q') (`vlctrl.control.null_space`).

    ``target`` is the posture q0 [rad], ``(N,)``.
    """
    n = tau.shape[0]
    # J = [[-(py_N - py_i)], [px_N - px_i]]; J J^T = [[a, b], [b, c]]; J w
    a = b = c = jwx = jwy = 0.0
    for i in range(n):
        jx = -(py[n] - py[i])
        jy = px[n] - px[i]
        w = -stiffness * (q[i] - target[i]) - damping * qd[i]
        a += jx * jx
        b += jx * jy
        c += jy * jy
        jwx += jx * w
        jwy += jy * w
    det = a * c - b * b
    tip_x = (c * jwx - b * jwy) / det  # (J J^T)^-1 J w = (J^+)^T w
    tip_y = (a * jwy - b * jwx) / det
    for i in range(n):
        jx = -(py[n] - py[i])
        jy = px[n] - px[i]
        w = -stiffness * (q[i] - target[i]) - damping * qd[i]
        tau[i] += w - (jx * tip_x + jy * tip_y)


@numba.njit(cache=True, inline="always")
def tip_pi_step(law, v_ref, seen, links, out, diag_size, torque_map):  # pragma: no cover
    """One control step of a tip-PI controller (layouts in the module docstring).

    ``law`` = (params, state) and ``out`` = (tau, diag, z, rate, tip), the
    addresses of `vlctrl.control.law`'s signature; ``torque_map`` the map's
    kernel. Advances the integral state by ``step * e`` (0 for a PI whose
    integral MuJoCo integrates, which it takes from ``z`` first).
    """
    n = links
    tau_address, diag_address, z_address, rate_address, tip_address = out
    map_size = int(floats(law[0], 1)[0])
    params = floats(law[0], PARAMS_HEADER + 2 * n + map_size)
    state = floats(law[1], STATE_HEADER + 2 * (n + 1))
    q = floats(seen, n)
    qd = floats(seen + 8 * n, n)
    tau = floats(tau_address, n)
    direct, integral_gain, step = params[1], params[2], params[3]
    stiffness, damping = params[4], params[5]
    if z_address != 0:
        z = floats(z_address, 2)
        state[0] = z[0]
        state[1] = z[1]
    px = floats(law[1] + 8 * STATE_HEADER, n + 1)  # views without a reference count
    py = floats(law[1] + 8 * (STATE_HEADER + n + 1), n + 1)
    px[0] = 0.0  # joint positions p_0 .. p_N, eq. (2)
    py[0] = 0.0
    angle = 0.0
    rate = 0.0
    vx = 0.0
    vy = 0.0
    for i in range(n):
        length = params[PARAMS_HEADER + i]
        angle += q[i]
        rate += qd[i]
        c, s = np.cos(angle), np.sin(angle)
        px[i + 1] = px[i] + length * c
        py[i + 1] = py[i] + length * s
        vx -= length * s * rate  # tip velocity, eq. (6)
        vy += length * c * rate
    # PI on the tip-velocity error (Fig. 8): F = d e + g x, then x += step e
    reference = floats(v_ref, 2)
    ex = reference[0] - vx
    ey = reference[1] - vy
    fx = direct * ex + integral_gain * state[0]
    fy = direct * ey + integral_gain * state[1]
    diag = floats(diag_address, diag_size)
    if diag_size >= 4:
        diag[0] = fx
        diag[1] = fy
        diag[2] = state[0]
        diag[3] = state[1]
    state[2] = ex
    state[3] = ey
    state[0] += step * ex
    state[1] += step * ey
    map_params = floats(law[0] + 8 * (PARAMS_HEADER + 2 * n), map_size)
    map_diag = floats(diag_address + 32, diag_size - 4 if diag_size >= 4 else 0)
    torque_map(map_params, px, py, fx, fy, tau, map_diag)
    if stiffness != 0.0 or damping != 0.0:
        target = floats(law[0] + 8 * (PARAMS_HEADER + n), n)
        null_space_posture(target, px, py, q, qd, stiffness, damping, tau)
    if rate_address != 0:
        z_rate = floats(rate_address, 2)  # the integrators' z' = the tip-velocity error
        z_rate[0] = ex
        z_rate[1] = ey
    if tip_address != 0:
        tip = floats(tip_address, 2)
        tip[0] = px[n]
        tip[1] = py[n]


# Before the laws below are compiled or loaded from the cache (a cfunc compiles when defined).
drop_stale_cache(
    cast(Any, tip_pi_step)._cache._cache_path,
    __file__,
    ("vlctrl.control.kernels", "vlctrl.control.tip_pi", "vlctrl.control.pointers"),
)


@numba.cfunc(LAW_SIGNATURE, cache=True, nogil=True)
def virtual_link_law(params, state, v_ref, seen, links, tau, diag, diag_size, z, rate, tip):
    """The tip-PI law with `virtual_link_map` (`vlctrl.controller.VirtualLinkMap`)."""
    out = (tau, diag, z, rate, tip)  # pragma: no cover - compiled
    tip_pi_step((params, state), v_ref, seen, links, out, diag_size, virtual_link_map)


@numba.cfunc(LAW_SIGNATURE, cache=True, nogil=True)
def jacobian_transpose_law(params, state, v_ref, seen, links, tau, diag, diag_size, z, rate, tip):
    """The tip-PI law with `jacobian_transpose_map` (`JacobianTransposeMap`)."""
    out = (tau, diag, z, rate, tip)  # pragma: no cover - compiled
    tip_pi_step((params, state), v_ref, seen, links, out, diag_size, jacobian_transpose_map)


@cache
def tip_pi_law_for(torque_map: Callable[..., None]) -> Any:
    """The tip-PI law for a map kernel defined elsewhere, as a cfunc (compiled once a process).

    numba cannot cache a cfunc made at run time on disk (its cache keys on the
    function object); a map that should not compile in every process defines
    its law at module level, as `virtual_link_law` is defined here.
    """

    def law(params, state, v_ref, seen, links, tau, diag, diag_size, z, rate, tip):
        out = (tau, diag, z, rate, tip)  # pragma: no cover - compiled
        tip_pi_step((params, state), v_ref, seen, links, out, diag_size, torque_map)

    return numba.cfunc(LAW_SIGNATURE, nogil=True)(law)
