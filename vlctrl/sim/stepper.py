"""One arm stepped a control step at a time by torques from outside: the benchmark's loop, opened.

`ArmStepper` is what the Gymnasium environment (`vlctrl.envs`) steps. It is
not a second simulator: it runs the scenario's plant in the loop every run
uses (`vlctrl.sim.loop.ArmSet`, one row per call), with the scenario's
conditions applied by the same code: what the caller is shown is what a
controller would see (`ArmSet.seen_state`: delay, sensor noise), the torque
it gives is held over the step, clipped to the scenario's torque limits, and
the tip is pushed when the scenario pushes it. It records every step as
`vlctrl.sim.loop.run_closed_loop` does, so its `recording` is a run's: fed the
torques of the scenario's own controller and scored by the run pipeline
(`vlctrl.pipeline.runs.score_recording`), it gives the numbers of
``vlctrl run`` (tests/test_envs.py).
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlctrl.arm.kinematics import tip_position
from vlctrl.arm.model import reset_to_initial
from vlctrl.control.base import Controller
from vlctrl.errors import ConfigError
from vlctrl.recording import Recording
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.loop import ArmSet, divergence_reason
from vlctrl.sim.mujoco_warnings import capture_mujoco_warnings
from vlctrl.sim.runner import prepare_plant

__all__ = ["ArmStepper"]

FloatArray = NDArray[np.float64]


class _HeldTorque(Controller):
    """The loop's controller: whatever torque the caller gave for this step."""

    name = "held-torque"

    def __init__(self, links: int) -> None:
        self.tau = np.zeros(links)

    def reset(self, q: FloatArray, qd: FloatArray) -> None:
        self.tau = np.zeros_like(self.tau)

    def torques(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        return self.tau


class ArmStepper:
    """The scenario's arm, stepped one control step per `step` call.

    Args:
        scenario: Any scenario with a sampled controller (``pi = "tustin"``):
            its arm, plane, trajectory, step, integrator and conditions; its
            controller is not used (the caller gives the torques).

    Raises:
        ConfigError: for ``pi = "continuous"`` (no control step to hold a torque
            over), or a reference that leaves the arm's reach.
    """

    def __init__(self, scenario: Scenario) -> None:
        if scenario.controller.pi == "continuous":
            raise ConfigError(
                "the arm is stepped one held torque per control step, which pi = 'continuous' "
                "does not have (use pi = 'tustin')"
            )
        self.scenario = scenario
        self.plant = prepare_plant(scenario, pi_states=0)
        self.model = self.plant.model
        self.reference = self.plant.reference
        self.links = scenario.arm.links
        self.lengths = np.asarray(scenario.arm.lengths, dtype=float)
        self.steps = scenario.sim.steps
        self.dt = float(self.model.opt.timestep) * scenario.sim.substeps
        self.times = np.arange(self.steps, dtype=np.float64) * self.dt
        self.q = np.zeros((self.steps, self.links))
        self.qd = np.zeros((self.steps, self.links))
        self.tau = np.zeros((self.steps, self.links))
        self.data = mujoco.MjData(self.model)
        self.done = 0
        self.status = "completed"
        self.reason = ""
        self._held = _HeldTorque(self.links)
        self.arms = self._arm_set(scenario.conditions.seed)

    def _arm_set(self, seed: int) -> ArmSet:
        reset_to_initial(self.model, self.data)
        self._held.reset(self.data.qpos.copy(), self.data.qvel.copy())
        return ArmSet(
            self.model,
            self.data,
            [self._held],
            substeps=self.scenario.sim.substeps,
            conditions=[replace(self.scenario.conditions, seed=seed)],
        )

    def reset(self, seed: int | None = None) -> None:
        """Back to the initial state at t = 0; ``seed`` reseeds the noise (None: the scenario's)."""
        self.arms = self._arm_set(self.scenario.conditions.seed if seed is None else seed)
        self.done = 0
        self.status, self.reason = "completed", ""

    @property
    def t(self) -> float:
        """Time of the current state [s]."""
        return self.done * self.dt

    @property
    def finished(self) -> bool:
        """Whether the run is over: its duration is reached, or it diverged."""
        return self.status != "completed" or self.done >= self.steps

    def state(self) -> tuple[FloatArray, FloatArray]:
        """The true joint angles [rad] and rates [rad/s] now, ``(N,)`` each (copies)."""
        return self.arms.qpos[0].copy(), self.arms.qvel[0].copy()

    def seen(self) -> tuple[FloatArray, FloatArray]:
        """What a controller sees now: angles and rates late by the delay, with the noise."""
        if self.finished:
            return self.state()
        q, qd = self.arms.seen_state(self.done)
        return q[0], qd[0]

    def step(self, tau: ArrayLike) -> FloatArray:
        """Hold ``tau`` [N m] over one control step; return the torque applied (after the limits).

        A non-finite torque, or a step that makes MuJoCo warn, ends the run as
        diverged (`status`, `reason`), as in any run.

        Raises:
            ConfigError: ``tau`` is not N numbers, or the run is over.
        """
        if self.finished:
            raise ConfigError(f"the run is over ({self.status} at t = {self.t:g} s): reset it")
        torque = np.asarray(tau, dtype=float)
        if torque.shape != (self.links,):
            raise ConfigError(f"torques must be {self.links} numbers, got shape {torque.shape}")
        self._held.tau = torque
        k = self.done
        with capture_mujoco_warnings() as warnings:
            done, warned = self.arms.run_rows(
                first=k,
                last=k + 1,
                t=self.times,
                q=self.q[None],
                qd=self.qd[None],
                tau=self.tau[None],
            )
        self.done = done
        if not self.arms.active[0]:
            self.status, self.reason = "diverged", divergence_reason("torque", float(k * self.dt))
        elif warned:
            self.status = "diverged"
            self.reason = divergence_reason("warning", float(k * self.dt), warnings)
        return self.tau[k].copy()

    def tip_error(self) -> FloatArray:
        """Reference minus tip position now [m], ``(2,)``: the error the metrics score."""
        tip = tip_position(self.lengths, self.arms.qpos[0])
        return np.asarray(self.reference.position(self.t), dtype=float) - tip

    def recording(self) -> Recording:
        """What was stepped so far, as a run's `Recording` (views of the stepper's arrays)."""
        done = self.done
        return Recording(
            t=self.times[:done],
            q=self.q[:done],
            qd=self.qd[:done],
            tau=self.tau[:done],
            dt=self.dt,
            steps_planned=self.steps,
            status=self.status,
            reason=self.reason,
            loop="python",
        )
