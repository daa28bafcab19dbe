"""Batched closed-loop runs: many scenarios' arms in one MjModel, stepped and scored together.

A sweep runs many scenarios that differ only in gains, trajectories, link
lengths or masses. Stepping each alone pays MuJoCo's fixed cost per `mj_step`
call for three bodies; here the arms of a batch are placed side by side in one
MjModel (`combined_model`), where they do not interact (no contacts, no
constraints), so one `mj_step` advances all of them. The physics of every arm
is then bit for bit that of its own model: the mass matrix is block diagonal
and every stage of the step works on each arm's joints alone
(tests/test_batch.py checks this).

Controllers:

- the tip-PI laws (virtual-link, jacobian-transpose: those offering
  `Controller.compiled`) run in a numba loop over the arms between MuJoCo
  steps, `vlctrl.control.kernels.tip_pi_law` for each, the whole chunk in compiled
  code that calls ``mj_step`` by symbol without the GIL, so the shards of a
  batch (one combined model each) step on separate threads;
- any other `Controller` is asked for each arm's torques in turn
  (``torques(t, q(N,), qd(N,))``, exactly as in a single run), with the
  physics still batched. A controller class may instead offer a classmethod
  ``stack(controllers) -> Controller`` that makes one controller of several
  of its instances (each with its own gains and reference), whose
  ``torques(t, q(B,N), qd(B,N))`` gives row b exactly as ``controllers[b]``
  would; the batch then asks it once a step for every arm.

Runs are scored while they step (`vlctrl.results.metrics`' numbers, over chunks of
`CHUNK_STEPS` steps, so that memory does not grow with the duration; the
references are evaluated per chunk too) and give the `Metrics` of a single
run of the same scenario: the same steps, torques and errors, accumulated in
the same order; ``wall_time_s`` is the arm's share of the batch's loop. An
arm's numbers depend only on its own scenario, never on which arms share its
batch or shard.

Divergence: an arm whose controller returns a non-finite torque stops there,
as a single run does. MuJoCo's warnings and its checks act on the whole
combined model (a huge ctrl in one arm zeroes every arm's ctrl), so an arm
whose torque exceeds MuJoCo's limit, or whose state makes MuJoCo warn, is
taken out of the model (put at rest, no torque; the automatic reset is off)
and rerun alone, as `vlctrl.sim.runner.run_scenario` runs it: its status, reason
and numbers are exactly a single run's.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import mujoco
import numba
import numpy as np
from numba import types
from numpy.typing import NDArray

from vlctrl.arm.kinematics import tip_position
from vlctrl.control.base import Controller
from vlctrl.control.kernels import tip_pi_law
from vlctrl.errors import ConfigError
from vlctrl.results.metrics import Metrics, compute_metrics, window_mask
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.compiled import (  # loads libmujoco (for mj_step)
    CompiledLaw,
    compiled_loop_available,
)
from vlctrl.sim.loop import capture_mujoco_warnings, run_closed_loop
from vlctrl.sim.runner import Prepared

__all__ = [
    "CHUNK_STEPS",
    "BatchRun",
    "batch_key",
    "combined_model",
    "max_batch_size",
    "run_batch",
]

FloatArray = NDArray[np.float64]

CHUNK_STEPS = 1000  # control steps per chunk: references evaluated, runs scored, once per chunk
_CHUNK_ELEMENTS = 2_000_000  # arms x links x CHUNK_STEPS of one recorded field (16 MB)
_MAX_BATCH = 128  # per-arm cost within 2 % of 256 arms; units short enough for progress
_MJ_MAXVAL = 1e10  # MuJoCo's mjMAXVAL: a state beyond it (or NaN) makes mj_step warn

# mj_step(const mjModel*, mjData*), as vlctrl.compiled calls it: by name in libmujoco
_mj_step = types.ExternalFunction("mj_step", types.void(types.intp, types.intp))


@dataclass(frozen=True)
class BatchRun:
    """One scenario's outcome in a batch.

    Attributes:
        prepared: What ran.
        metrics: Its metrics, those of a single run of the same scenario.
        mode: ``"batched"``, or ``"single"`` if it was rerun alone (MuJoCo warned).
    """

    prepared: Prepared
    metrics: Metrics
    mode: str


def batch_key(scenario: Scenario) -> tuple[object, ...]:
    """What scenarios must share to run in one batch: the combined model's options and the steps.

    Link count, integrator, physics step, substeps, number of steps, gravity
    and the controller's kind. Gains, trajectories, link lengths, masses,
    joint inertia and damping, initial angles and metric windows may differ.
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
    for index in range(len(mjcfs)):
        for joint in range(links):
            name = f"arm{index}_joint{joint + 1}"
            if model.joint(name).qposadr[0] != index * links + joint:
                raise ConfigError(f"combined model: joint {name} is not where the batch expects")
            if model.actuator(f"arm{index}_motor{joint + 1}").id != index * links + joint:
                raise ConfigError(f"combined model: motor of {name} is not where expected")
    return model


