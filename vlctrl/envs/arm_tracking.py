r"""``vlctrl/ArmTracking-v0``: the benchmark's tip-tracking task as a Gymnasium environment.

The environment is a scenario (any arm, plane, trajectory, step and
condition) run one control step per `ArmTrackingEnv.step` by
`vlctrl.sim.stepper.ArmStepper`, the loop every vlctrl run uses: driven by
the torques of ``vlctrl.make_controller(scenario)`` it gives the metrics of
``vlctrl.run(scenario)``.

Action: the joint torques [N m], ``(N,)`` float64, held over one control step
(``dt``), applied as given but for the scenario's torque limits (which clip
them as in any run). The action space's bounds are those limits, or
``max_torque`` (1 N m, the tuning rule's budget) where the scenario has none;
they say what a policy should emit, the environment does not clip to them.

Observation: ``(2N + 12,)`` float64, what a controller of the scenario sees
(its joint state late by the scenario's delay, with its sensor noise), at the
time ``t`` of the step about to be taken, in this order (`OBSERVATION_FIELDS`;
``split_observation`` names the parts):

=====================  =====  ============================================
``q``                  N      joint angles [rad]
``qd``                 N      joint rates [rad/s]
``tip``                2      tip position (x, y) [m], from the q seen
``tip_velocity``       2      tip velocity [m/s], J(q) qd seen
``reference``          2      reference tip position at t [m]
``reference_velocity`` 2      reference tip velocity at t [m/s]
``error``              2      reference - tip [m]
``velocity_error``     2      reference_velocity - tip_velocity [m/s]
=====================  =====  ============================================

Reward, per step: minus the true tip error after the step in mm, minus a
torque penalty, :math:`r = -10^3 \lVert e(t + dt) \rVert - w \lVert \tau \rVert^2`
with the torque applied [N m] and ``torque_weight`` w (0.01 mm per (N m)^2 by
default: 1 N m on one joint costs what 0.01 mm of error costs). The step on
which the run diverges is rewarded minus the arm's reach in mm instead.

Episodes: ``terminated`` when the run diverges (a non-finite torque, or a
step that makes MuJoCo warn), ``truncated`` at the scenario's duration.
``info`` (after `reset` too): ``t`` [s], ``q`` [rad] and ``qd`` [rad/s] the
true joint state, ``tip_error_m`` reference minus tip [m], ``tau`` the torque
applied over the last step [N m] (zeros after reset), ``status``
(``running``, ``completed``, ``diverged``) and ``reason``.

Rendering: ``render_mode="rgb_array"`` draws the arm, the reference path and
the reference point with matplotlib on its Agg canvas (no window).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from vlctrl.api import ScenarioSource, load_scenario
from vlctrl.arm.kinematics import joint_positions, tip_position
from vlctrl.errors import ConfigError
from vlctrl.pipeline.runs import score_recording
from vlctrl.recording import Recording
from vlctrl.results.metrics import Metrics
from vlctrl.scenario.bundled import bundled_dir
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.stepper import ArmStepper

__all__ = ["DEFAULT_SCENARIO", "OBSERVATION_FIELDS", "ArmTrackingEnv"]

FloatArray = NDArray[np.float64]

DEFAULT_SCENARIO = "case1_circle"  # the paper's Case I; any scenario file or mapping will do
OBSERVATION_FIELDS = (
    "q",
    "qd",
    "tip",
    "tip_velocity",
    "reference",
    "reference_velocity",
    "error",
    "velocity_error",
)
_MM = 1e3


RENDER_MODES = ("rgb_array",)


class ArmTrackingEnv(gym.Env[FloatArray, FloatArray]):
    """A scenario's arm as an environment: torques in, what a controller sees out.

    Args:
        scenario: A `vlctrl.Scenario`, a scenario TOML path or a mapping
            (default: the paper's Case I, ``scenarios/case1_circle.toml``).
        render_mode: None or ``"rgb_array"``.
        torque_weight: w of the reward's torque penalty [mm / (N m)^2].
        max_torque: The action space's bound [N m] where the scenario sets no
            torque limit.
        **overrides: Scenario overrides, as `vlctrl.load_scenario` takes them
            (``duration=1.0``, ``noise_q=1e-4``, ``trajectory="knot"``).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 30}  # noqa: RUF012 (gymnasium's)

    def __init__(
        self,
        scenario: ScenarioSource | None = None,
        *,
        render_mode: str | None = None,
        torque_weight: float = 0.01,
        max_torque: float = 1.0,
        **overrides: Any,
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        for what, value in (("torque_weight", torque_weight), ("max_torque", max_torque)):
            if not isinstance(value, int | float) or not np.isfinite(value) or value < 0:
                raise ConfigError(f"{what} must be a finite number >= 0, got {value!r}")
        if not max_torque > 0:
            raise ConfigError(f"max_torque must be positive, got {max_torque!r}")
        self.scenario: Scenario = _scenario(scenario, overrides)
        self.render_mode = render_mode
        self.torque_weight = float(torque_weight)
        self.stepper = ArmStepper(self.scenario)
        links = self.scenario.arm.links
        sizes = dict.fromkeys(OBSERVATION_FIELDS, 2) | {"q": links, "qd": links}
        self.observation_fields: dict[str, slice] = {}
        start = 0
        for name in OBSERVATION_FIELDS:
            self.observation_fields[name] = slice(start, start + sizes[name])
            start += sizes[name]
        limits = self.scenario.conditions.torque_limit_nm
        bound = np.broadcast_to(np.asarray(limits or (max_torque,), dtype=float), (links,))
        self.action_space = gym.spaces.Box(-bound, bound.copy(), dtype=np.float64)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (start,), dtype=np.float64)
        conditions = self.scenario.conditions
        self._blurred = conditions.noisy or conditions.delay_steps > 0
        self._episodes = 0
        self._last_tau = np.zeros(links)
        self._figure: Any = None

    # --- the episode

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """The initial state. ``seed`` seeds the sensor noise too.

        Without a seed, the first episode has the scenario's noise seed (so it
        is the scenario's run) and later ones draw theirs from ``np_random``.
        """
        super().reset(seed=seed)
        if seed is not None:
            noise_seed = int(seed)
        elif self._episodes == 0:
            noise_seed = self.scenario.conditions.seed
        else:
            noise_seed = int(self.np_random.integers(2**31 - 1))
        self._episodes += 1
        self.stepper.reset(seed=noise_seed)
        self._last_tau = np.zeros(self.scenario.arm.links)
        observation, error = self._observe()
        return observation, self._info(error)

    def step(self, action: FloatArray) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """Hold ``action`` [N m] over one control step."""
        self._last_tau = tau = self.stepper.step(action)
        observation, error = self._observe()
        diverged = self.stepper.status == "diverged"
        reward = -_MM * math.hypot(error[0], error[1]) - self.torque_weight * float(tau @ tau)
        if diverged or not math.isfinite(reward):
            reward = -_MM * float(np.sum(self.scenario.arm.lengths))  # the arm's reach, in mm
        truncated = not diverged and self.stepper.done >= self.stepper.steps
        return observation, reward, diverged, truncated, self._info(error)

    def _observe(self) -> tuple[FloatArray, FloatArray]:
        """The observation now, and the true tip error [m] (the same tip when nothing blurs it)."""
        stepper = self.stepper
        q, qd = stepper.seen()
        t = stepper.t
        points = joint_positions(stepper.lengths, q)
        tip = points[-1]
        lever = tip - points[:-1]  # joint i to the tip: J's column i turned back by 90 degrees
        tip_velocity = np.array([-(lever[:, 1] @ qd), lever[:, 0] @ qd])
        reference = np.asarray(stepper.reference.position(t), dtype=float)
        reference_velocity = np.asarray(stepper.reference.velocity(t), dtype=float)
        error = reference - tip
        observation = np.concatenate(
            [q, qd, tip, tip_velocity, reference, reference_velocity, error,
             reference_velocity - tip_velocity]
        )  # fmt: skip
        if self._blurred or stepper.finished:  # the controller's view is not the true state
            error = reference - tip_position(stepper.lengths, stepper.arms.qpos[0])
        return observation, error

    def _info(self, error: FloatArray) -> dict[str, Any]:
        stepper = self.stepper
        q, qd = stepper.state()
        return {
            "t": stepper.t,
            "q": q,
            "qd": qd,
            "tip_error_m": error.copy(),
            "tau": self._last_tau.copy(),
            "status": stepper.status if stepper.finished else "running",
            "reason": stepper.reason,
        }

    # --- the benchmark's view of the episode

    def split_observation(self, observation: FloatArray) -> dict[str, FloatArray]:
        """The named parts of an observation (`OBSERVATION_FIELDS`), as views."""
        return {name: observation[part] for name, part in self.observation_fields.items()}

    def recording(self) -> Recording:
        """The episode so far as a run's recording: one row per step taken."""
        return self.stepper.recording()

    def metrics(self) -> dict[str, Any]:
        """The episode's metrics as metrics.json holds them (`vlctrl.results.metrics.Metrics`)."""
        return self.episode_metrics().to_json()

    def episode_metrics(self) -> Metrics:
        """The episode's `Metrics`, scored as a run's over the scenario's window."""
        stepper = self.stepper
        return score_recording(stepper.scenario, stepper.reference, stepper.recording())

    # --- rendering

    def render(self) -> NDArray[np.uint8] | None:
        """An RGB image ``(H, W, 3)`` of the arm now, the reference path and point."""
        if self.render_mode is None:
            return None
        if self._figure is None:
            self._figure = _ArmFigure(self.stepper)
        image: NDArray[np.uint8] = self._figure.draw(self.stepper)
        return image

    def close(self) -> None:
        self._figure = None


