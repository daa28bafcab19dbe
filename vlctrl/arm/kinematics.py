"""Forward kinematics of a planar serial chain of hinge joints (pure functions).

Conventions, shared by every module: link i has length ``lengths[i]`` [m];
joint angle ``q[i]`` [rad] is measured from link i-1's direction (from the base
x axis for i = 0), counter-clockwise positive; the arm moves in the x-y plane.
All functions broadcast over leading batch axes: ``q`` is ``(..., N)``.

These are eq. (2) and eq. (6) of Sutar et al. (2013) generalised to N links.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "absolute_angles",
    "joint_positions",
    "reach",
    "tip_jacobian",
    "tip_position",
    "tip_velocity",
]

FloatArray = NDArray[np.float64]


def absolute_angles(q: ArrayLike) -> FloatArray:
    """Cumulative link angles theta_1, theta_1+theta_2, ... [rad], shape ``(..., N)``."""
    return np.asarray(q, dtype=float).cumsum(axis=-1)


def joint_positions(lengths: ArrayLike, q: ArrayLike) -> FloatArray:
    """Positions of joints 1..N and of the tip [m], shape ``(..., N+1, 2)``.

    Row 0 is the base (the origin), row N is the tip.
    """
    lengths_ = np.asarray(lengths, dtype=float)
    phi = absolute_angles(q)
    shape = np.broadcast_shapes(lengths_.shape, phi.shape)
    p = np.zeros((*shape[:-1], shape[-1] + 1, 2))
    (lengths_ * np.cos(phi)).cumsum(axis=-1, out=p[..., 1:, 0])
    (lengths_ * np.sin(phi)).cumsum(axis=-1, out=p[..., 1:, 1])
    return p


def tip_position(lengths: ArrayLike, q: ArrayLike) -> FloatArray:
    """Tip position [m], shape ``(..., 2)`` (eq. 2, last column).

    The links' terms are summed in order, base to tip (a running sum, whatever
    N), as the compiled law sums them (`vlctrl.control.kernels.tip_pi_step`): a
    batch's scores use the tips its compiled loop records, and a single run's
    the tips computed here, to the same bits.
    """
    lengths_ = np.asarray(lengths, dtype=float)
    phi = absolute_angles(q)
    return np.stack(
        [
            (lengths_ * np.cos(phi)).cumsum(axis=-1)[..., -1],
            (lengths_ * np.sin(phi)).cumsum(axis=-1)[..., -1],
        ],
        axis=-1,
    )


def tip_jacobian(lengths: ArrayLike, q: ArrayLike) -> FloatArray:
    """Tip Jacobian d(tip)/dq [m/rad], shape ``(..., 2, N)`` (the moduli of eq. 6).

    Column i is the tip velocity per unit rate of joint i: the vector from
    joint i to the tip, turned by +90 degrees.
    """
    p = joint_positions(lengths, q)
    lever = p[..., -1:, :] - p[..., :-1, :]  # (..., N, 2) joint i -> tip
    return np.stack([-lever[..., 1], lever[..., 0]], axis=-2)


def tip_velocity(lengths: ArrayLike, q: ArrayLike, qd: ArrayLike) -> FloatArray:
    """Tip velocity [m/s], shape ``(..., 2)`` (eq. 6).

    The tip Jacobian times qd, summed link by link: link i, at absolute angle
    phi_i, turns at the absolute rate phi_i' = theta_1' + ... + theta_i' and
    moves the tip by L_i phi_i' (-sin phi_i, cos phi_i).
    """
    lengths_ = np.asarray(lengths, dtype=float)
    phi = absolute_angles(q)
    sweep = lengths_ * absolute_angles(qd)  # L_i phi_i'
    velocity = np.empty((*np.broadcast_shapes(sweep.shape, phi.shape)[:-1], 2))
    velocity[..., 0] = -(sweep * np.sin(phi)).sum(axis=-1)
    velocity[..., 1] = (sweep * np.cos(phi)).sum(axis=-1)
    return velocity


def reach(lengths: ArrayLike) -> tuple[float, float]:
    """Inner and outer radius of the workspace annulus [m].

    The outer radius is the sum of the lengths; the inner one is zero unless one
    link is longer than all the others together.
    """
    lengths_ = np.asarray(lengths, dtype=float)
    outer = float(lengths_.sum())
    inner = max(0.0, float(2.0 * lengths_.max() - outer))
    return inner, outer
