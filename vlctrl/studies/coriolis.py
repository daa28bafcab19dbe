"""How large the Coriolis and centrifugal torques are against the torque that moves the arm.

The paper's conclusion is a claim about speed: its controller, built on the
arm's kinematics alone, "will behave properly at low speed when Coriolis and
centrifugal/centripetal forces will not be high". This module measures how
high they are, along a reference and along a recorded run:

- `reference_joint_path`: the joint motion that realises a tip reference, with
  minimum-norm joint rates (q' = J^+ (v_ref + k (p_ref - p))), integrated with
  RK4; its joint path does not depend on the speed the reference runs at, only
  its timing does, so its Coriolis torques scale as W^2;
- `coriolis_torques`: C(q, q') q' from MuJoCo (``qfrc_bias`` of the arm with
  gravity off), and `lagrangian_coriolis_torques` the same from the arm's
  Lagrangian by hand (M(q) of point masses at the link midpoints, thin-rod
  inertias and the joint armature; Christoffel symbols of its finite-difference
  derivatives), which shares no dynamics code with MuJoCo;
- `inverse_dynamics_torques`: the torque that makes the arm follow a joint path,
  M q'' + C q' + D q' (MuJoCo's ``mj_inverse``): what any controller that
  tracks the reference must apply;
- `coriolis_share`: RMS over a window of |C q'| against RMS of |tau| (norms over
  the joints), and `speed_at_share`, the speed where that reaches a given share.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlctrl.arm.kinematics import absolute_angles
from vlctrl.arm.model import build_model
from vlctrl.references.trajectories import Trajectory
from vlctrl.scenario.specs import ArmParams

__all__ = [
    "IK_GAIN",
    "LAGRANGIAN_SAMPLES",
    "PHASE_STEP",
    "JointPath",
    "SpeedPoint",
    "coriolis_share",
    "coriolis_torques",
    "inverse_dynamics_torques",
    "lagrangian_coriolis_torques",
    "mass_matrix",
    "reference_joint_path",
    "reference_point",
    "run_share",
    "speed_at_share",
]

FloatArray = NDArray[np.float64]

IK_GAIN = 10.0  # [1/rad] the joint path's position correction, per radian of the reference
PHASE_STEP = 0.05  # [rad] of the reference's base rate between samples of its joint path


@dataclass(frozen=True)
class JointPath:
    """A joint motion sampled every ``dt``.

    Attributes:
        t: Times [s], ``(K,)``.
        q: Joint angles [rad], ``(K, N)``.
        qd: Joint rates [rad/s], ``(K, N)``.
        qdd: Joint accelerations [rad/s^2], ``(K, N)`` (central differences of ``qd``).
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray


def _min_norm_rates(
    lengths: Sequence[float], q: Sequence[float], t: float, reference: Trajectory, gain: float
) -> list[float]:
    """J^+ (v_ref + k (p_ref - p)) of the 2 x N tip Jacobian, in plain floats (run per step)."""
    n = len(lengths)
    phi, xs, ys = 0.0, [0.0] * (n + 1), [0.0] * (n + 1)
    for i in range(n):
        phi += q[i]
        xs[i + 1] = xs[i] + lengths[i] * math.cos(phi)
        ys[i + 1] = ys[i] + lengths[i] * math.sin(phi)
    # column i of J: the lever from joint i to the tip, turned by +90 degrees
    jx = [-(ys[n] - ys[i]) for i in range(n)]
    jy = [xs[n] - xs[i] for i in range(n)]
    velocity = reference.velocity(t).reshape(2)
    position = reference.position(t).reshape(2)
    vx = float(velocity[0]) + gain * (float(position[0]) - xs[n])
    vy = float(velocity[1]) + gain * (float(position[1]) - ys[n])
    a = sum(v * v for v in jx)
    b = sum(u * v for u, v in zip(jx, jy, strict=True))
    d = sum(v * v for v in jy)
    det = a * d - b * b
    lx, ly = (d * vx - b * vy) / det, (a * vy - b * vx) / det  # (J J^T)^-1 v
    return [jx[i] * lx + jy[i] * ly for i in range(n)]


