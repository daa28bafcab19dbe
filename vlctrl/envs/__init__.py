"""Gymnasium environments of vlctrl (the optional extra ``pip install 'vlctrl[gym]'``).

Importing this package registers ``vlctrl/ArmTracking-v0``
(`vlctrl.envs.arm_tracking.ArmTrackingEnv`)::

    import gymnasium
    import vlctrl.envs

    env = gymnasium.make("vlctrl/ArmTracking-v0", scenario="scenarios/case3_knot.toml")

(``gymnasium.make("vlctrl.envs:vlctrl/ArmTracking-v0", ...)`` imports it for you.)
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as exc:  # pragma: no cover - the extra is not installed
    raise ImportError("vlctrl.envs needs gymnasium >= 1.0: pip install 'vlctrl[gym]'") from exc

__all__ = ["ENV_ID"]

ENV_ID = "vlctrl/ArmTracking-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="vlctrl.envs.arm_tracking:ArmTrackingEnv")
