"""A policy in the Gymnasium environment ``vlctrl/ArmTracking-v0``: random, then a tip PD.

    python examples/gym_policy.py

The environment is the benchmark's arm and loop; its observation is what a
controller sees (docs/api.md lists its fields). The PD policy reads the
tip's position and velocity errors off the observation and maps a tip force
to the joints through the Jacobian transpose; at the end the episode is
scored as any run is (``metrics()``: the metrics.json numbers).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import gymnasium
import numpy as np
from numpy.typing import NDArray

import vlctrl.envs  # noqa: F401  (registers vlctrl/ArmTracking-v0)
from vlctrl.arm.kinematics import tip_jacobian
from vlctrl.envs.arm_tracking import ArmTrackingEnv

CASE1 = Path(__file__).resolve().parents[1] / "scenarios" / "case1_circle.toml"

Policy = Callable[[NDArray[np.float64]], NDArray[np.float64]]


def episode(env: gymnasium.Env, policy: Policy, steps: int | None = None) -> float:
    """Run one episode (or ``steps`` of it); return its total reward."""
    observation, info = env.reset(seed=0)
    total, taken = 0.0, 0
    while steps is None or taken < steps:
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        total += float(reward)
        taken += 1
        if terminated or truncated:
            break
    print(f"  {taken} steps to t = {info['t']:.3f} s ({info['status']}), return {total:.4g}")
    return total


def main() -> None:
    env = gymnasium.make("vlctrl/ArmTracking-v0", scenario=CASE1, duration=0.5, window=0.2)
    arm = env.unwrapped
    assert isinstance(arm, ArmTrackingEnv)
    fields = arm.observation_fields
    lengths = np.asarray(arm.scenario.arm.lengths)

    print("random torques, 100 steps:")
    env.action_space.seed(0)
    episode(env, lambda observation: 0.001 * env.action_space.sample(), steps=100)

    def tip_pd(observation: NDArray[np.float64]) -> NDArray[np.float64]:
        force = 1e5 * observation[fields["error"]] + 30.0 * observation[fields["velocity_error"]]
        torque: NDArray[np.float64] = tip_jacobian(lengths, observation[fields["q"]]).T @ force
        return torque

    print("tip PD (Kp = 1e5 N/m, Kd = 30 N s/m), the whole episode:")
    episode(env, tip_pd)
    metrics = arm.metrics()
    rms = metrics["rms_error_mm"]
    print(
        f"  scored as a run over {metrics['window_s']} s: "
        f"RMS x {rms['x']:.3g} mm, y {rms['y']:.3g} mm"
    )
    env.close()


if __name__ == "__main__":
    main()
