"""The closed loop: arms stepped in MuJoCo at a fixed control step, torques held, recorded.

One loop serves every run. `ArmSet` holds one arm (a single run, on the
scenario's own model) or many (a batch, side by side in one combined model,
`vlctrl.sim.batch`) and steps them row by row: at each control step each
active arm's controller gives its torques, which are held over the step
(zero-order hold, as a digital controller's would be) while MuJoCo takes
``substeps`` steps. The law runs either compiled (`vlctrl.sim.compiled`, when
every arm's controller offers a `vlctrl.control.law.Law`) or as the
controllers' numpy ``torques`` between ``mj_step`` calls; the two give the
same numbers, and the recording says which ran.

A controller with continuous states (the continuous PI, `vlctrl.control.pi`)
is evaluated at every evaluation of the dynamics through MuJoCo's control
callback, its states integrated by MuJoCo as actuator activations: compiled
(`vlctrl.sim.compiled.control_callback`) or through the controllers'
``derivatives`` (a Python callback, `ArmSet.callback`).

What differs between a single run and a batch is a parameter, ``isolate``:
an arm whose torque is not finite stops in both; with ``isolate`` (a batch)
an arm that would make MuJoCo warn is taken out of the model, so that it
cannot spoil the others, and rerun alone by the batch; without it (a single
run) MuJoCo's warning stops the run, which says why.

`run_closed_loop` is the single run: it stores every step in preallocated
arrays and hands samples to recorders at their own rates; an exception or
Ctrl-C inside the loop still finishes every recorder with the data up to that
step before propagating.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import mujoco
import numpy as np
from numpy.typing import NDArray

from vlctrl import interrupts
from vlctrl.arm.model import MJ_MAXVAL, reset_to_initial
from vlctrl.control.base import Controller
from vlctrl.control.law import Law
from vlctrl.recording import ListRecorder, Recorder, Recording, Sample
from vlctrl.references.trajectories import Trajectory
from vlctrl.scenario.specs import Conditions
from vlctrl.sim.arrays import ArmArrays, ConditionArrays, LawArrays, RecordArrays, RowSpan
from vlctrl.sim.disturbances import NoiseSource, push_table, tip_bodies, torque_limits
from vlctrl.sim.mujoco_warnings import capture_mujoco_warnings

__all__ = [
    "ArmSet",
    "ListRecorder",
    "Recorder",
    "Recording",
    "Sample",
    "capture_mujoco_warnings",
    "compiled_loop_enabled",
    "run_closed_loop",
]

FloatArray = NDArray[np.float64]

MAX_ROWS = 20_000  # control steps per compiled call when no recorder asks for fewer (~0.2 s)
MAX_PHYSICS_STEPS = 20_000  # mj_steps per compiled call, whatever the substeps: Ctrl-C acts soon


def compiled_loop_enabled() -> bool:
    """Whether the compiled loop may run: not disabled by VLCTRL_NO_COMPILED=1, libmujoco found.

    Imports numba (through `vlctrl.sim.compiled`) only if it is not disabled.
    """
    if os.environ.get("VLCTRL_NO_COMPILED", "") not in ("", "0"):
        return False
    with _compiling():
        from vlctrl.sim.compiled import compiled_loop_available  # numba, only when it can run

        return compiled_loop_available()


def _compiling() -> contextlib.AbstractContextManager[None]:
    """Hold Ctrl-C and SIGTERM (main thread) while numba may compile or load its cache.

    numba compiles a kernel on its first call and writes its cache through
    llvmlite's ctypes callbacks: a KeyboardInterrupt raised inside one would be
    printed as an ignored exception, with a traceback, and lost. Held, it is
    raised when the call returns, where it would have been raised anyway (a
    signal cannot interrupt compiled code).
    """
    if threading.current_thread() is threading.main_thread():
        return interrupts.deferred()
    return contextlib.nullcontext()


def divergence_reason(kind: str, t: float, warnings: Sequence[str] = ()) -> str:
    """The one-line reason a run stopped early, for a non-finite torque or a MuJoCo warning."""
    if kind == "torque":
        return f"controller returned a non-finite torque at t = {t:.4f} s"
    return f"MuJoCo warned during the step at t = {t:.4f} s: {warnings[0] if warnings else ''}"


class ArmSet:
    """Arms side by side in one MjData, stepped row by row, each by its own controller.

    Arm b's joints are ``qpos[b*N:(b+1)*N]`` and its motors the first N of its
    ``nu/B`` controls. Each arm meets its own conditions (`vlctrl.sim.disturbances`):
    what its controller sees (delay, sensor noise), what of its torque is applied
    (limits) and a push at its tip.

    Args:
        model: One arm's model, or a combined model of ``len(controllers)`` arms.
        data: Its MjData, at the initial state.
        controllers: One per arm, already reset.
        laws: Their compiled laws, one per arm, to run the compiled loop; None
            runs the controllers' numpy ``torques``.
        substeps: MuJoCo steps per control step.
        isolate: Take an arm that would make MuJoCo warn out of the model (a
            batch) rather than let MuJoCo's warning stop the run (one arm).
        stacked: One controller whose ``torques(t, q (B, N), qd (B, N))`` gives
            every arm's row at once (see `vlctrl.sim.batch`), or None.
        references: Each arm's reference, for the compiled continuous PI, which
            needs the reference velocity at every RK4 stage.
        conditions: Each arm's conditions (nominal if empty).
        lengths: Each arm's link lengths [m], ``(B, N)``, for the tips the compiled
            loop records (default: its law's).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        controllers: Sequence[Controller],
        *,
        laws: Sequence[Law] | None = None,
        substeps: int = 1,
        isolate: bool = False,
        stacked: Controller | None = None,
        references: Sequence[Trajectory] = (),
        conditions: Sequence[Conditions] = (),
        lengths: NDArray[np.float64] | None = None,
    ) -> None:
        self.model = model
        self.data = data
        self.controllers = controllers
        self.arms = arms = len(controllers)
        self.links = links = model.nq // arms
        self.substeps = substeps
        self.isolate = isolate
        self.stacked = stacked
        self.qpos = data.qpos.reshape(arms, links)
        self.qvel = data.qvel.reshape(arms, links)
        self.ctrl = data.ctrl.reshape(arms, model.nu // arms)
        self.warnings = np.asarray(data.warning.number)
        self.initial = self.qpos.copy()
        self.active = np.ones(arms, dtype=np.bool_)
        self.stop_row = np.zeros(arms, dtype=np.int64)
        self.redo = np.zeros(arms, dtype=np.bool_)
        self.laws = laws
        self._set_conditions(list(conditions) or [Conditions()] * arms)
        states = {c.continuous_states for c in controllers}
        if len(states) != 1:
            raise ValueError(f"arms of one set must all have as many continuous states: {states}")
        (integrators,) = states
        self.continuous = integrators > 0
        self.act = data.act.reshape(arms, -1) if self.continuous else np.zeros((arms, 0))
        if self.act.shape[1] != integrators:
            raise ValueError(f"the model has {self.act.shape[1]} activations per arm for "
                             f"controllers with {integrators} continuous states")  # fmt: skip
        self.references = references
        self.context: Any = None  # the compiled callback's CallbackContext
        self._no_context = np.zeros(0)
        if self.continuous and self.delays.any():
            raise ValueError("a delay needs a sampled controller, not the continuous PI")
        self.tip_dim = 0  # the laws' (`_set_laws`): the Python loop reads no reference
        if laws is not None:
            self._set_laws(laws, lengths, references)

    def _set_laws(
        self,
        laws: Sequence[Law],
        lengths: NDArray[np.float64] | None,
        references: Sequence[Trajectory],
    ) -> None:
        """The compiled loop's records of the arms and their laws, checked once here."""
        arms, links = self.arms, self.links
        if len(laws) != arms:
            raise ValueError(f"{len(laws)} laws for {arms} arms")
        if len({law.layout for law in laws}) != 1:
            raise ValueError("the laws of one set must share their layout (Law.layout)")
        first = laws[0]
        if first.continuous_states != self.act.shape[1]:
            raise ValueError(
                f"the laws have {first.continuous_states} continuous states, "
                f"the controllers {self.act.shape[1]}"
            )
        own = np.stack([law.link_lengths for law in laws])
        self.lengths = own if lengths is None else _checked("lengths", lengths, (arms, links))
        self.tip_dim = first.tip_dim
        self.law_arrays = LawArrays(
            params=np.stack([law.params for law in laws]),
            state=np.stack([law.state for law in laws]),
            kernels=np.array([law.kernel for law in laws], dtype=np.int64),
            own_tip=np.array(
                [np.array_equal(a, b) for a, b in zip(own, self.lengths, strict=True)]
            ),
        )
        self.arm_arrays = ArmArrays(
            qpos=self.qpos,
            qvel=self.qvel,
            ctrl=self.ctrl,
            act=self.act,
            initial=self.initial,
            active=self.active,
            stop_row=self.stop_row,
            redo=self.redo,
            warnings=self.warnings,
            lengths=self.lengths,
        )
        self._no_tips = np.zeros((arms, 0, self.tip_dim))
        self._no_diag = np.zeros((arms, 1, max(first.diagnostics_size, 1)))
        if self.continuous:
            from vlctrl.sim.compiled import CallbackContext  # numba: compiled loop only

            if len(references) != arms:
                raise ValueError("the compiled continuous PI needs every arm's reference")
            self.context = CallbackContext(
                self.data,
                arm=self.arm_arrays,
                conditions=self._conditions(self._noise(0, 0)),
                laws=self.law_arrays,
                tip_dim=self.tip_dim,
                substeps=self.substeps,
                physics_dt=float(self.model.opt.timestep),
            )

    def _conditions(self, noise: tuple[FloatArray, FloatArray]) -> ConditionArrays:
        return ConditionArrays(
            delays=self.delays,
            history=self.history,
            noise_q=noise[0],
            noise_qd=noise[1],
            seen=self.seen,
            limits=self.limits,
            pushes=self.pushes,
            tip_body=self.tip_body,
            xfrc=self.xfrc,
        )

    def _set_conditions(self, conditions: list[Conditions]) -> None:
        arms, links = self.arms, self.links
        if len(conditions) != arms:
            raise ValueError(f"{len(conditions)} conditions for {arms} arms")
        self.limits = torque_limits(conditions, links)
        self.pushes = push_table(conditions)
        self.tip_body = tip_bodies(self.model, arms, self.pushes)
        self.xfrc = self.data.xfrc_applied
        self.noise = [
            NoiseSource(c.seed, links, c.noise_q_rad, c.noise_qd_rad_s) if c.noisy else None
            for c in conditions
        ]
        self.delays = np.array([c.delay_steps for c in conditions], dtype=np.int64)
        # What each controller saw last: a ring of the last max(delay) + 1 true states,
        # indexed by the absolute step, first filled with the initial state.
        window = int(self.delays.max()) + 1 if self.delays.any() else 1
        self.history = np.zeros((arms, window, 2 * links))
        self.history[:, :, :links] = self.initial[:, None, :]
        self.seen = np.zeros((arms, 2 * links))
        # the sensor noise held over the step being taken, for the Python callback
        self._stage_noise = (np.zeros((arms, links)), np.zeros((arms, links)))

    @property
    def loop(self) -> str:
        """``"compiled"`` or ``"python"``: which loop `run_rows` runs."""
        return "python" if self.laws is None else "compiled"

    def run_rows(
        self,
        *,
        first: int,
        last: int,
        t: FloatArray,
        q: FloatArray,
        qd: FloatArray,
        tau: FloatArray,
        v_ref: FloatArray | None = None,
        diag: FloatArray | None = None,
        tip: FloatArray | None = None,
        row0: int = 0,
        diag_every: int = 0,
    ) -> tuple[int, bool]:
        """Step rows ``first``..``last``-1, recording each arm's state and torque.

        Args:
            first, last: Rows of the record arrays to fill.
            t: Time of each row [s], ``(rows,)`` (the Python loop's controllers are asked at it).
            q, qd, tau: Records, ``(B, rows, N)`` (any strides; for the compiled
                loop, the last axis of tau, v_ref, diag and tip contiguous).
            v_ref: Reference tip velocity per arm and row [m/s], ``(B, rows, T)``,
                for the compiled laws (unused by the Python loop).
            diag: The compiled laws' diagnostics rows ``(B, rows, D)``, or None.
            tip: For the compiled loop, each arm's tip position at every
                recorded row [m], ``(B, rows, T)`` (as `tip_position` gives it), or None.
            row0: The run's step of row 0 of these arrays (a batch's chunk start).
            diag_every: The compiled laws write their diagnostics only in the rows
                that are a multiple of it (the rows a recorder reads); 0: in none.

        Returns:
            ``(rows done, warned)``: see `vlctrl.sim.compiled.step_rows`.
        """
        noise = self._noise(row0 + first, max(last - first, 0))
        if self.laws is None:
            return self._run_python_rows(first, last, t, q, qd, tau, row0, noise)
        from vlctrl.sim.compiled import step_rows  # numba: only for the compiled loop

        arms, links, width = self.arms, self.links, self.tip_dim
        if v_ref is None:
            raise ValueError("the compiled loop needs v_ref, the reference tip velocity")
        records = RecordArrays(
            t=t,
            v_ref=_checked("v_ref", v_ref, (arms, -1, width), contiguous=True),
            q=_checked("q", q, (arms, -1, links)),
            qd=_checked("qd", qd, (arms, -1, links)),
            tau=_checked("tau", tau, (arms, -1, links), contiguous=True),
            diag=self._no_diag if diag is None else _checked("diag", diag, (arms, -1, -1), True),
            tip=self._no_tips if tip is None else _checked("tip", tip, (arms, -1, width), True),
            diag_every=int(diag_every) if diag is not None else 0,
        )
        short = [
            name
            for name in ("t", "v_ref", "q", "qd", "tau")
            if getattr(records, name).shape[min(1, getattr(records, name).ndim - 1)] < last
        ]
        if short or (tip is not None and tip.shape[1] < last):
            raise ValueError(f"rows up to {last} do not fit in {short or ['tip']}")  # fmt: skip
        if self.context is not None and last > first:
            self._stage_references(first, last, t)
            self.context.set_noise(first, *noise)
        span = RowSpan(
            first=int(first),
            last=int(last),
            row0=int(row0),
            substeps=int(self.substeps),
            isolate=bool(self.isolate),
        )
        with _compiling():
            done, warned = step_rows(
                self.model._address,
                self.data._address,
                self.arm_arrays,
                self._conditions(noise),
                records,
                self.law_arrays,
                span,
                self._no_context if self.context is None else self.context.array,
            )
        return int(done), bool(warned)

    def _noise(self, step: int, rows: int) -> tuple[FloatArray, FloatArray]:
        """Each arm's sensor noise for ``rows`` steps from ``step``, ``(B, rows, N)`` (or none)."""
        if not any(self.noise):
            empty = np.zeros((self.arms, 0, self.links))
            return empty, empty
        angles = np.zeros((self.arms, rows, self.links))
        rates = np.zeros((self.arms, rows, self.links))
        for b, source in enumerate(self.noise):
            if source is not None:
                angles[b], rates[b] = source.rows(step, rows)
        return angles, rates

    def _stage_references(self, first: int, last: int, t: FloatArray) -> None:
        """Give the compiled callback the reference at every half physics step of the rows."""
        half = float(self.model.opt.timestep) / 2
        stages = (last - first) * 2 * self.substeps + 1
        times = float(t[first]) + half * np.arange(stages)
        table = np.zeros((self.arms, stages, self.tip_dim))
        for b, reference in enumerate(self.references):
            if self.active[b]:
                table[b] = reference.velocity(times)
        self.context.set_reference(first, table)

    def callback(self) -> contextlib.AbstractContextManager[None]:
        """MuJoCo's control callback for the continuous PI, installed while in use (or nothing)."""
        if not self.continuous:
            return contextlib.nullcontext()
        if self.context is not None:
            from vlctrl.sim.compiled import compiled_callback_installed

            return compiled_callback_installed()
        return _python_callback_installed(self)

    def python_stage(self, t: float) -> None:
        """The Python callback's work at one stage: every active arm's continuous law at t."""
        links = self.links
        for b in np.flatnonzero(self.active).tolist():
            q, qd = self.qpos[b] + self._stage_noise[0][b], self.qvel[b] + self._stage_noise[1][b]
            tau, rate = self.controllers[b].derivatives(t, q, qd, self.act[b])
            self.ctrl[b, :links] = np.clip(tau, -self.limits[b], self.limits[b])
            self.ctrl[b, links : links + rate.shape[-1]] = rate

    def seen_state(self, step: int) -> tuple[FloatArray, FloatArray]:
        """What the controllers see at control step ``step``, before its row: ``(B, N)`` each.

        The joint angles and rates `run_rows` will give them at that step (late
        by the delay, with the sensor noise); asking does not change the run.
        """
        if self.history.shape[1] == 1 and not any(self.noise):  # no delay, no noise
            return self.qpos.copy(), self.qvel.copy()
        noise = self._noise(step, 1)
        views = [self._seen_state(b, step, noise, 0) for b in range(self.arms)]
        return np.stack([v[0] for v in views]), np.stack([v[1] for v in views])

    def _seen_state(
        self, b: int, step: int, noise: tuple[FloatArray, FloatArray], row: int
    ) -> tuple[FloatArray, FloatArray]:
        """What arm b's controller sees at ``step`` (as `vlctrl.sim.step.sense` builds it)."""
        links = self.links
        window = self.history.shape[1]
        if window > 1:
            self.history[b, step % window, :links] = self.qpos[b]
            self.history[b, step % window, links:] = self.qvel[b]
            late = self.history[b, (step - int(self.delays[b])) % window]
            q, qd = late[:links].copy(), late[links:].copy()
        else:
            q, qd = self.qpos[b].copy(), self.qvel[b].copy()
        if noise[0].shape[1]:
            q += noise[0][b, row]
            qd += noise[1][b, row]
        return q, qd

    def _run_python_rows(
        self,
        first: int,
        last: int,
        t: FloatArray,
        q_rec: FloatArray,
        qd_rec: FloatArray,
        tau_rec: FloatArray,
        row0: int,
        noise: tuple[FloatArray, FloatArray],
    ) -> tuple[int, bool]:
        links = self.links
        plain = self.history.shape[1] == 1 and not noise[0].shape[1]
        # Fixed for the call: what changes only when an arm stops is recomputed then.
        lowest = -self.limits
        pushed = np.flatnonzero(self.tip_body >= 0).tolist()
        active = np.flatnonzero(self.active).tolist()
        everyone = len(active) == self.arms
        warned = int(self.warnings.sum())
        for j in range(first, last):
            time_j = float(t[j])
            q_rec[:, j] = self.qpos
            qd_rec[:, j] = self.qvel
            if self.continuous:
                for b in active:
                    self.controllers[b].set_continuous_state(self.act[b])
                if noise[0].shape[1]:
                    self._stage_noise = (noise[0][:, j - first], noise[1][:, j - first])
            if self.stacked is not None and plain:
                tau_rec[:, j] = self.stacked.torques(time_j, q_rec[:, j], qd_rec[:, j])
            elif self.stacked is not None:
                views = [self._seen_state(b, row0 + j, noise, j - first) for b in range(self.arms)]
                q_seen = np.stack([v[0] for v in views])
                qd_seen = np.stack([v[1] for v in views])
                tau_rec[:, j] = self.stacked.torques(time_j, q_seen, qd_seen)
            else:
                for b in active:
                    if plain:
                        q_seen, qd_seen = q_rec[b, j], qd_rec[b, j]
                    else:
                        q_seen, qd_seen = self._seen_state(b, row0 + j, noise, j - first)
                    tau_rec[b, j] = self.controllers[b].torques(time_j, q_seen, qd_seen)
            # every arm's row at once, as `vlctrl.sim.step.actuate` judges each (inactive: unused)
            rows = tau_rec[:, j]
            finite = np.isfinite(rows.sum(axis=1))
            np.clip(rows, lowest, self.limits, out=rows)
            if not finite.all() or (self.isolate and not np.all(np.abs(rows) <= MJ_MAXVAL)):
                huge = finite & ~np.all(np.abs(rows) <= MJ_MAXVAL, axis=1)
                for b in np.flatnonzero(self.active & (~finite | (self.isolate & huge))).tolist():
                    self.stop_row[b] = j
                    self.redo[b] = self.isolate and bool(huge[b])
                    self.stop(np.arange(self.arms) == b)
                active = np.flatnonzero(self.active).tolist()
                everyone = len(active) == self.arms
            if not active:
                return j, False
            if everyone:
                self.ctrl[:, :links] = rows
            else:
                self.ctrl[:, :links] = np.where(self.active[:, None], rows, 0.0)
            for b in pushed:
                fx, fy, start, end = self.pushes[b]
                on = start <= time_j < end
                self.xfrc[self.tip_body[b], :2] = (fx, fy) if on else (0.0, 0.0)
            mujoco.mj_step(self.model, self.data, self.substeps)
            before, warned = warned, int(self.warnings.sum())
            if warned != before:
                return j + 1, True
        return last, False

    def stop(self, arms: NDArray[np.bool_]) -> None:
        """Take arms out: at rest at their initial pose, no torque, where they cannot warn."""
        self.active[arms] = False
        self.qpos[arms] = self.initial[arms]
        self.qvel[arms] = 0.0
        self.data.qacc_warmstart.reshape(self.arms, self.links)[arms] = 0.0
        self.ctrl[arms] = 0.0


_PYTHON_MARK = 7.0e13 + 1861.0  # userdata[0] of a MjData whose run the Python callback serves


class _PythonCallback:
    """MuJoCo's ``mjcb_control`` for arm sets running continuous controllers in Python."""

    runs: ClassVar[dict[int, ArmSet]] = {}
    tokens = itertools.count(1)
    lock = threading.Lock()

    @classmethod
    def __call__(cls, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        userdata = data.userdata
        if userdata.shape[0] < 2 or userdata[0] != _PYTHON_MARK:
            return
        arms = cls.runs.get(int(userdata[1]))
        if arms is not None:
            arms.python_stage(float(data.time))


_CALLBACK = _PythonCallback()


@contextlib.contextmanager
def _python_callback_installed(arms: ArmSet) -> Iterator[None]:
    with _PythonCallback.lock:
        if not _PythonCallback.runs:
            if mujoco.get_mjcb_control() is not None:
                raise RuntimeError(
                    "another mjcb_control is installed; cannot run the continuous PI"
                )
            mujoco.set_mjcb_control(_CALLBACK)
        token = next(_PythonCallback.tokens)
        _PythonCallback.runs[token] = arms
        arms.data.userdata[:2] = (_PYTHON_MARK, float(token))
    try:
        yield
    finally:
        with _PythonCallback.lock:
            del _PythonCallback.runs[token]
            if not _PythonCallback.runs:
                mujoco.set_mjcb_control(None)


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
    conditions: Conditions | None = None,
) -> Recording:
    """Run ``steps`` control steps of one arm from the model's ``initial`` keyframe.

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
        conditions: What the controller sees and the arm meets beyond the model
            (noise, delay, torque limits, a push); nominal if None.

    Returns:
        The recording, trimmed to the steps completed; its ``loop`` says which loop ran.
    """
    data = data or mujoco.MjData(model)
    reset_to_initial(model, data)
    dt = float(model.opt.timestep) * substeps
    buffers = _Buffers.allocate(steps, model.nq, dt)
    controller.reset(data.qpos.copy(), data.qvel.copy())
    law = controller.compiled() if compiled and reference is not None else None
    if law is not None and not compiled_loop_enabled():
        law = None
    arms = ArmSet(
        model,
        data,
        [controller],
        laws=None if law is None else [law],
        substeps=substeps,
        references=() if reference is None else [reference],
        conditions=() if conditions is None else [conditions],
    )
    status, reason = "completed", ""
    start = time.perf_counter()
    try:
        with capture_mujoco_warnings() as warnings, arms.callback():
            status, reason = _run(arms, law, reference, steps, buffers, recorders, warnings)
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
            loop=arms.loop,
        )
        for recorder in recorders:
            recorder.finish(recording)
    return recording