def _scenario(source: ScenarioSource | None, overrides: dict[str, Any]) -> Scenario:
    if isinstance(source, Scenario) and not overrides:
        return source  # as built (its controller, unused here, need not be importable)
    if source is None:
        source = _default_scenario_path()
    return load_scenario(source, **overrides)


def _default_scenario_path() -> Path:
    """The bundled case1_circle.toml (a checkout's, or the copy inside an installed wheel)."""
    return bundled_dir() / f"{DEFAULT_SCENARIO}.toml"


class _ArmFigure:
    """The arm drawn on a matplotlib Agg canvas, its lines updated in place frame to frame."""

    def __init__(self, stepper: ArmStepper, size_px: int = 320) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 80
        self.figure = Figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        axes = self.figure.add_axes((0.17, 0.14, 0.78, 0.78))
        scenario = stepper.scenario
        times = np.linspace(0.0, scenario.sim.duration, 400)
        path = np.asarray(stepper.reference.position(times), dtype=float)
        axes.plot(path[:, 0], path[:, 1], color="tab:purple", linestyle="--", linewidth=1.0)
        reach = float(np.sum(stepper.lengths))
        axes.set_xlim(-reach * 1.05, reach * 1.05)
        axes.set_ylim(-reach * 1.05, reach * 1.05)
        axes.set_aspect("equal")
        axes.set_xlabel("x [m]")
        axes.set_ylabel("y [m]")
        (self.arm,) = axes.plot([], [], color="tab:blue", marker="o", markersize=3, linewidth=2)
        (self.target,) = axes.plot([], [], color="tab:purple", marker="x", markersize=6)
        self.title = axes.set_title("")

    def draw(self, stepper: ArmStepper) -> NDArray[np.uint8]:
        q, _ = stepper.state()
        points = joint_positions(stepper.lengths, q)
        self.arm.set_data(points[:, 0], points[:, 1])
        reference = np.asarray(stepper.reference.position(stepper.t), dtype=float)
        self.target.set_data([reference[0]], [reference[1]])
        self.title.set_text(f"t = {stepper.t:.3f} s")
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()
