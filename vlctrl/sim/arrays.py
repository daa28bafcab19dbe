"""The records the compiled loop's arrays travel in, grouped by role (`vlctrl.sim.step`).

Plain named tuples of numpy arrays (numba passes them to compiled code as
they are); `vlctrl.sim.loop.ArmSet` builds them, their shapes checked once.
Shapes: B arms, N joints, T the tip's width (a law's ``tip_dim``), rows the
rows of the records.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["ArmArrays", "ConditionArrays", "LawArrays", "RecordArrays", "RowSpan"]

FloatArray = NDArray[np.float64]


class ArmArrays(NamedTuple):
    """The arms' state: views of the MjData and what the loop keeps of each arm.

    Attributes:
        qpos, qvel: ``(B, N)`` [rad, rad/s]; ctrl ``(B, nu)``; act ``(B, Z)``, the
            laws' continuous states (``Z`` = 0 without).
        initial: Each arm's initial joint angles ``(B, N)`` [rad].
        active: Which arms run ``(B,)``; stop_row the row an arm stopped in;
            redo: stopped to be rerun alone (a batch).
        warnings: MuJoCo's warning counters.
        lengths: Each arm's link lengths ``(B, N)`` [m], for the tips recorded.
    """

    qpos: FloatArray
    qvel: FloatArray
    ctrl: FloatArray
    act: FloatArray
    initial: FloatArray
    active: NDArray[np.bool_]
    stop_row: NDArray[np.int64]
    redo: NDArray[np.bool_]
    warnings: NDArray[np.int32]
    lengths: FloatArray


class ConditionArrays(NamedTuple):
    """What the controller sees and the world does (`vlctrl.sim.disturbances`), per arm.

    Attributes:
        delays: Steps of delay ``(B,)``; history the ring of true states ``(B, W, 2N)``.
        noise_q, noise_qd: Sensor noise of the rows stepped ``(B, rows, N)`` (0 rows: none).
        seen: Scratch for the state seen ``(B, 2N)``.
        limits: Torque limits ``(B, N)`` [N m] (inf: none).
        pushes: ``[Fx, Fy, t0, t1]`` per arm ``(B, 4)``; tip_body the body pushed (-1: none).
        xfrc: MuJoCo's xfrc_applied ``(nbody, 6)``.
    """

    delays: NDArray[np.int64]
    history: FloatArray
    noise_q: FloatArray
    noise_qd: FloatArray
    seen: FloatArray
    limits: FloatArray
    pushes: FloatArray
    tip_body: NDArray[np.int64]
    xfrc: FloatArray


class RecordArrays(NamedTuple):
    """What a row reads and writes beyond the arms: times, references and records.

    Attributes:
        t: Each row's time [s] ``(rows,)``; v_ref the reference tip velocity ``(B, rows, T)``.
        q, qd, tau: Records ``(B, rows, N)``; diag the laws' diagnostics ``(B, rows, D)``.
        tip: The tip position at each recorded row ``(B, rows, T)`` (0 rows: none).
        diag_every: Diagnostics are written in the rows that are a multiple of it (0: none).
    """

    t: FloatArray
    v_ref: FloatArray
    q: FloatArray
    qd: FloatArray
    tau: FloatArray
    diag: FloatArray
    tip: FloatArray
    diag_every: int


class LawArrays(NamedTuple):
    """The arms' laws (`vlctrl.control.law.Law`), stacked: arm b's rows and kernel address.

    Attributes:
        params, state: ``(B, P)`` and ``(B, S)``; kernels ``(B,)`` addresses.
        own_tip: Whether arm b's law computes the arm's own tip (its lengths are the arm's).
    """

    params: FloatArray
    state: FloatArray
    kernels: NDArray[np.int64]
    own_tip: NDArray[np.bool_]


class RowSpan(NamedTuple):
    """Which rows a call steps, and how.

    Attributes:
        first, last: Rows ``first``..``last``-1 of the records.
        row0: The run's step of row 0 (a batch's chunk start), for the delay ring.
        substeps: MuJoCo steps per row.
        isolate: Stop an arm whose torque MuJoCo would warn about (a batch).
    """

    first: int
    last: int
    row0: int
    substeps: int
    isolate: bool