def reference_joint_path(
    arm: ArmParams, reference: Trajectory, duration: float, speed: float
) -> JointPath:
    """The joint motion that follows ``reference`` from the arm's initial angles.

    Minimum-norm joint rates q' = J^+ (v_ref + k (p_ref - p(q))), integrated
    by RK4 over ``duration`` [s], every `PHASE_STEP` / ``speed`` seconds, with
    k = `IK_GAIN` x ``speed`` [1/s]: ``speed`` [rad/s] is the reference's base
    rate, so both are fixed per radian of the reference and the joint path
    (its angles as functions of the reference's phase) is the same whatever
    the speed. The redundancy is resolved by the pseudo-inverse (no
    self-motion); the tip stays on the reference to the integrator's error.
    """
    lengths = list(arm.lengths)
    dt = PHASE_STEP / speed
    gain = IK_GAIN * speed
    steps = round(duration / dt)
    t = np.arange(steps + 1) * dt
    q = np.empty((steps + 1, arm.links))
    qd = np.empty_like(q)
    state = list(arm.initial_angles)

    def rates(time: float, angles: Sequence[float]) -> list[float]:
        return _min_norm_rates(lengths, angles, time, reference, gain)

    def moved(by: float, slope: Sequence[float]) -> list[float]:
        return [x + by * v for x, v in zip(state, slope, strict=True)]

    for k in range(steps + 1):
        tk = float(t[k])
        q[k] = state
        k1 = rates(tk, state)
        qd[k] = k1
        if k == steps:
            break
        k2 = rates(tk + dt / 2, moved(dt / 2, k1))
        k3 = rates(tk + dt / 2, moved(dt / 2, k2))
        k4 = rates(tk + dt, moved(dt, k3))
        state = moved(
            dt / 6, [a + 2 * b + 2 * c + d for a, b, c, d in zip(k1, k2, k3, k4, strict=True)]
        )
    qdd = np.asarray(np.gradient(qd, dt, axis=0), dtype=float)
    return JointPath(t.astype(float), q, qd, qdd)


def _gravity_free_model(arm: ArmParams) -> mujoco.MjModel:
    return build_model(replace(arm, gravity=0.0))


def coriolis_torques(arm: ArmParams, q: ArrayLike, qd: ArrayLike) -> FloatArray:
    """C(q, q') q' [N m] at each sample, ``(K, N)``: MuJoCo's ``qfrc_bias`` with gravity off."""
    model = _gravity_free_model(arm)
    data = mujoco.MjData(model)
    q_, qd_ = np.atleast_2d(q), np.atleast_2d(qd)
    out = np.empty_like(q_, dtype=float)
    for k in range(q_.shape[0]):
        data.qpos[:] = q_[k]
        data.qvel[:] = qd_[k]
        mujoco.mj_forward(model, data)
        out[k] = data.qfrc_bias
    return out


def inverse_dynamics_torques(path: JointPath, arm: ArmParams) -> FloatArray:
    """The joint torques [N m] that move the arm along ``path``: M q'' + C q' + D q', ``(K, N)``.

    MuJoCo's ``mj_inverse`` on the arm with gravity off (in the horizontal
    plane gravity does no work anyway): the armature is in M, the joint
    resistance D is the passive force it subtracts.
    """
    model = _gravity_free_model(arm)
    data = mujoco.MjData(model)
    out = np.empty_like(path.q)
    for k in range(path.q.shape[0]):
        data.qpos[:] = path.q[k]
        data.qvel[:] = path.qd[k]
        data.qacc[:] = path.qdd[k]
        mujoco.mj_inverse(model, data)
        out[k] = data.qfrc_inverse
    return out