# ---------------------------------------------------------------------------
# Compiled kernels


@numba.njit(cache=True, nogil=True)
def _run_tip_pi_rows(
    params,
    state,
    model_ptr,
    data_ptr,
    qpos,
    qvel,
    ctrl,
    initial,
    warnings,
    v_ref,
    first,
    last,
    substeps,
    active,
    stop_row,
    redo,
    q_rec,
    tau_rec,
    diag,
):
    # Rows first..last-1 of a chunk for every active arm. An arm whose torque is
    # not finite leaves `active` with its row in `stop_row`; one whose torque
    # MuJoCo would warn about (beyond mjMAXVAL) also, marked in `redo`. Returns
    # (rows done, whether MuJoCo warned), stopping after the row in which it warned.
    warned_before = 0
    for w in range(warnings.shape[0]):
        warned_before += warnings[w]
    arms, links = qpos.shape
    for j in range(first, last):
        for b in range(arms):
            if not active[b]:
                continue
            for i in range(links):
                q_rec[b, j, i] = qpos[b, i]
            tip_pi_law(
                params[b], state[b], v_ref[b, j], q_rec[b, j], qvel[b], tau_rec[b, j], diag[b]
            )
            total = 0.0
            for i in range(links):
                total += tau_rec[b, j, i]
            huge = False
            for i in range(links):
                huge = huge or abs(tau_rec[b, j, i]) > _MJ_MAXVAL
            if huge or not np.isfinite(total):
                # MuJoCo would zero every arm's ctrl for a huge one: keep it out of the
                # model, and the arm at rest, where it cannot make MuJoCo warn.
                active[b] = False
                stop_row[b] = j
                redo[b] = huge and np.isfinite(total)
                for i in range(links):
                    ctrl[b, i] = 0.0
                    qpos[b, i] = initial[b, i]
                    qvel[b, i] = 0.0
                continue
            for i in range(links):
                ctrl[b, i] = tau_rec[b, j, i]
        for _ in range(substeps):
            _mj_step(model_ptr, data_ptr)
        warned = 0
        for w in range(warnings.shape[0]):
            warned += warnings[w]
        if warned != warned_before:
            return j + 1, True
    return last, False


@numba.njit(cache=True, nogil=True)
def _accumulate(
    error, tau, rows, in_window, error_max, error_sumsq, window_count, tau_max, tau_sumsq
):
    # Running max |x| and sum of x^2, row after row as numpy's reductions over
    # axis 0 do; a NaN, once seen, stays (np.max propagates it).
    arms = error.shape[0]
    for b in range(arms):
        for j in range(rows[b]):
            if in_window[b, j]:
                for a in range(2):
                    value = error[b, j, a]
                    magnitude = abs(value)
                    if error_max[b, a] == error_max[b, a] and not magnitude <= error_max[b, a]:
                        error_max[b, a] = magnitude
                    error_sumsq[b, a] += value * value
                window_count[b] += 1
            for i in range(tau.shape[2]):
                value = tau[b, j, i]
                magnitude = abs(value)
                if tau_max[b, i] == tau_max[b, i] and not magnitude <= tau_max[b, i]:
                    tau_max[b, i] = magnitude
                tau_sumsq[b, i] += value * value


# ---------------------------------------------------------------------------
# The engine


def _initial_qpos(model: mujoco.MjModel) -> FloatArray:
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "initial")
    if key < 0:
        raise ConfigError("the model has no keyframe named 'initial'")
    return np.array(model.key_qpos[key], dtype=float)


