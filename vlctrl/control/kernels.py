"""Scalar, numba-compiled twins of the tip-PI control laws, for the compiled loop.

`vlctrl.controller` holds the readable, batched numpy laws; these are the same
equations written out for one arm so that `vlctrl.sim.compiled` can run them
between MuJoCo steps without returning to Python. tests/test_compiled.py
holds each to its numpy twin on random states.

One law covers the controllers that share the paper's PI on tip-velocity
error and differ only in how the tip effort F becomes joint torques:

- ``VIRTUAL_LINK_MAP``: tau = S^T J_v^T F through the virtual 2-link arm (eq. 18);
- ``JACOBIAN_TRANSPOSE_MAP``: tau = J^T F through the real arm's Jacobian (eq. 6).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "JACOBIAN_TRANSPOSE_MAP",
    "TIP_PI_DIAGNOSTICS",
    "VIRTUAL_LINK_MAP",
    "tip_pi_law",
    "tip_pi_scratch_size",
]

VIRTUAL_LINK_MAP = 0.0
JACOBIAN_TRANSPOSE_MAP = 1.0

# Layout of the diagnostics row each step writes: name and width.
TIP_PI_DIAGNOSTICS = (("force", 2), ("integral", 2), ("virtual_lengths", 2), ("virtual_angles", 2))


def tip_pi_scratch_size(links: int) -> int:
    """Length of the state vector `tip_pi_law` needs: the integral, then joint-position scratch."""
    return 2 + 2 * (links + 1)


@numba.njit(cache=True)
def tip_pi_law(params, state, v_ref, q, qd, tau, diag):
    """One control step: PI on tip-velocity error, then the torque map ``params[0]`` names.

    params = [map, split, d, g, dt, L_1..L_N] (d, g, dt: the discrete PI of
    `vlctrl.control.pi`); state = [integral_x, integral_y, scratch...] (mutated);
    v_ref = reference tip velocity [m/s]; q, qd = joint state; tau = torques
    out [N*m]; diag = F, the integral before this step, the virtual lengths
    and angles.
    """
    torque_map = params[0]
    split = int(params[1])
    direct, integral_gain, dt = params[2], params[3], params[4]
    lengths = params[5:]
    n = lengths.shape[0]
    px = state[2 : 3 + n]  # joint positions p_0 (base) .. p_N (tip), eq. (2)
    py = state[3 + n : 4 + 2 * n]
    px[0] = 0.0
    py[0] = 0.0
    angle = 0.0
    rate = 0.0
    vx = 0.0
    vy = 0.0
    for i in range(n):
        angle += q[i]
        rate += qd[i]
        c, s = np.cos(angle), np.sin(angle)
        px[i + 1] = px[i] + lengths[i] * c
        py[i + 1] = py[i] + lengths[i] * s
        vx -= lengths[i] * s * rate  # tip velocity, eq. (6)
        vy += lengths[i] * c * rate
    # PI on the tip-velocity error (Fig. 8), Tustin: F = d e + g x, then x += dt e
    ex = v_ref[0] - vx
    ey = v_ref[1] - vy
    fx = direct * ex + integral_gain * state[0]
    fy = direct * ey + integral_gain * state[1]
    diag[0] = fx
    diag[1] = fy
    diag[2] = state[0]
    diag[3] = state[1]
    state[0] += dt * ex
    state[1] += dt * ey
    # The virtual 2-link arm: link 1 spans real links 1..split, link 2 the rest (Steps I-IV).
    w1x, w1y = px[split], py[split]
    w2x, w2y = px[n] - px[split], py[n] - py[split]
    l1 = np.sqrt(w1x * w1x + w1y * w1y)
    lv = np.sqrt(w2x * w2x + w2y * w2y)
    phi1 = np.arctan2(w1y, w1x)
    phi2 = np.arctan2(w2y, w2x) - phi1
    diag[4] = l1
    diag[5] = lv
    diag[6] = phi1
    diag[7] = phi2
    if torque_map == JACOBIAN_TRANSPOSE_MAP:
        for i in range(n):  # tau_i = (p_tip - p_i) x F, the columns of eq. (6)
            tau[i] = (px[n] - px[i]) * fy - (py[n] - py[i]) * fx
        return
    # Eq. (18) and tau_v = J_v^T F
    mu13 = -l1 * np.sin(phi1) - lv * np.sin(phi1 + phi2)
    mu14 = l1 * np.cos(phi1) + lv * np.cos(phi1 + phi2)
    mu15 = -l1 * np.sin(phi1)
    mu16 = l1 * np.cos(phi1)
    tau_v1 = mu13 * fx + mu14 * fy
    tau_v2 = (mu13 - mu15) * fx + (mu14 - mu16) * fy
    # Chain rule of the virtual angles (controller.virtual_angle_jacobian), lengths held constant
    for i in range(n):
        if i == 0:
            rate1 = 1.0
        elif i < split:
            rate1 = (w1x * (px[split] - px[i]) + w1y * (py[split] - py[i])) / (l1 * l1)
        else:
            rate1 = 0.0
        if i <= split:
            rate2 = 1.0
        else:
            rate2 = (w2x * (px[n] - px[i]) + w2y * (py[n] - py[i])) / (lv * lv)
        tau[i] = rate1 * tau_v1 + (rate2 - rate1) * tau_v2
