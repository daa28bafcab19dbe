"""The numbers Sutar et al. (2013) state, in one place, exactly as printed.

Everything that claims to be "the paper's" configuration reads from here, so
that a reader can check it against Table III and Section V in one glance.
"""

from __future__ import annotations

import math

__all__ = [
    "ACCELERATION_OF_GRAVITY",
    "CIRCLE_AMPLITUDE",
    "CIRCLE_OMEGA",
    "INITIAL_JOINT_ANGLE",
    "JOINT_INERTIA",
    "JOINT_RESISTANCE",
    "KI",
    "KP",
    "LINK_LENGTH",
    "LINK_MASS",
    "LISSAJOUS_A_OVER_B",
    "LISSAJOUS_DELTA",
    "STATED_ERRORS_MM",
]

# Table III
JOINT_RESISTANCE = 0.001  # R_j [N*m*s/rad]
LINK_LENGTH = 0.044  # L [m]
JOINT_INERTIA = 0.001  # I_j [kg*m^2] (printed as "Kg/m^2", erratum)
CIRCLE_AMPLITUDE = 0.01  # A [m]
CIRCLE_OMEGA = 10.0  # w [rad/s]
LINK_MASS = 0.01  # m [kg]
ACCELERATION_OF_GRAVITY = 9.81  # g [m/s^2]
KP = 0.5  # proportional gain on tip-velocity error [N*s/m]
KI = 0.01  # integral gain on tip-velocity error [N/m]
LISSAJOUS_DELTA = math.pi / 2  # delta [rad]
LISSAJOUS_A_OVER_B = 0.5  # a/b [-]; Table III also prints A = B = 1 (m), see trajectories.py

# Section V: "All the joints were kept at an initial position of 0.69813 rad."
INITIAL_JOINT_ANGLE = 0.69813  # [rad] (40 degrees)

# Section V, last paragraph of Case III: tip error "after some initial disturbances" [mm].
STATED_ERRORS_MM: dict[str, dict[str, float]] = {
    "circle": {"x": 0.0033, "y": 0.0035},  # Case I
    "eight": {"x": 0.00074, "y": 0.0023},  # Case II
    "knot": {"x": 0.0033, "y": 0.0025},  # Case III
}