@dataclass
class _Scores:
    """Per-arm running max |x| and sums of x^2 (`vlctrl.results.metrics.compute_metrics`)."""

    error_max: FloatArray
    error_sumsq: FloatArray
    window_count: NDArray[np.int64]
    tau_max: FloatArray
    tau_sumsq: FloatArray

    @classmethod
    def zeros(cls, arms: int, links: int) -> _Scores:
        return cls(
            error_max=np.zeros((arms, 2)),
            error_sumsq=np.zeros((arms, 2)),
            window_count=np.zeros(arms, dtype=np.int64),
            tau_max=np.zeros((arms, links)),
            tau_sumsq=np.zeros((arms, links)),
        )


class _Shard:
    """Some arms of a batch in one combined model: stepped, scored and judged on their own.

    Nothing is shared between shards, so each can run on its own thread, and
    an arm's numbers do not depend on which shard it is in.
    """

    def __init__(self, prepared: Sequence[Prepared]) -> None:
        self.prepared = prepared
        first = prepared[0].scenario
        self.arms = arms = len(prepared)
        self.links = links = first.arm.links
        self.steps = first.sim.steps
        self.substeps = first.sim.substeps
        self.dt = first.sim.dt
        self.times = np.arange(self.steps, dtype=np.float64) * self.dt
        self.lengths = np.array([p.scenario.arm.lengths for p in prepared])[:, None, :]
        self.windows = [p.scenario.sim.resolved_window() for p in prepared]
        self.model = combined_model([p.mjcf for p in prepared])
        self.data = mujoco.MjData(self.model)
        self.qpos = self.data.qpos.reshape(arms, links)
        self.qvel = self.data.qvel.reshape(arms, links)
        self.ctrl = self.data.ctrl.reshape(arms, links)
        self.warnings = np.asarray(self.data.warning.number)
        self.initial = np.stack([_initial_qpos(p.model) for p in prepared])
        mujoco.mj_resetData(self.model, self.data)
        self.qpos[:] = self.initial
        mujoco.mj_forward(self.model, self.data)
        self.active = np.ones(arms, dtype=np.bool_)
        self.redo = np.zeros(arms, dtype=np.bool_)
        self.stop_step = np.full(arms, self.steps, dtype=np.int64)
        self.scores = _Scores.zeros(arms, links)
        chunk = min(CHUNK_STEPS, self.steps)
        self.q_rec = np.zeros((arms, chunk, links))
        self.tau_rec = np.zeros((arms, chunk, links))
        self.chunk_stop = np.zeros(arms, dtype=np.int64)
        self.cancelled = False

    def run(self) -> None:
        """Every chunk of the run (until `cancelled`), then `metrics` has each arm's numbers."""
        for first in range(0, self.steps, CHUNK_STEPS):
            if self.cancelled:
                return
            rows = min(CHUNK_STEPS, self.steps - first)
            scored = self.active.copy()
            self.chunk_stop[:] = rows
            self.run_rows(first, rows)
            scored &= ~self.redo
            stopped = scored & ~self.active
            self.stop_step[stopped] = first + self.chunk_stop[stopped]
            self.score(first, rows, np.where(scored, self.chunk_stop, 0))
            if not self.active.any():
                break

    def run_rows(self, first: int, rows: int) -> None:
        """Step rows 0..rows-1 of the chunk starting at step ``first``, recording q and tau."""
        raise NotImplementedError

    def warm_up(self) -> None:
        """Compile (or load from numba's cache) the kernels, so that timings exclude it."""
        self.score(0, 0, np.zeros(self.arms, dtype=np.int64))

    def on_warning(self, row: int) -> None:
        """MuJoCo warned in ``row``: the arms to blame are redone alone (all, if none is found).

        MuJoCo warns about a NaN or a value beyond mjMAXVAL in qpos, qvel,
        qacc or ctrl; with the automatic reset off such an arm keeps its bad
        state, which only its own joints see. It is put back at rest with no
        torque, so that it warns no more.
        """
        bad = np.zeros(self.arms, dtype=bool)
        state = (self.qpos, self.qvel, self.data.qacc, self.q_rec[:, row], self.tau_rec[:, row])
        with np.errstate(invalid="ignore"):
            for values in state:
                bad |= ~np.all(np.abs(values.reshape(self.arms, -1)) <= _MJ_MAXVAL, axis=1)
        self.stop(bad)
        culprits = bad & self.active
        if not bad.any():
            culprits = self.active.copy()
            self.stop(culprits)
        self.active[culprits] = False
        self.redo[culprits] = True

    def stop(self, arms: NDArray[np.bool_]) -> None:
        """Put arms at rest with no torque, where they cannot make MuJoCo warn."""
        self.qpos[arms] = self.initial[arms]
        self.qvel[arms] = 0.0
        self.data.qacc_warmstart.reshape(self.arms, self.links)[arms] = 0.0
        self.ctrl[arms] = 0.0

    def score(self, first: int, rows: int, valid_rows: NDArray[np.int64]) -> None:
        """Add the chunk's first ``valid_rows[b]`` rows of each arm to its scores."""
        t = self.times[first : first + rows]
        in_window = np.stack([window_mask(t, window, self.dt) for window in self.windows])
        error = np.zeros((self.arms, rows, 2))
        scored = np.flatnonzero(in_window.any(axis=0))
        if scored.size:  # the tip error only where some arm's window is
            span = slice(int(scored[0]), int(scored[-1]) + 1)
            positions = np.stack([p.reference.position(t[span]) for p in self.prepared])
            error[:, span] = positions - tip_position(self.lengths, self.q_rec[:, span])
        s = self.scores
        _accumulate(
            error,
            self.tau_rec[:, :rows],
            valid_rows,
            in_window,
            s.error_max,
            s.error_sumsq,
            s.window_count,
            s.tau_max,
            s.tau_sumsq,
        )

    def metrics(self, b: int, wall_time_s: float) -> Metrics:
        """Arm ``b``'s metrics, as `vlctrl.results.metrics.compute_metrics` gives a single run."""
        s = self.scores
        steps = int(self.stop_step[b])
        count = int(s.window_count[b])
        nan = float("nan")
        max_abs = s.error_max[b] * 1e3 if count else np.full(2, nan)
        rms = np.sqrt(s.error_sumsq[b] / count) * 1e3 if count else np.full(2, nan)
        peak = s.tau_max[b] if steps else np.full(self.links, nan)
        rms_tau = np.sqrt(s.tau_sumsq[b] / steps) if steps else np.full(self.links, nan)
        diverged = steps < self.steps
        reason = (
            f"controller returned a non-finite torque at t = {self.times[steps]:.4f} s"
            if diverged
            else ""
        )
        return Metrics(
            max_abs_error_mm={"x": float(max_abs[0]), "y": float(max_abs[1])},
            rms_error_mm={"x": float(rms[0]), "y": float(rms[1])},
            peak_torque_nm=[float(v) for v in peak],
            rms_torque_nm=[float(v) for v in rms_tau],
            window_s=self.windows[b],
            samples_in_window=count,
            diverged=diverged,
            status="diverged" if diverged else "completed",
            reason=reason,
            wall_time_s=wall_time_s,
        )


