r"""Pseudoinverses and the null-space posture term, for redundant arms.

A planar arm of N > 2 links has N - 2 joint motions that leave the tip where it
is (its self-motion). These pure functions broadcast over leading batch axes:
``q`` is ``(..., N)``, a tip Jacobian ``(..., 2, N)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Posture", "damped_inverse", "null_space_posture_torque"]

FloatArray = NDArray[np.float64]


def damped_inverse(jacobian: ArrayLike, damping: float = 0.0) -> FloatArray:
    r"""J^T (J J^T + lambda^2 I)^-1 [rad/m], ``(..., N, 2)``; the pseudoinverse J^+ for lambda = 0.

    Args:
        jacobian: Tip Jacobian J [m/rad], ``(..., 2, N)``.
        damping: lambda [m].
    """
    jac = np.asarray(jacobian, dtype=float)
    transpose = jac.swapaxes(-1, -2)
    gram = jac @ transpose
    if damping:
        gram = gram + damping**2 * np.eye(2)
    return transpose @ np.linalg.inv(gram)


@dataclass(frozen=True)
class Posture:
    """A joint-space posture term: stiffness towards ``target`` and damping, in the null space.

    Attributes:
        stiffness: [N m/rad] (for torque-level controllers) or [1/s] (velocity level).
        damping: [N m s/rad]; torque level only.
        target: Joint angles held [rad], ``(N,)``: the initial configuration.
    """

    stiffness: float
    damping: float
    target: FloatArray

    @property
    def active(self) -> bool:
        """Whether the term does anything."""
        return self.stiffness != 0.0 or self.damping != 0.0


def null_space_posture_torque(
    jacobian: FloatArray, q: FloatArray, qd: FloatArray, posture: Posture
) -> FloatArray:
    r"""(I - J^T J^{+T}) (-k (q - q0) - d q') [N m], ``(..., N)``.

    The projection removes the part of the posture torque that a static tip
    force would balance, (J^+)^T tau = 0, so the term acts on the arm's
    self-motion (the redundant direction) and not, statically, on the tip.
    """
    wanted = -posture.stiffness * (q - posture.target) - posture.damping * qd
    pinv = damped_inverse(jacobian)  # (..., N, 2)
    tip_part = (wanted[..., None, :] @ pinv)[..., 0, :]  # (J^+)^T tau, (..., 2)
    return wanted - (tip_part[..., None, :] @ jacobian)[..., 0, :]
