"""The closed loop: step MuJoCo at a fixed step, apply the controller's torques every step, record.

The controller's torque is held over each step (zero-order hold), as a
digital controller's would be. The loop stores, per step, the time, joint
state and torque in preallocated arrays (everything else, such as the tip and
the reference, is derived from those afterwards) and hands samples to
recorders at their own rates. It stops early, and says why, when MuJoCo warns
(NaN, Inf or huge state: MuJoCo would silently reset the state) or the
controller returns a non-finite torque; an exception or Ctrl-C inside the loop
still finishes every recorder with the data up to that step before propagating.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from vlctrl.arm.model import reset_to_initial
from vlctrl.control.base import Controller
from vlctrl.references.trajectories import Trajectory
from vlctrl.sim.compiled import CompiledLaw, compiled_loop_available, run_chunk, warm_up

__all__ = ["Recorder", "Recording", "Sample", "capture_mujoco_warnings", "run_closed_loop"]

FloatArray = NDArray[np.float64]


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


@contextlib.contextmanager
def capture_mujoco_warnings() -> Iterator[list[str]]:
    """Collect MuJoCo's warning messages in a list instead of printing them to stderr.

    MuJoCo reports each kind of warning once per MjData through this hook.
    """
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


_MAX_CHUNK = 20_000  # steps per compiled chunk (~50 ms)


@dataclass
class _Buffers:
    t: FloatArray
    q: FloatArray
    qd: FloatArray
    tau: FloatArray
    done: int = 0  # rows completed so far, kept current so an exception knows where it struck

    @classmethod
    def allocate(cls, steps: int, nq: int, dt: float) -> _Buffers:
        return cls(
            t=np.arange(steps, dtype=np.float64) * dt,
            q=np.empty((steps, nq)),
            qd=np.empty((steps, nq)),
            tau=np.empty((steps, nq)),
        )


def run_closed_loop(
    model: mujoco.MjModel,
    controller: Controller,
    steps: int,
    *,
    reference: Trajectory | None = None,
    recorders: Sequence[Recorder] = (),
    data: mujoco.MjData | None = None,
    substeps: int = 1,
    compiled: bool = True,
) -> Recording:
    """Run ``steps`` control steps from the model's ``initial`` keyframe.

    Args:
        model: Compiled arm model; ``substeps`` of its ``opt.timestep`` make one control step.
        controller: Reset here, then asked for torques at every step.
        steps: Number of steps.
        reference: The controller's reference; needed for the compiled loop,
            which takes the reference velocity of every step as an array.
        recorders: Watchers, each sampled every ``recorder.every`` steps.
        data: MjData to use (a fresh one if None).
        substeps: MuJoCo steps per control step (torque held over all of them).
        compiled: Use the compiled loop when the controller offers a law and
            libmujoco is found (the numbers are the same either way).

    Returns:
        The recording, trimmed to the steps completed.
    """
    data = data or mujoco.MjData(model)
    reset_to_initial(model, data)
    dt = float(model.opt.timestep) * substeps
    buffers = _Buffers.allocate(steps, model.nq, dt)
    controller.reset(data.qpos.copy(), data.qvel.copy())
    law = controller.compiled() if compiled and reference is not None else None
    if law is not None and not compiled_loop_available():
        law = None
    if law is not None:
        warm_up(law, model, data)
    status, reason = "completed", ""
    start = time.perf_counter()
    try:
        with capture_mujoco_warnings() as warnings:
            if law is not None and reference is not None:
                status, reason = _run_compiled(
                    model, data, law, reference, steps, substeps, buffers, recorders, warnings
                )
            else:
                status, reason = _run_python(
                    model, data, controller, steps, substeps, buffers, recorders, warnings
                )
    except KeyboardInterrupt:
        status = "interrupted"
        reason = f"interrupted by the user at t = {buffers.done * dt:.4f} s"
        raise
    except BaseException as exc:
        status = "error"
        reason = f"{type(exc).__name__} at t = {buffers.done * dt:.4f} s: {exc}"
        raise
    finally:
        done = buffers.done
        recording = Recording(
            t=buffers.t[:done],
            q=buffers.q[:done],
            qd=buffers.qd[:done],
            tau=buffers.tau[:done],
            dt=dt,
            steps_planned=steps,
            status=status,
            reason=reason,
            wall_time_s=time.perf_counter() - start,
        )
        for recorder in recorders:
            recorder.finish(recording)
    return recording


def _warned(warnings: list[str], t: float) -> str:
    return f"MuJoCo warned during the step at t = {t:.4f} s: {warnings[0] if warnings else ''}"


def _run_python(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    controller: Controller,
    steps: int,
    substeps: int,
    buffers: _Buffers,
    recorders: Sequence[Recorder],
    warnings: list[str],
) -> tuple[str, str]:
    qpos, qvel, ctrl = data.qpos, data.qvel, data.ctrl
    warning_counts = np.asarray(data.warning.number)
    warned_before = int(warning_counts.sum())
    for k in range(steps):
        t = float(buffers.t[k])
        buffers.q[k] = qpos
        buffers.qd[k] = qvel
        tau = controller.torques(t, buffers.q[k], buffers.qd[k])
        buffers.tau[k] = tau
        if not math.isfinite(float(np.sum(tau))):
            return "diverged", f"controller returned a non-finite torque at t = {t:.4f} s"
        ctrl[:] = tau
        for recorder in recorders:
            if k % recorder.every == 0:
                recorder.record(_sample(buffers, k, controller.diagnostics()))
        mujoco.mj_step(model, data, substeps)
        buffers.done = k + 1
        if warnings or int(warning_counts.sum()) != warned_before:
            return "diverged", _warned(warnings, t)
    return "completed", ""


def _run_compiled(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    law: CompiledLaw,
    reference: Trajectory,
    steps: int,
    substeps: int,
    buffers: _Buffers,
    recorders: Sequence[Recorder],
    warnings: list[str],
) -> tuple[str, str]:
    v_ref = np.ascontiguousarray(reference.velocity(buffers.t), dtype=float).reshape(steps, 2)
    diag = np.zeros((steps, law.diagnostics_size))
    # Return to Python at every recorder stride, and often enough for Ctrl-C to be felt.
    stride = math.gcd(*[r.every for r in recorders]) if recorders else _MAX_CHUNK
    stride = min(stride, _MAX_CHUNK)
    while buffers.done < steps:
        first = buffers.done
        done, code = run_chunk(
            law,
            model,
            data,
            v_ref,
            first,
            min(steps, first + stride),
            substeps,
            buffers.q,
            buffers.qd,
            buffers.tau,
            diag,
        )
        buffers.done = done
        if first < done:
            for recorder in recorders:
                if first % recorder.every == 0:
                    recorder.record(_sample(buffers, first, law.split_diagnostics(diag[first])))
        if code == 1:
            return (
                "diverged",
                f"controller returned a non-finite torque at t = {buffers.t[done]:.4f} s",
            )
        if code == 2:
            return "diverged", _warned(warnings, float(buffers.t[done - 1]))
    return "completed", ""


def _sample(buffers: _Buffers, k: int, diagnostics: dict[str, FloatArray]) -> Sample:
    return Sample(
        step=k,
        t=float(buffers.t[k]),
        q=buffers.q[k].copy(),
        qd=buffers.qd[k].copy(),
        tau=buffers.tau[k].copy(),
        diagnostics={name: np.array(value) for name, value in diagnostics.items()},
    )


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