class _TipPiShard(_Shard):
    """Tip-PI laws: a chunk runs in `_run_tip_pi_rows`, without the GIL."""

    def __init__(self, prepared: Sequence[Prepared], laws: Sequence[CompiledLaw]) -> None:
        super().__init__(prepared)
        self.params = np.stack([law.params for law in laws])
        self.state = np.stack([law.state for law in laws])
        self.diag = np.zeros((self.arms, laws[0].diagnostics_size))
        self.v_ref = np.zeros((self.arms, self.q_rec.shape[1], 2))

    def warm_up(self) -> None:
        super().warm_up()
        self.run_rows(0, 0)

    def run_rows(self, first: int, rows: int) -> None:
        t = self.times[first : first + rows]
        for b, p in enumerate(self.prepared):
            if self.active[b]:
                self.v_ref[b, :rows] = p.reference.velocity(t)
        done = 0
        while True:
            done, warned = _run_tip_pi_rows(
                self.params,
                self.state,
                self.model._address,
                self.data._address,
                self.qpos,
                self.qvel,
                self.ctrl,
                self.initial,
                self.warnings,
                self.v_ref,
                done,
                rows,
                self.substeps,
                self.active,
                self.chunk_stop,
                self.redo,
                self.q_rec,
                self.tau_rec,
                self.diag,
            )
            if warned:
                self.on_warning(done - 1)
            if done >= rows:
                break


