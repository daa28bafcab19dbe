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
    return np.cumsum(np.asarray(q, dtype=float), axis=-1)


def joint_positions(lengths: ArrayLike, q: ArrayLike) -> FloatArray:
    """Positions of joints 1..N and of the tip [m], shape ``(..., N+1, 2)``.

    Row 0 is the base (the origin), row N is the tip.
    """
    lengths_ = np.asarray(lengths, dtype=float)
    phi = absolute_angles(q)
    steps = np.stack([lengths_ * np.cos(phi), lengths_ * np.sin(phi)], axis=-1)
    zero = np.zeros((*steps.shape[:-2], 1, 2))
    return np.concatenate([zero, np.cumsum(steps, axis=-2)], axis=-2)


def tip_position(lengths: ArrayLike, q: ArrayLike) -> FloatArray:
    """Tip position [m], shape ``(..., 2)`` (eq. 2, last column)."""
    lengths_ = np.asarray(lengths, dtype=float)
    phi = absolute_angles(q)
    return np.stack(
        [np.sum(lengths_ * np.cos(phi), axis=-1), np.sum(lengths_ * np.sin(phi), axis=-1)],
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
    """Tip velocity [m/s], shape ``(..., 2)`` (eq. 6)."""
    jac = tip_jacobian(lengths, q)
    return np.einsum("...ij,...j->...i", jac, np.asarray(qd, dtype=float))


def reach(lengths: ArrayLike) -> tuple[float, float]:
    """Inner and outer radius of the workspace annulus [m].

    The outer radius is the sum of the lengths; the inner one is zero unless one
    link is longer than all the others together.
    """
    lengths_ = np.asarray(lengths, dtype=float)
    outer = float(lengths_.sum())
    inner = max(0.0, float(2.0 * lengths_.max() - outer))
    return inner, outer
