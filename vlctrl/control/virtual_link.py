r"""The maths of the virtual-link controller of Sutar et al. (2013), Section IV, N >= 2 links.

`vlctrl.controller` is the paper's controller and the documented home of these
names (it re-exports them); they live here, in `vlctrl.control`, so that the
control package never imports `vlctrl.controller` (the import graph runs one way).

What the method does, step by step (the folding of Steps I-IV, eqs. 7-15; the
virtual arm's Jacobian transpose, eq. 18; the chain rule back to the real joints),
is told in `vlctrl.controller`'s docstring. Every function here is pure and broadcasts
over leading batch axes.
"""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlctrl.arm.kinematics import joint_positions
from vlctrl.control.tip_pi import TorqueMap
from vlctrl.errors import ConfigError

__all__ = [
    "VirtualArm",
    "VirtualLinkMap",
    "fold_links",
    "reduce_chain",
    "virtual_angle_jacobian",
    "virtual_jacobian",
    "virtual_link_torques",
]

FloatArray = NDArray[np.float64]


class VirtualArm(NamedTuple):
    """The equivalent 2-link arm: link lengths [m] and joint angles [rad].

    ``angles[0]`` is measured from the base x axis, ``angles[1]`` from the
    first link's direction.
    """

    lengths: tuple[float, float]
    angles: tuple[float, float]