class _ControllerShard(_Shard):
    """Any controller: torques from `Controller.torques`, per arm or for all arms at once."""

    def __init__(self, prepared: Sequence[Prepared]) -> None:
        super().__init__(prepared)
        self.qd_rec = np.zeros_like(self.q_rec)
        self.stacked = _stack([p.controller for p in prepared])
        if self.stacked is not None:
            self.stacked.reset(self.initial.copy(), np.zeros_like(self.initial))

    def run_rows(self, first: int, rows: int) -> None:
        for j in range(rows):
            t = float(self.times[first + j])
            self.q_rec[:, j] = self.qpos
            self.qd_rec[:, j] = self.qvel
            active = np.flatnonzero(self.active).tolist()
            if self.stacked is not None:
                self.tau_rec[:, j] = self.stacked.torques(t, self.q_rec[:, j], self.qd_rec[:, j])
            else:
                for b in active:
                    controller = self.prepared[b].controller
                    self.tau_rec[b, j] = controller.torques(t, self.q_rec[b, j], self.qd_rec[b, j])
            for b in active:
                tau = self.tau_rec[b, j]
                finite = math.isfinite(float(np.sum(tau)))
                huge = finite and not np.all(np.abs(tau) <= _MJ_MAXVAL)
                if huge or not finite:  # see _run_tip_pi_rows
                    self.active[b] = False
                    self.chunk_stop[b] = j
                    self.redo[b] = huge
                    self.stop(np.arange(self.arms) == b)
            self.ctrl[:] = np.where(self.active[:, None], self.tau_rec[:, j], 0.0)
            before = int(self.warnings.sum())
            mujoco.mj_step(self.model, self.data, self.substeps)
            if int(self.warnings.sum()) != before:
                self.on_warning(j)


def _stack(controllers: Sequence[Controller]) -> Controller | None:
    """The controllers as one over the batch axis, if their class offers ``stack`` (see above)."""
    kind = type(controllers[0])
    stack = getattr(kind, "stack", None)
    if stack is None or len(controllers) < 2 or any(type(c) is not kind for c in controllers):
        return None
    stacked: Controller = stack(controllers)
    return stacked


def run_batch(
    prepared: Sequence[Prepared], *, threads: int = 1, compiled: bool = True
) -> list[BatchRun]:
    """Run prepared scenarios that share a `batch_key` together; results in input order.

    Args:
        prepared: The scenarios, from `vlctrl.sim.runner.prepare`; their
            controllers are reset here.
        threads: Shards (combined models) stepped on parallel threads, the
            arms split evenly among them. Only the compiled laws release the
            GIL; other controllers run in one shard.
        compiled: Run the tip-PI laws in compiled code, as single runs do.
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
        p.controller.reset(_initial_qpos(p.model), np.zeros(p.model.nv))
    laws = [p.controller.compiled() for p in prepared] if compiled else []
    fast = [law for law in laws if law is not None]
    if fast and len(fast) < len(prepared):  # some arms have a compiled law: two batches
        by_arm: dict[int, BatchRun] = {}
        for has_law in (True, False):
            group = [b for b, law in enumerate(laws) if (law is not None) == has_law]
            by_arm.update(
                zip(group, run_batch([prepared[b] for b in group], threads=threads), strict=True)
            )
        return [by_arm[b] for b in range(len(prepared))]
    use_laws = (
        len(fast) == len(prepared)
        and len({law.params.shape for law in fast}) == 1
        and compiled_loop_available()
    )
    parts = np.array_split(np.arange(len(prepared)), max(1, min(threads, len(prepared))))
    if not use_laws:
        parts = [np.arange(len(prepared))]
    shards: list[_Shard] = []
    with capture_mujoco_warnings():
        for part in parts:
            subset = [prepared[b] for b in part]
            if use_laws:
                shards.append(_TipPiShard(subset, [fast[b] for b in part]))
            else:
                shards.append(_ControllerShard(subset))
        shards[0].warm_up()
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
            if shard.redo[b]:
                runs.append(BatchRun(p, _run_alone(p, compiled), "single"))
            else:
                runs.append(BatchRun(p, shard.metrics(b, share), "batched"))
    return runs


def _run_alone(prepared: Prepared, compiled: bool) -> Metrics:
    """A single run of ``prepared``, as `vlctrl.sim.runner.run_scenario` does it."""
    scenario = prepared.scenario
    recording = run_closed_loop(
        prepared.model,
        prepared.controller,
        scenario.sim.steps,
        reference=prepared.reference,
        substeps=scenario.sim.substeps,
        compiled=compiled,
    )
    return compute_metrics(
        recording, scenario.arm.lengths, prepared.reference, scenario.sim.resolved_window()
    )
