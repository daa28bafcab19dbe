"""What the loop adds to a run beyond the arm's physics: the conditions of `Conditions`.

The model carries what is physics (a payload at the tip, joint friction,
torque limits as MuJoCo's ctrlrange: `vlctrl.arm.model.render_mjcf`); the
loop (`vlctrl.sim.loop.ArmSet`) carries what is about the controller and the
world around the arm, from the arrays built here:

- sensor noise: zero-mean Gaussian noise on the joint angles and rates the
  controller sees, drawn from numpy's Generator seeded per run
  (`NoiseSource`), in blocks of `BLOCK_ROWS` steps so that the same seed gives
  the same noise whether a run is stepped alone or in a batch, in chunks of
  any size;
- delay: the controller sees the state ``delay_steps`` control steps late;
- torque limits: the torque applied and recorded is the commanded one clipped
  to the limits (what MuJoCo's ctrlrange applies), so the metrics see it;
- a push: a force at the tip over an interval, through MuJoCo's xfrc_applied
  on the body at the tip (`tip_bodies`).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray

from vlctrl.scenario.specs import Conditions

__all__ = ["BLOCK_ROWS", "NoiseSource", "push_table", "tip_bodies", "torque_limits"]

FloatArray = NDArray[np.float64]

BLOCK_ROWS = 1000  # steps of noise drawn at a time, whatever chunks the loop steps in


class NoiseSource:
    """One run's sensor noise: per step, N angle and N rate samples [rad, rad/s].

    Block k holds steps k*BLOCK_ROWS .. (k+1)*BLOCK_ROWS - 1: first the angle
    noise of every step of the block, then the rate noise, each drawn from the
    run's own Generator; blocks are drawn in order and kept until passed.

    Args:
        seed: The Generator's seed.
        links: Joints N.
        sigma_q: Standard deviation on the joint angles [rad].
        sigma_qd: Standard deviation on the joint rates [rad/s].
    """

    def __init__(self, seed: int, links: int, sigma_q: float, sigma_qd: float) -> None:
        self.rng = np.random.default_rng(seed)
        self.links = links
        self.sigma = (sigma_q, sigma_qd)
        self._blocks: dict[int, tuple[FloatArray, FloatArray]] = {}
        self._next = 0

    def _block(self, index: int) -> tuple[FloatArray, FloatArray]:
        while self._next <= index:
            shape = (BLOCK_ROWS, self.links)
            angles = self.rng.normal(0.0, 1.0, shape) * self.sigma[0]
            rates = self.rng.normal(0.0, 1.0, shape) * self.sigma[1]
            self._blocks[self._next] = (angles, rates)
            self._next += 1
        return self._blocks[index]

    def rows(self, first: int, count: int) -> tuple[FloatArray, FloatArray]:
        """The noise of steps ``first``..``first + count - 1``: angles and rates, ``(count, N)``."""
        angles = np.empty((count, self.links))
        rates = np.empty((count, self.links))
        done = 0
        while done < count:
            step = first + done
            block, offset = divmod(step, BLOCK_ROWS)
            take = min(count - done, BLOCK_ROWS - offset)
            block_angles, block_rates = self._block(block)
            angles[done : done + take] = block_angles[offset : offset + take]
            rates[done : done + take] = block_rates[offset : offset + take]
            done += take
        for passed in [k for k in self._blocks if k < first // BLOCK_ROWS]:
            del self._blocks[passed]
        return angles, rates


def torque_limits(conditions: Sequence[Conditions], links: int) -> FloatArray:
    """Each arm's per-joint torque limit [N m], ``(B, N)``, infinite where there is none."""
    out = np.full((len(conditions), links), np.inf)
    for b, condition in enumerate(conditions):
        if condition.torque_limit_nm:
            out[b] = condition.torque_limit_nm  # one value broadcasts to every joint
    return out


def push_table(conditions: Sequence[Conditions]) -> FloatArray:
    """Each arm's push as ``[Fx, Fy, t_start, t_end]`` [N, N, s, s], ``(B, 4)`` (zeros: none)."""
    out = np.zeros((len(conditions), 4))
    for b, condition in enumerate(conditions):
        if condition.pushes:
            out[b, :2] = condition.tip_force_n
            out[b, 2:] = condition.tip_force_window_s
    return out


def tip_bodies(model: mujoco.MjModel, arms: int, pushes: FloatArray) -> NDArray[np.int64]:
    """The id of each pushed arm's body at the tip (-1 where no push acts), ``(B,)``.

    A single arm's is ``tip_body``; in a batch's combined model, ``arm{b}_tip_body``.
    """
    out = np.full(arms, -1, dtype=np.int64)
    for b in range(arms):
        if not pushes[b, 0] and not pushes[b, 1]:
            continue
        for name in (f"arm{b}_tip_body", "tip_body"):
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if body >= 0:
                out[b] = body
                break
        else:
            raise ValueError(f"arm {b} is pushed but its model has no body at the tip")
    return out
