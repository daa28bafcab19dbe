"""Batched closed-loop runs: many scenarios' arms in one MjModel, stepped together.

A sweep runs many scenarios that differ only in gains, trajectories, link
lengths or masses. Stepping each alone pays MuJoCo's fixed cost per `mj_step`
call for three bodies; here the arms of a batch are placed side by side in one
MjModel (`combined_model`), where they do not interact (no contacts, no
constraints), so one `mj_step` advances all of them. The physics of every arm
is then bit for bit that of its own model: the mass matrix is block diagonal
and every stage of the step works on each arm's joints alone
(tests/test_batch.py checks this).

Controllers:

- the tip-PI laws (those offering `Controller.compiled`) run in the compiled
  loop over the arms between MuJoCo steps (`vlctrl.sim.compiled.step_rows`,
  the loop single runs use), the whole chunk in compiled code that calls
  ``mj_step`` by symbol without the GIL, so the shards of a batch (one
  combined model each) step on separate threads;
- any other `Controller` is asked for each arm's torques in turn
  (``torques(t, q(N,), qd(N,))``, exactly as in a single run), with the
  physics still batched. A controller class may instead offer a classmethod
  ``stack(controllers) -> Controller`` that makes one controller of several
  of its instances (each with its own gains and reference), whose
  ``torques(t, q(B,N), qd(B,N))`` gives row b exactly as ``controllers[b]``
  would; the batch then asks it once a step for every arm.

Both are `vlctrl.sim.loop.ArmSet` with ``isolate`` on. A batch keeps no
whole recording: it steps chunks of `CHUNK_STEPS` steps and hands each to the
`vlctrl.recording.ChunkSink` it is given per shard (so memory does not grow
with the duration; the references are evaluated per chunk too). The run
pipeline (`vlctrl.pipeline.run_batch`) gives the metrics accumulator, so an
arm scores as a single run of the same scenario: the same steps, torques and
errors, accumulated in the same chunks; its ``wall_time_s`` is the arm's share
of the batch's loop. An arm's numbers depend only on its own scenario, never
on which arms share its batch or shard.

Divergence: an arm whose controller returns a non-finite torque stops there,
as a single run does. MuJoCo's warnings and its checks act on the whole
combined model (a huge ctrl in one arm zeroes every arm's ctrl), so an arm
whose torque exceeds MuJoCo's limit, or whose state makes MuJoCo warn, is
taken out of the model (put at rest, no torque; the automatic reset is off)
and rerun alone, as `vlctrl.sim.runner.run_prepared` runs it: its recording,
status and reason are exactly a single run's.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from vlctrl.arm.model import MJ_MAXVAL, initial_qpos
from vlctrl.control.base import Controller
from vlctrl.control.law import Law
from vlctrl.errors import ConfigError
from vlctrl.recording import CHUNK_STEPS, Chunk, ChunkSink, Recording
from vlctrl.references.trajectories import Trajectory
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.loop import ArmSet, compiled_loop_enabled, divergence_reason
from vlctrl.sim.mujoco_warnings import capture_mujoco_warnings
from vlctrl.sim.runner import Prepared, run_prepared

__all__ = [
    "CHUNK_STEPS",
    "BatchRun",
    "SinkFactory",
    "batch_key",
    "combined_model",
    "max_batch_size",
    "reference_groups",
    "step_batch",
]

FloatArray = NDArray[np.float64]

_CHUNK_ELEMENTS = 2_000_000  # arms x links x CHUNK_STEPS of one recorded field (16 MB)
_MAX_BATCH = 128  # per-arm cost within 2 % of 256 arms; units short enough for progress


# What a batch hands each shard's chunks to: made for the shard's arms, in their order.
SinkFactory = Callable[[Sequence[Prepared]], ChunkSink]


@dataclass(frozen=True)
class BatchRun:
    """One scenario's outcome in a batch, as stepped (the pipeline scores it).

    Attributes:
        prepared: What ran.
        mode: ``"batched"``, or ``"single"`` if it was rerun alone (MuJoCo warned).
        loop: ``"compiled"`` or ``"python"``: which loop stepped it.
        status: ``"completed"`` or ``"diverged"`` (batched; a single run's is its recording's).
        reason: Why it stopped early (empty if it completed).
        wall_time_s: The arm's share of the batch's loop [s] (batched).
        sink: The sink its chunks went to (batched, if the batch was given sinks).
        row: Its arm's index in that sink.
        recording: Its own run's recording (single), else None.
    """

    prepared: Prepared
    mode: str
    loop: str
    status: str = "completed"
    reason: str = ""
    wall_time_s: float = 0.0
    sink: ChunkSink | None = None
    row: int = 0
    recording: Recording | None = None


def batch_key(scenario: Scenario) -> tuple[object, ...]:
    """What scenarios must share to run in one batch: the combined model's options and the steps.

    Link count, integrator, physics step, substeps, number of steps, gravity,
    the controller's kind and its PI, and whether the joints have friction.
    Gains, trajectories, link lengths, masses, joint inertia and damping,
    initial angles, metric windows and the other conditions may differ.
    """
    sim = scenario.sim
    return (
        scenario.arm.links,
        sim.integrator,
        sim.physics_dt,
        sim.substeps,
        sim.steps,
        scenario.arm.gravity_vector,
        scenario.controller.name,
        scenario.controller.pi,  # the continuous PI adds actuators to every arm
        scenario.conditions.friction_nm > 0,  # friction turns MuJoCo's constraint stage on
    )


def max_batch_size(links: int) -> int:
    """Most arms of ``links`` links in one batch (bounds the chunk buffers to ~16 MB each)."""
    return max(1, min(_MAX_BATCH, _CHUNK_ELEMENTS // (CHUNK_STEPS * links)))


def _has_constraints(model: mujoco.MjModel) -> bool:
    contacts = not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    return bool(
        contacts
        or model.jnt_limited.any()
        or model.dof_frictionloss.any()
        or model.neq
        or model.ntendon
    )


def _options(spec: mujoco.MjSpec) -> tuple[object, ...]:
    option = spec.option
    return (
        option.timestep,
        int(option.integrator),
        tuple(option.gravity),
        option.disableflags,
        option.enableflags,
    )


def combined_model(mjcfs: Sequence[str]) -> mujoco.MjModel:
    """One MjModel holding each MJCF's arm, side by side, arm b's joints at qpos[b*N:(b+1)*N].

    Options (step, integrator, gravity, flags) are the first arm's; the others
    must agree (`batch_key`). Geoms and sites are left out: with contacts off
    and inertias given they do not enter the dynamics, and the kinematics of
    every step is then ~10 % cheaper. MuJoCo's automatic reset is disabled,
    since one arm's bad state must not reset the others, and so is the
    constraint stage when the arms have no constraints (it would do nothing).
    """
    if not mjcfs:
        raise ConfigError("a batch needs at least one arm")
    spec = mujoco.MjSpec()
    first = mujoco.MjSpec.from_string(mjcfs[0])
    spec.option.timestep = first.option.timestep
    spec.option.integrator = first.option.integrator
    spec.option.gravity = first.option.gravity
    spec.option.disableflags = first.option.disableflags | mujoco.mjtDisableBit.mjDSBL_AUTORESET
    spec.option.enableflags = first.option.enableflags
    spec.nuserdata = first.nuserdata  # the continuous PI's callback mark (0 otherwise)
    for index, mjcf in enumerate(mjcfs):
        child = mujoco.MjSpec.from_string(mjcf)
        if _options(child) != _options(first):
            raise ConfigError(f"arm {index} of a batch has other MuJoCo options than arm 0")
        for element in [*child.geoms, *child.sites, *child.keys]:
            child.delete(element)
        spec.worldbody.add_frame().attach_body(child.body("link1"), f"arm{index}_", "")
    with capture_mujoco_warnings() as warnings:
        model = spec.compile()
    if warnings:  # an attach conflict: the arms disagree on something the model holds once
        raise ConfigError(f"the arms of a batch cannot share a model: {warnings[0].strip()}")
    if not _has_constraints(model):
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    links = model.nq // len(mjcfs)
    actuators = model.nu // len(mjcfs)
    for index in range(len(mjcfs)):
        for joint in range(links):
            name = f"arm{index}_joint{joint + 1}"
            if model.joint(name).qposadr[0] != index * links + joint:
                raise ConfigError(f"combined model: joint {name} is not where the batch expects")
            if model.actuator(f"arm{index}_motor{joint + 1}").id != index * actuators + joint:
                raise ConfigError(f"combined model: motor of {name} is not where expected")
    return model


# ---------------------------------------------------------------------------
# The engine


def reference_groups(
    references: Sequence[Trajectory],
) -> list[tuple[Trajectory, NDArray[np.intp]]]:
    """Each distinct reference with its arms (ascending): evaluated once per chunk for them all.

    Arms whose references give the same numbers (a sweep's gains on one path)
    share one evaluation (`Trajectory.evaluation_key`).
    """
    groups: dict[object, list[int]] = {}
    for b, reference in enumerate(references):
        groups.setdefault(reference.evaluation_key(), []).append(b)
    return [(references[arms[0]], np.array(arms)) for arms in groups.values()]


class _Shard:
    """Some arms of a batch in one combined model: stepped and judged on their own.

    Nothing is shared between shards, so each can run on its own thread, and
    an arm's numbers do not depend on which shard it is in.
    """

    def __init__(self, prepared: Sequence[Prepared], laws: Sequence[Law] | None) -> None:
        self.prepared = prepared
        first = prepared[0].scenario
        arms = len(prepared)
        self.links = links = first.arm.links
        self.steps = first.sim.steps
        self.dt = first.sim.dt
        self.times = np.arange(self.steps, dtype=np.float64) * self.dt
        self.lengths = np.array([p.scenario.arm.lengths for p in prepared])[:, None, :]
        self.model = combined_model([p.mjcf for p in prepared])
        self.data = mujoco.MjData(self.model)
        initial = np.stack([initial_qpos(p.model) for p in prepared])
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = initial.ravel()
        mujoco.mj_forward(self.model, self.data)
        controllers = [p.controller for p in prepared]
        stacked = _stack(controllers) if laws is None else None
        if stacked is not None:
            stacked.reset(initial.copy(), np.zeros_like(initial))
        self.arms = ArmSet(
            self.model,
            self.data,
            controllers,
            laws=laws,
            substeps=first.sim.substeps,
            isolate=True,
            stacked=stacked,
            references=[p.reference for p in prepared],
            conditions=[p.scenario.conditions for p in prepared],
            lengths=self.lengths[:, 0],
        )
        self.stop_step = np.full(arms, self.steps, dtype=np.int64)
        self.sink: ChunkSink | None = None  # what each chunk is handed to once stepped
        chunk = min(CHUNK_STEPS, self.steps)
        # The records are ``(B, rows, .)`` views of steps-first memory: a row of every arm is
        # side by side, where the loop writes it and where the scores read it (steps first).
        self.q_rec = _steps_first(arms, chunk, links)
        self.qd_rec = _steps_first(arms, chunk, links)
        self.tau_rec = _steps_first(arms, chunk, links)
        # Nothing reads a batch's diagnostics: the laws write none (a row for the loop's type).
        self.diag = None if laws is None else np.zeros((arms, 1, laws[0].diagnostics_size))
        width = 0 if laws is None else laws[0].tip_dim  # (the Python loop reads no v_ref)
        self.v_ref = _steps_first(arms, chunk, width)
        # The tip positions the compiled loop records for the scores, if its laws' lengths are
        # the arms' (they are each arm's own); otherwise numpy's `tip_position` of q_rec.
        self.tip_rec: FloatArray | None = None
        if laws is not None and all(
            np.array_equal(law.link_lengths, lengths)
            for law, lengths in zip(laws, self.lengths[:, 0], strict=True)
        ):
            self.tip_rec = _steps_first(arms, chunk, width)
        self.reference_groups = reference_groups([p.reference for p in prepared])
        self.cancelled = False

    def run(self) -> None:
        """Every chunk of the run (until `cancelled`), each handed to the sink once stepped."""
        for first in range(0, self.steps, CHUNK_STEPS):
            if self.cancelled or not self.run_chunk(first):
                return

    def run_chunk(self, first: int) -> bool:
        """Step the chunk from step ``first`` and hand it on; False if no arm is left running."""
        arms = self.arms
        rows = min(CHUNK_STEPS, self.steps - first)
        scored = arms.active.copy()
        arms.stop_row[:] = rows
        self.run_rows(first, rows)
        scored &= ~arms.redo
        stopped = scored & ~arms.active
        self.stop_step[stopped] = first + arms.stop_row[stopped]
        if self.sink is not None:
            tip = None if self.tip_rec is None else self.tip_rec[:, :rows]
            self.sink.add(
                Chunk(
                    first=first,
                    t=self.times[first : first + rows],
                    q=self.q_rec[:, :rows],
                    tau=self.tau_rec[:, :rows],
                    tip=tip,
                    valid_rows=np.where(scored, arms.stop_row, 0),
                )
            )
        return bool(arms.active.any())

    def run_rows(self, first: int, rows: int) -> None:
        """Step rows 0..rows-1 of the chunk starting at step ``first``, recording q, qd and tau."""
        t = self.times[first : first + rows]
        if self.arms.laws is not None:
            rows_first = self.v_ref.transpose(1, 0, 2)  # as the memory is
            for reference, group in self.reference_groups:
                running = group[self.arms.active[group]]
                if running.size:
                    index = _index(running, self.arms.arms)
                    rows_first[:rows, index] = reference.velocity(t)[:, None, :]
        done = 0
        while done < rows:
            done, warned = self.arms.run_rows(
                first=done, last=rows, t=t, q=self.q_rec, qd=self.qd_rec, tau=self.tau_rec,
                v_ref=self.v_ref, diag=self.diag, tip=self.tip_rec, row0=first,
            )  # fmt: skip
            if warned:
                self.on_warning(done - 1)
            elif done < rows:  # no arm is left
                return

    def warm_up(self) -> None:
        """Compile (or load from numba's cache) the compiled loop, so that timings exclude it."""
        if self.arms.laws is not None:  # the arrays `run_rows` passes: the same compiled types
            self.arms.run_rows(first=0, last=0, t=self.times,
                               q=self.q_rec, qd=self.qd_rec, tau=self.tau_rec, v_ref=self.v_ref,
                               diag=self.diag, tip=self.tip_rec)  # fmt: skip

    def on_warning(self, row: int) -> None:
        """MuJoCo warned in ``row``: the arm to blame is redone alone.

        MuJoCo warns about a NaN or a value beyond mjMAXVAL in qpos, qvel,
        qacc or ctrl; with the automatic reset off such an arm keeps its bad
        state, which only its own joints see. It is put back at rest with no
        torque, so that it warns no more. RK4 checks the acceleration at its
        intermediate stages too, so the arm to blame may show no such value
        after the step: then it is the one accelerating hardest. Should that
        be a healthy arm, its rerun alone gives its numbers all the same, and a
        warning on the next step finds the next.
        """
        arms = self.arms
        bad = np.zeros(arms.arms, dtype=bool)
        state = (arms.qpos, arms.qvel, self.data.qacc, self.q_rec[:, row], self.tau_rec[:, row])
        with np.errstate(invalid="ignore"):
            for values in state:
                bad |= ~np.all(np.abs(values.reshape(arms.arms, -1)) <= MJ_MAXVAL, axis=1)
            culprits = bad & arms.active
            if not culprits.any() and arms.active.any():
                qacc = np.abs(self.data.qacc.reshape(arms.arms, -1)).max(axis=1)
                qacc = np.where(np.isnan(qacc), np.inf, qacc)
                culprits[np.argmax(np.where(arms.active, qacc, -1.0))] = True
        arms.stop(bad | culprits)
        arms.redo[culprits] = True

    def outcome(self, b: int) -> tuple[str, str]:
        """Arm ``b``'s status and reason: completed, or diverged at the step it stopped."""
        steps = int(self.stop_step[b])
        if steps < self.steps:
            return "diverged", divergence_reason("torque", float(self.times[steps]))
        return "completed", ""


def _index(arms_: NDArray[np.intp], arms: int) -> NDArray[np.intp] | slice:
    """``arms_`` (ascending arm indices) as an index, a slice if it is every one of ``arms``."""
    return slice(None) if arms_.size == arms else arms_


def _steps_first(arms: int, rows: int, width: int) -> FloatArray:
    """Zeros ``(arms, rows, width)``, laid out in memory as ``(rows, arms, width)``."""
    return np.zeros((rows, arms, width)).transpose(1, 0, 2)


def _stack(controllers: Sequence[Controller]) -> Controller | None:
    """The controllers as one over the batch axis, if their class offers ``stack`` (see above)."""
    kind = type(controllers[0])
    stack = getattr(kind, "stack", None)
    if stack is None or len(controllers) < 2 or any(type(c) is not kind for c in controllers):
        return None
    stacked: Controller = stack(controllers)
    return stacked


def step_batch(
    prepared: Sequence[Prepared],
    sinks: SinkFactory | None = None,
    *,
    threads: int = 1,
    compiled: bool = True,
) -> list[BatchRun]:
    """Step prepared scenarios that share a `batch_key` together; outcomes in input order.

    Args:
        prepared: The scenarios, from `vlctrl.sim.runner.prepare`; their
            controllers are reset here.
        sinks: Makes, for each shard's arms, what its chunks are handed to
            (`vlctrl.pipeline.run_batch` gives the metrics); None keeps nothing.
        threads: Shards (combined models) stepped on parallel threads, the
            arms split evenly among them. Only the compiled loop releases the
            GIL; other controllers run in one shard.
        compiled: Run the compiled laws in the compiled loop, as single runs do.
            False asks every controller for its numpy torques instead, as a
            single run with ``compiled=False`` does.

    Raises:
        ConfigError: if the scenarios do not share a batch key.
    """
    if not prepared:
        return []
    if len({batch_key(p.scenario) for p in prepared}) != 1:
        raise ConfigError("run_batch: the scenarios differ in what a batch must share (batch_key)")
    for p in prepared:
        p.controller.reset(initial_qpos(p.model), np.zeros(p.model.nv))
    laws = [p.controller.compiled() for p in prepared] if compiled else []
    fast = [law for law in laws if law is not None]
    if fast and len(fast) < len(prepared):  # some arms have a compiled law: two batches
        by_arm: dict[int, BatchRun] = {}
        for has_law in (True, False):
            group = [b for b, law in enumerate(laws) if (law is not None) == has_law]
            by_arm.update(
                zip(
                    group,
                    step_batch([prepared[b] for b in group], sinks, threads=threads),
                    strict=True,
                )
            )
        return [by_arm[b] for b in range(len(prepared))]
    use_laws = (
        len(fast) == len(prepared)
        and len({law.layout for law in fast}) == 1
        and compiled_loop_enabled()
    )
    parts = np.array_split(np.arange(len(prepared)), max(1, min(threads, len(prepared))))
    if not use_laws:
        parts = [np.arange(len(prepared))]
    shards: list[_Shard] = []
    with capture_mujoco_warnings(), contextlib.ExitStack() as callbacks:
        for part in parts:
            subset = [prepared[b] for b in part]
            shards.append(_Shard(subset, [fast[b] for b in part] if use_laws else None))
            callbacks.enter_context(shards[-1].arms.callback())
            shards[-1].sink = None if sinks is None else sinks(subset)
        for shard in shards:  # (a shard of one arm has arrays of another layout than the rest)
            shard.warm_up()
        start = time.perf_counter()  # as a single run's wall time: the loop alone
        if len(shards) == 1:
            shards[0].run()
        else:
            with ThreadPoolExecutor(len(shards)) as pool:
                jobs = [pool.submit(shard.run) for shard in shards]
                try:
                    for job in jobs:
                        job.result()
                except BaseException:  # Ctrl-C, or a shard failed: the others stop at a chunk's end
                    for shard in shards:
                        shard.cancelled = True
                    raise
    share = (time.perf_counter() - start) / len(prepared)
    runs: list[BatchRun] = []
    for shard in shards:
        for b, p in enumerate(shard.prepared):
            if shard.arms.redo[b]:  # a single run of it, as `vlctrl.sim.runner.run_prepared`
                recording = run_prepared(p, compiled=compiled)
                runs.append(BatchRun(p, "single", recording.loop, recording=recording))
            else:
                status, reason = shard.outcome(b)
                runs.append(
                    BatchRun(p, "batched", shard.arms.loop, status, reason, share, shard.sink, b)
                )
    return runs
