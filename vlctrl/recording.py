"""What a closed-loop run records, and the protocols of those who watch it: the recording contract.

The loop (`vlctrl.sim.loop`) stores, per control step, the time, the joint
state and the torque applied (everything else, such as the tip and the
reference, is derived from those afterwards) and hands samples to recorders
(`Recorder`: the MCAP log, live plots) at their own rates. A batch
(`vlctrl.sim.batch`) keeps no whole recording: it hands each chunk of
`CHUNK_STEPS` steps to a `ChunkSink` (the metrics accumulator, given by the
run pipeline, `vlctrl.pipeline`).

This module is a leaf: the stages that step (`vlctrl.sim`) and those that
score and write (`vlctrl.results`) both import it, and it imports neither.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["CHUNK_STEPS", "Chunk", "ChunkSink", "ListRecorder", "Recorder", "Recording", "Sample"]

FloatArray = NDArray[np.float64]

CHUNK_STEPS = 1000  # steps per chunk a batch records and the metrics score, by every caller alike


@dataclass
class Recording:
    """What a closed-loop run recorded, one row per completed step.

    Row k holds the state at time ``t[k]`` and the torque applied from
    ``t[k]`` to ``t[k] + dt``. Arrays are trimmed to the steps completed.

    Attributes:
        t: Times [s], ``(K,)``.
        q: Joint angles [rad], ``(K, N)``.
        qd: Joint rates [rad/s], ``(K, N)``.
        tau: Applied joint torques [N*m], ``(K, N)``.
        dt: Step [s].
        steps_planned: Steps the run was meant to take.
        status: ``"completed"``, ``"diverged"``, ``"interrupted"`` or ``"error"``.
        reason: Why it stopped early (empty if completed).
        wall_time_s: Wall-clock time of the loop [s].
        loop: Which loop ran it: ``"compiled"`` (the controller's compiled law and
            ``mj_step`` in numba, `vlctrl.sim.compiled`) or ``"python"`` (the
            controller's numpy ``torques`` between ``mj_step`` calls).
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    tau: FloatArray
    dt: float
    steps_planned: int
    status: str = "completed"
    reason: str = ""
    wall_time_s: float = 0.0
    loop: str = "python"

    @property
    def diverged(self) -> bool:
        """True if the run stopped because the simulation or the controller blew up."""
        return self.status == "diverged"

    @property
    def steps(self) -> int:
        """Steps completed."""
        return int(self.t.shape[0])


@dataclass(frozen=True)
class Sample:
    """One step as a recorder sees it (copies, safe to keep).

    Attributes:
        step: Step index k.
        t: Time [s].
        q: Joint angles [rad].
        qd: Joint rates [rad/s].
        tau: Torques applied over this step [N*m].
        diagnostics: The controller's internals at this step, by name
            (``Controller.diagnostics``; e.g. the PI output ``force``).
    """

    step: int
    t: float
    q: FloatArray
    qd: FloatArray
    tau: FloatArray
    diagnostics: dict[str, FloatArray]


class Recorder(Protocol):
    """Something that watches a run: MCAP logs, live plots, progress.

    ``every`` is the recording stride in steps (1 = every step); `record` is
    called at steps 0, every, 2*every, ... `finish` is always called, also
    when the run stops early or raises, with what was recorded; it must leave
    its output readable.
    """

    every: int

    def record(self, sample: Sample) -> None:
        """Take one sample."""

    def finish(self, recording: Recording) -> None:
        """Close the output with the run's final recording."""


@dataclass(frozen=True)
class Chunk:
    """Consecutive control steps of a batch's arms, as the batch recorded them.

    The arrays are views of the batch's buffers, valid until the next chunk is
    stepped: a sink reads them in `ChunkSink.add` and keeps what it needs.

    Attributes:
        first: Step index of the chunk's row 0.
        t: Times [s], ``(K,)``.
        q: Joint angles [rad], ``(B, K, N)``.
        tau: Applied joint torques [N*m], ``(B, K, N)``.
        tip: Tip positions [m] the compiled loop recorded, ``(B, K, 2)``, or None
            (then they are those of ``q``).
        valid_rows: Rows of each arm that count, ``(B,)``: all K for a running
            arm, fewer for one that stopped in the chunk, 0 for one that had
            stopped before it or is to be rerun alone.
    """

    first: int
    t: FloatArray
    q: FloatArray
    tau: FloatArray
    tip: FloatArray | None
    valid_rows: NDArray[np.int64]


class ChunkSink(Protocol):
    """Something a batch hands each chunk to as it steps (the metrics, which score it).

    `add` is called once per chunk, in step order, after the chunk is stepped.
    """

    def add(self, chunk: Chunk) -> None:
        """Take one chunk (its arrays are views: copy what is kept)."""


@dataclass
class ListRecorder:
    """A recorder that keeps every sample in memory (for tests and quick looks)."""

    every: int = 1
    samples: list[Sample] = field(default_factory=list)
    finished: Recording | None = None

    def record(self, sample: Sample) -> None:
        self.samples.append(sample)

    def finish(self, recording: Recording) -> None:
        self.finished = recording