def mass_matrix(arm: ArmParams, q: ArrayLike) -> FloatArray:
    """M(q) [kg m^2] by hand, ``(..., N, N)``: the arm's kinetic energy is q'^T M q' / 2.

    Link i's mass m_i sits at its midpoint, with the rotational inertia of a
    thin rod about it, m_i L_i^2 / 12; every joint adds its armature on the
    diagonal (the joint inertia acts on the joint's relative rate).
    """
    lengths = np.asarray(arm.lengths, dtype=float)
    masses = np.asarray(arm.masses, dtype=float)
    q_ = np.asarray(q, dtype=float)
    n = arm.links
    phi = absolute_angles(q_)
    normal = np.stack([-np.sin(phi), np.cos(phi)], axis=-1)
    m = np.zeros((*q_.shape[:-1], n, n))
    for i in range(n):
        # CG of link i: sum_{j<i} L_j u_j + L_i/2 u_i; d/d(phi_j) = L_j n_j (or L_i/2 n_i)
        arms = np.zeros((*q_.shape[:-1], n, 2))
        for j in range(i + 1):
            scale = lengths[j] if j < i else 0.5 * lengths[i]
            arms[..., j, :] = scale * normal[..., j, :]
        # phi_j = q_1 + ... + q_j, so d(phi_j)/dq_k = 1 for k <= j
        jv = np.cumsum(arms[..., ::-1, :], axis=-2)[..., ::-1, :]  # (..., N, 2): dCG/dq_k
        jw = (np.arange(n) <= i).astype(float)  # d(phi_i)/dq_k
        m += masses[i] * np.einsum("...ka,...la->...kl", jv, jv)
        m += masses[i] * lengths[i] ** 2 / 12.0 * np.outer(jw, jw)
    m += arm.joint_inertia * np.eye(n)
    return m


def lagrangian_coriolis_torques(
    arm: ArmParams, q: ArrayLike, qd: ArrayLike, step: float = 1e-6
) -> FloatArray:
    """C(q, q') q' [N m] from the Lagrangian by hand, ``(K, N)``.

    c_i = sum_jk Gamma_ijk q'_j q'_k with the Christoffel symbols
    Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2 of `mass_matrix`,
    its derivatives by central differences of ``step`` [rad].
    """
    q_, qd_ = np.atleast_2d(np.asarray(q, dtype=float)), np.atleast_2d(np.asarray(qd, dtype=float))
    n = arm.links
    dm = np.empty((q_.shape[0], n, n, n))  # dm[..., i, j, k] = dM_ij / dq_k
    for k in range(n):
        offset = np.zeros(n)
        offset[k] = step
        dm[..., k] = (mass_matrix(arm, q_ + offset) - mass_matrix(arm, q_ - offset)) / (2 * step)
    gamma = 0.5 * (dm + dm.transpose(0, 1, 3, 2) - dm.transpose(0, 3, 1, 2))
    return np.asarray(np.einsum("sijk,sj,sk->si", gamma, qd_, qd_), dtype=float)


def coriolis_share(
    coriolis: ArrayLike, torque: ArrayLike, t: ArrayLike, window: tuple[float, float]
) -> float:
    """RMS over ``window`` [s] of |C q'| divided by RMS of |tau| (Euclidean norms over joints)."""
    t_ = np.asarray(t, dtype=float)
    inside = (t_ >= window[0]) & (t_ <= window[1])
    c = np.linalg.norm(np.atleast_2d(coriolis)[inside], axis=-1)
    tau = np.linalg.norm(np.atleast_2d(torque)[inside], axis=-1)
    denominator = math.sqrt(float(np.mean(tau**2)))
    return math.sqrt(float(np.mean(c**2))) / denominator if denominator > 0 else math.nan


def speed_at_share(speeds: Sequence[float], shares: Sequence[float], target: float) -> float | None:
    """The speed [rad/s] where the share first reaches ``target``, log-log interpolated.

    None if no sampled share reaches it (the share is below ``target`` at every
    speed of ``speeds``); the first speed if the share already exceeds it there.
    """
    pairs = sorted(zip(speeds, shares, strict=True))
    for (w0, s0), (w1, s1) in itertools.pairwise(pairs):
        if s0 >= target:
            return w0
        if s1 >= target:
            fraction = (math.log(target) - math.log(s0)) / (math.log(s1) - math.log(s0))
            return math.exp(math.log(w0) + fraction * (math.log(w1) - math.log(w0)))
    if pairs and pairs[-1][1] >= target:
        return pairs[-1][0]
    return None


LAGRANGIAN_SAMPLES = 200  # samples of a path on which the hand Lagrangian checks MuJoCo