def _run(
    arms: ArmSet,
    law: Law | None,
    reference: Trajectory | None,
    steps: int,
    buffers: _Buffers,
    recorders: Sequence[Recorder],
    warnings: list[str],
) -> tuple[str, str]:
    """Step the one arm through ``steps`` rows of ``buffers``, sampling the recorders."""
    q_rec, qd_rec, tau_rec = buffers.q[None], buffers.qd[None], buffers.tau[None]
    v_ref = diag = None
    stride = math.gcd(*[r.every for r in recorders]) if recorders else MAX_ROWS
    if law is not None and reference is not None:
        velocity = reference.velocity(buffers.t)
        v_ref = np.ascontiguousarray(velocity, dtype=float).reshape(1, steps, law.tip_dim)
        diag = np.zeros((1, steps, law.diagnostics_size))
        # Return to Python at every recorder stride, and often enough for Ctrl-C to be felt.
        stride = min(stride, MAX_ROWS, max(1, MAX_PHYSICS_STEPS // arms.substeps))
    while buffers.done < steps:
        first = buffers.done
        due = [r for r in recorders if first % r.every == 0]
        last = min(steps, (first // stride + 1) * stride)
        if due and law is None:  # a controller's diagnostics are read right after their row
            last = first + 1
        done, warned = arms.run_rows(
            first=first,
            last=last,
            t=buffers.t,
            q=q_rec,
            qd=qd_rec,
            tau=tau_rec,
            v_ref=v_ref,
            diag=diag,
            diag_every=stride,
        )
        buffers.done = done
        if first < done and due:
            diagnostics = (
                arms.controllers[0].diagnostics()
                if law is None or diag is None
                else law.split_diagnostics(diag[0, first])
            )
            for recorder in due:
                recorder.record(_sample(buffers, first, diagnostics))
        if not arms.active[0]:
            return "diverged", divergence_reason("torque", float(buffers.t[done]))
        if warned:
            return "diverged", divergence_reason("warning", float(buffers.t[done - 1]), warnings)
    return "completed", ""


def _checked(
    name: str, array: NDArray[Any], shape: tuple[int, ...], contiguous: bool = False
) -> NDArray[Any]:
    """``array`` if it has ``shape`` (-1: any size) and, if asked, its last axis contiguous."""
    if array.ndim != len(shape) or any(
        want not in (-1, have) for want, have in zip(shape, array.shape, strict=True)
    ):
        raise ValueError(f"{name} must have shape {shape} (-1: any), got {array.shape}")
    if contiguous and array.shape[-1] > 1 and array.strides[-1] != array.itemsize:
        raise ValueError(f"{name}: the compiled loop needs its last axis contiguous")
    return array


def _sample(buffers: _Buffers, k: int, diagnostics: dict[str, FloatArray]) -> Sample:
    return Sample(
        step=k,
        t=float(buffers.t[k]),
        q=buffers.q[k].copy(),
        qd=buffers.qd[k].copy(),
        tau=buffers.tau[k].copy(),
        diagnostics={name: np.array(value) for name, value in diagnostics.items()},
    )