def fold_links(lengths: ArrayLike, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
    r"""Fold a run of links into one virtual link (Section IV, Steps I-III).

    Starting from the most distal pair, the last link (or virtual link) of
    length L_v at angle alpha from its predecessor of length L is replaced by
    one link of length

        L_v' = sqrt(L^2 + L_v^2 + 2 L L_v cos(alpha))        (eqs. 8, 10, 12, 14)

    making the angle zeta = atan2(L_v sin(alpha), L + L_v cos(alpha)) with L
    (eqs. 7, 9, 11, 15: zeta is one angle of the triangle, zeta = alpha/2 only
    when L = L_v). The new link's angle from the run's parent is then
    q_prev + zeta. atan2 keeps the triangle's angle right for obtuse and
    reflex configurations.

    Args:
        lengths: Link lengths of the run [m], shape ``(M,)``.
        q: Joint angles of the run [rad], ``(..., M)``; ``q[..., 0]`` is the
            first link's angle from the run's parent direction.

    Returns:
        ``(length, angle)``: the virtual link's length [m] and its angle from
        the parent direction [rad], each of shape ``q.shape[:-1]``.
    """
    lengths_ = np.asarray(lengths, dtype=float)
    q_ = np.asarray(q, dtype=float)
    length = np.broadcast_to(lengths_[-1], q_.shape[:-1]).astype(float)
    alpha = q_[..., -1]
    for i in range(lengths_.shape[0] - 2, -1, -1):
        proximal = lengths_[i]
        zeta = np.arctan2(length * np.sin(alpha), proximal + length * np.cos(alpha))
        length = np.sqrt(proximal**2 + length**2 + 2.0 * proximal * length * np.cos(alpha))
        alpha = q_[..., i] + zeta
    return length, alpha


def _check_split(links: int, split: int) -> None:
    if links < 2:
        raise ConfigError(f"the virtual-link reduction needs at least 2 links, got {links}")
    if not 1 <= split <= links - 1:
        raise ConfigError(f"split must be in 1..{links - 1} for {links} links, got {split}")


def _reduce_arrays(lengths: FloatArray, q: FloatArray, split: int) -> tuple[FloatArray, FloatArray]:
    """Batched reduction: virtual lengths and angles, each ``(..., 2)``."""
    first_length, first_angle = fold_links(lengths[:split], q[..., :split])
    second_length, second_from_link_k = fold_links(lengths[split:], q[..., split:])
    # The second run's angle is measured from real link `split`; refer it to the first virtual link.
    second_angle = np.sum(q[..., :split], axis=-1) + second_from_link_k - first_angle
    return (
        np.stack([first_length, second_length], axis=-1),
        np.stack([first_angle, second_angle], axis=-1),
    )


def reduce_chain(lengths: ArrayLike, q: ArrayLike, split: int = 1) -> VirtualArm:
    """Reduce an N-link chain to its equivalent 2-link arm (Section IV, Steps I-IV).

    Args:
        lengths: Link lengths [m], ``(N,)``, N >= 2.
        q: Joint angles [rad], ``(N,)``.
        split: Real links in the first of the two links: 1 gives one real and
            one virtual link (the paper's reduction), k > 1 two virtual links
            made of links 1..k and k+1..N.

    Returns:
        The virtual arm, whose tip is the real tip.
    """
    lengths_ = np.asarray(lengths, dtype=float)
    q_ = np.asarray(q, dtype=float)
    if lengths_.ndim != 1 or q_.shape != lengths_.shape:
        raise ConfigError(f"lengths and q must both be (N,), got {lengths_.shape} and {q_.shape}")
    if not np.all(np.isfinite(lengths_) & (lengths_ > 0)):
        raise ConfigError(f"lengths must be positive and finite, got {lengths_.tolist()}")
    if not np.all(np.isfinite(q_)):
        raise ConfigError(f"joint angles must be finite, got {q_.tolist()}")
    _check_split(lengths_.shape[0], split)
    virtual_lengths, virtual_angles = _reduce_arrays(lengths_, q_, split)
    return VirtualArm(
        lengths=(float(virtual_lengths[0]), float(virtual_lengths[1])),
        angles=(float(virtual_angles[0]), float(virtual_angles[1])),
    )


def virtual_jacobian(virtual_lengths: ArrayLike, virtual_angles: ArrayLike) -> FloatArray:
    r"""Jacobian of the virtual 2-link arm's tip [m/rad], ``(..., 2, 2)`` (eqs. 17-18).

    With phi1, phi2 the virtual joint angles (phi2 = theta2 + zeta1 for three
    links) and L1, Lv the two lengths:

        mu13 = -L1 sin(phi1) - Lv sin(phi1 + phi2)     mu15 = -L1 sin(phi1)
        mu14 =  L1 cos(phi1) + Lv cos(phi1 + phi2)     mu16 =  L1 cos(phi1)

    Eq. (17) is X' = mu13 phi1' + (mu13 - mu15) phi2' (Y' likewise with mu14, mu16),
    so the Jacobian is [[mu13, mu13 - mu15], [mu14, mu14 - mu16]].
    """
    lv = np.asarray(virtual_lengths, dtype=float)
    ang = np.asarray(virtual_angles, dtype=float)
    l1, l2 = lv[..., 0], lv[..., 1]
    phi1 = ang[..., 0]
    phi12 = phi1 + ang[..., 1]
    mu13 = -l1 * np.sin(phi1) - l2 * np.sin(phi12)
    mu14 = l1 * np.cos(phi1) + l2 * np.cos(phi12)
    mu15 = -l1 * np.sin(phi1)
    mu16 = l1 * np.cos(phi1)
    jacobian = np.empty((*phi1.shape, 2, 2))
    jacobian[..., 0, 0], jacobian[..., 0, 1] = mu13, mu13 - mu15
    jacobian[..., 1, 0], jacobian[..., 1, 1] = mu14, mu14 - mu16
    return jacobian


def _angle_rates(p: FloatArray, split: int) -> FloatArray:
    """`virtual_angle_jacobian` from the joint positions ``p`` (``(..., N+1, 2)``)."""
    n = p.shape[-2] - 1

    def run_rates(start: int, stop: int) -> FloatArray:
        # joints are 0-based; the run is links start..stop-1, from p[start] to p[stop]
        rates = np.zeros((*p.shape[:-2], n))
        rates[..., : start + 1] = 1.0  # joints at or before the run turn it rigidly
        if stop > start + 1:  # joints inside it turn it by w . lever / |w|^2
            w = p[..., stop : stop + 1, :] - p[..., start : start + 1, :]  # (..., 1, 2)
            lever = p[..., stop : stop + 1, :] - p[..., start + 1 : stop, :]
            rates[..., start + 1 : stop] = (lever * w).sum(axis=-1) / (w * w).sum(axis=-1)
        return rates

    psi1 = run_rates(0, split)
    psi2 = run_rates(split, n)
    chain = np.empty((*psi1.shape[:-1], 2, n))
    chain[..., 0, :] = psi1  # phi1 = psi1
    chain[..., 1, :] = psi2 - psi1  # phi2 = psi2 - psi1
    return chain


def virtual_angle_jacobian(lengths: ArrayLike, q: ArrayLike, split: int = 1) -> FloatArray:
    r"""d(phi1, phi2)/d(theta) [-], ``(..., 2, N)``: the chain rule of the virtual joint angles.

    A virtual link spanning real links a..b points along w = p_{b+1} - p_a.
    Its absolute angle psi changes at rate 1 with every joint at or before
    joint a, at rate w . (p_{b+1} - p_i) / |w|^2 with joint i inside the run
    (the fold's zeta turning), and not at all with later joints; only the
    angles enter, each virtual length being held constant as in the paper.
    phi1 = psi1 and phi2 = psi2 - psi1. For three equal links this is
    [[1, 0, 0], [0, 1, 0.5]]: phi2 = theta2 + theta3/2 (eq. 15).
    """
    lengths_ = np.asarray(lengths, dtype=float)
    _check_split(lengths_.shape[0], split)
    return _angle_rates(joint_positions(lengths_, q), split)


def _chord_arm(p: FloatArray, split: int) -> tuple[FloatArray, FloatArray]:
    """The virtual arm's lengths and angles, each ``(..., 2)``, from the joint positions.

    A folded run of links is the chord from its first joint to its end (the
    L_v' and zeta of `fold_links` give exactly that chord's length and
    direction), so the torque map, which needs the joint positions anyway,
    reads the virtual arm off them rather than folding link by link.
    """
    n = p.shape[-2] - 1
    starts = p[..., 0 : split + 1 : split, :]  # p_0 and p_split, (..., 2, 2)
    ends = p[..., split :: n - split, :]  # p_split and p_N (the tip)
    chords = ends - starts
    lengths = np.hypot(chords[..., 0], chords[..., 1])
    angles = np.arctan2(chords[..., 1], chords[..., 0])  # absolute: psi1, psi2
    angles[..., 1] -= angles[..., 0]  # phi2 = psi2 - psi1
    return lengths, angles


def virtual_link_torques(
    lengths: ArrayLike, q: ArrayLike, force: ArrayLike, split: int = 1
) -> FloatArray:
    r"""Joint torques [N*m], ``(..., N)``, for a tip effort ``force`` [N], ``(..., 2)``.

    tau = S^T J_v^T F: J_v the virtual arm's Jacobian (eq. 18), S the chain
    rule of the virtual joint angles (`virtual_angle_jacobian`).
    """
    lengths_ = np.asarray(lengths, dtype=float)
    _check_split(lengths_.shape[0], split)
    p = joint_positions(lengths_, q)
    jv = virtual_jacobian(*_chord_arm(p, split))
    f = np.asarray(force, dtype=float)
    virtual_torques = jv[..., 0, :] * f[..., 0, None] + jv[..., 1, :] * f[..., 1, None]  # J_v^T F
    chain = _angle_rates(p, split)
    return (
        chain[..., 0, :] * virtual_torques[..., 0, None]
        + chain[..., 1, :] * virtual_torques[..., 1, None]
    )


# ---------------------------------------------------------------------------
# The paper's controller: the tip PI of Fig. 8 with the virtual-link map


class VirtualLinkMap(TorqueMap):
    r"""The paper's torque map, tau = S^T J_v^T F, through the virtual 2-link arm.

    J_v is the virtual arm's Jacobian (the moduli mu13-mu16 of eq. 18,
    `virtual_jacobian`) and S the chain rule of the virtual joint angles
    (`virtual_angle_jacobian`), each virtual link's length held constant as
    in eq. (17). Its compiled twin is `vlctrl.control.kernels.virtual_link_map`, run
    by the law `vlctrl.control.kernels.virtual_link_law`.

    Args:
        lengths: Real link lengths [m], ``(N,)``.
        split: Real links in the first of the two links (see `reduce_chain`).
    """

    name: ClassVar[str] = "virtual-link"
    kernel: ClassVar[object] = "vlctrl.control.kernels:virtual_link_law"
    diagnostic_sizes: ClassVar[tuple[tuple[str, int], ...]] = (
        ("virtual_lengths", 2),
        ("virtual_angles", 2),
    )

    def __init__(self, lengths: ArrayLike, split: int = 1) -> None:
        super().__init__(lengths)
        _check_split(self.lengths.shape[0], split)
        self._split = split

    @property
    def split(self) -> int:
        return self._split

    def kernel_params(self) -> FloatArray:
        """[split], what `vlctrl.control.kernels.virtual_link_map` reads."""
        return np.array([float(self._split)])

    def torques(self, q: ArrayLike, force: ArrayLike) -> FloatArray:
        return virtual_link_torques(self.lengths, q, force, self._split)

    def diagnostics(self, q: ArrayLike) -> dict[str, FloatArray]:
        """The virtual arm by the paper's fold (eqs. 7-15): its two lengths [m] and angles [rad]."""
        virtual_lengths, virtual_angles = _reduce_arrays(
            self.lengths, np.asarray(q, dtype=float), self._split
        )
        return {"virtual_lengths": virtual_lengths, "virtual_angles": virtual_angles}

    def parameters(self) -> dict[str, Any]:
        return {"split": self._split}