@dataclass(frozen=True)
class SpeedPoint:
    """The Coriolis and centrifugal torques at one speed, over a metric window.

    Attributes:
        speed_rad_s: The reference's base angular rate [rad/s].
        share: RMS |C q'| / RMS |tau| along the reference's joint path, tau the
            torque that moves the arm along it (`inverse_dynamics_torques`).
        high_speed_share: The same with the joint resistance left out of tau:
            the share's limit as the speed grows (both parts scale as W^2, the
            resistance as W).
        coriolis_rms_nm: RMS |C q'| along the path [N m].
        torque_rms_nm: RMS |tau| along the path [N m].
        peak_torque_nm: Largest |tau| of any joint along the path [N m].
        lagrangian_mismatch: max |C q' by hand - MuJoCo's| / max |MuJoCo's| on
            `LAGRANGIAN_SAMPLES` samples of the path.
        run_shares: Per gain set, RMS |C q'| / RMS |tau| along a closed-loop run
            of the virtual-link controller, tau the torque it applied.
    """

    speed_rad_s: float
    share: float
    high_speed_share: float
    coriolis_rms_nm: float
    torque_rms_nm: float
    peak_torque_nm: float
    lagrangian_mismatch: float
    run_shares: dict[str, float]

    def to_json(self) -> dict[str, object]:
        """Plain values for coriolis.json."""
        return {
            "speed_rad_s": self.speed_rad_s,
            "share": self.share,
            "high_speed_share": self.high_speed_share,
            "coriolis_rms_nm": self.coriolis_rms_nm,
            "torque_rms_nm": self.torque_rms_nm,
            "peak_torque_nm": self.peak_torque_nm,
            "lagrangian_mismatch": self.lagrangian_mismatch,
            "run_shares": dict(self.run_shares),
        }


def _rms_norm(values: FloatArray, inside: NDArray[np.bool_]) -> float:
    return math.sqrt(float(np.mean(np.sum(values[inside] ** 2, axis=-1))))


def reference_point(
    arm: ArmParams, reference: Trajectory, speed: float, window: tuple[float, float]
) -> SpeedPoint:
    """`SpeedPoint` along ``reference`` (running at ``speed`` [rad/s]) over ``window`` [s].

    The joint path (`reference_joint_path`) is sampled every `PHASE_STEP` /
    ``speed`` seconds, so every speed costs the same per radian of the reference.
    """
    path = reference_joint_path(arm, reference, window[1], speed)
    coriolis = coriolis_torques(arm, path.q, path.qd)
    torque = inverse_dynamics_torques(path, arm)
    inside = (path.t >= window[0]) & (path.t <= window[1])
    picks = np.flatnonzero(inside)
    picks = picks[:: max(1, picks.size // LAGRANGIAN_SAMPLES)]
    by_hand = lagrangian_coriolis_torques(arm, path.q[picks], path.qd[picks])
    scale = float(np.max(np.abs(coriolis[picks])))
    mismatch = float(np.max(np.abs(by_hand - coriolis[picks]))) / scale if scale > 0 else 0.0
    inertial = torque - arm.joint_damping * path.qd
    return SpeedPoint(
        speed_rad_s=speed,
        share=coriolis_share(coriolis, torque, path.t, window),
        high_speed_share=coriolis_share(coriolis, inertial, path.t, window),
        coriolis_rms_nm=_rms_norm(coriolis, inside),
        torque_rms_nm=_rms_norm(torque, inside),
        peak_torque_nm=float(np.max(np.abs(torque[inside]))),
        lagrangian_mismatch=mismatch,
        run_shares={},
    )


def run_share(
    arm: ArmParams,
    t: ArrayLike,
    q: ArrayLike,
    qd: ArrayLike,
    tau: ArrayLike,
    window: tuple[float, float],
    stride: int = 10,
) -> float:
    """RMS |C q'| / RMS |tau| over ``window`` [s] of a recorded run (every ``stride``-th step).

    ``q``, ``qd`` and ``tau`` are the run's joint angles [rad], rates [rad/s]
    and applied torques [N m], ``(K, N)``.
    """
    t_ = np.asarray(t, dtype=float)[::stride]
    q_ = np.asarray(q, dtype=float)[::stride]
    qd_ = np.asarray(qd, dtype=float)[::stride]
    return coriolis_share(
        coriolis_torques(arm, q_, qd_), np.asarray(tau, dtype=float)[::stride], t_, window
    )
