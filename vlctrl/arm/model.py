"""The MuJoCo models: rendering models/planar_n.xml.j2 for an `ArmParams`, compiling, checking.

`models/planar3.xml` is the hand-written paper arm; the template renders any
N-link arm (and the paper arm again, which the tests hold to the same
dynamics). Both live in the repository's ``models/`` folder, which a wheel
install carries inside the package as ``vlctrl/_models``.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import jinja2
import mujoco
import numpy as np
from numpy.typing import NDArray

from vlctrl.errors import ModelError
from vlctrl.scenario.specs import ArmParams, Conditions, SimParams

__all__ = [
    "MJCF_INTEGRATORS",
    "MJ_MAXVAL",
    "PAYLOAD_INERTIA",
    "build_model",
    "compile_mjcf",
    "initial_qpos",
    "models_dir",
    "render_mjcf",
    "reset_to_initial",
    "warning_counts",
]

MJ_MAXVAL = 1e10  # MuJoCo's mjMAXVAL: a state or ctrl beyond it (or NaN) makes mj_step warn

MJCF_INTEGRATORS = {
    "euler": "Euler",
    "implicitfast": "implicitfast",
    "implicit": "implicit",
    "rk4": "RK4",
}


def models_dir() -> Path:
    """The folder holding planar3.xml and planar_n.xml.j2 (packaged copy first, then the repo's)."""
    here = Path(__file__).resolve().parent
    for candidate in (here.parent / "_models", here.parents[1] / "models"):
        if (candidate / "planar_n.xml.j2").is_file():
            return candidate
    raise ModelError(f"cannot find the models folder next to {here}")


@lru_cache(maxsize=1)
def _template() -> jinja2.Template:
    # Autoescape: every value lands in an XML attribute or comment, and a scenario name with
    # a quote in it must stay a name (it could otherwise add options to the model).
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(models_dir()),
        undefined=jinja2.StrictUndefined,
        autoescape=True,
        keep_trailing_newline=True,
    )
    return env.get_template("planar_n.xml.j2")


PAYLOAD_INERTIA = 1e-10  # the payload's rotational inertia [kg m^2]: a point mass, nearly


def render_mjcf(
    arm: ArmParams,
    sim: SimParams | None = None,
    *,
    name: str | None = None,
    pi_states: int = 0,
    conditions: Conditions | None = None,
) -> str:
    """MJCF text of ``arm`` from the template, with ``sim``'s step and integrator.

    Args:
        arm: The arm.
        sim: Its physics step and integrator (the defaults if None).
        name: The model's name.
        pi_states: 0, or 2 to add the continuous PI's integral as activation states.
        conditions: What of a run's conditions is in the plant: a payload at the
            tip, joint friction, torque limits, a body at the tip for a push. None
            (or the nominal conditions) gives the nominal arm, the controller's model.
    """
    sim = sim or SimParams()
    conditions = conditions or Conditions()
    limits = conditions.torque_limit_nm
    if len(limits) == 1:
        limits = limits * arm.links
    links = [
        {"length": length, "mass": mass, "inertia": inertia}
        for length, mass, inertia in zip(arm.lengths, arm.masses, arm.rod_inertias, strict=True)
    ]
    return _template().render(
        name=name or f"planar{arm.links}",
        links=links,
        armature=arm.joint_inertia,
        damping=arm.joint_damping,
        gravity=" ".join(repr(g) for g in arm.gravity_vector),
        plane=arm.plane,
        timestep=repr(sim.physics_dt),
        integrator=MJCF_INTEGRATORS[sim.integrator],
        initial=[repr(a) for a in arm.initial_angles],
        pi_states=pi_states,
        payload=repr(conditions.payload_kg),
        payload_inertia=repr(PAYLOAD_INERTIA if conditions.payload_kg > 0 else 0.0),
        tip_body=conditions.payload_kg > 0 or conditions.pushes,
        friction=repr(conditions.friction_nm) if conditions.friction_nm > 0 else "",
        torque_limits=list(limits),
    )


def compile_mjcf(xml: str) -> mujoco.MjModel:
    """Compile MJCF text; ModelError with MuJoCo's message if it does not compile."""
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        # MuJoCo's message spans lines (the cause is often on the second): keep all, on one.
        message = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        raise ModelError(f"MuJoCo cannot compile the model: {message or 'unknown error'}") from None


def build_model(arm: ArmParams, sim: SimParams | None = None) -> mujoco.MjModel:
    """Render and compile the MuJoCo model of ``arm``."""
    return compile_mjcf(render_mjcf(arm, sim))


def _initial_key(model: mujoco.MjModel) -> int:
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "initial")
    if key < 0:
        raise ModelError("the model has no keyframe named 'initial'")
    return int(key)


def initial_qpos(model: mujoco.MjModel) -> NDArray[np.float64]:
    """The joint angles of the ``initial`` keyframe (the paper's start pose) [rad], a copy."""
    return np.array(model.key_qpos[_initial_key(model)], dtype=float)


def reset_to_initial(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Reset ``data`` to the ``initial`` keyframe (the paper's start pose) and run forward."""
    mujoco.mj_resetDataKeyframe(model, data, _initial_key(model))
    mujoco.mj_forward(model, data)


def warning_counts(data: mujoco.MjData) -> dict[str, int]:
    """MuJoCo warnings raised so far on ``data``, by name (only the non-zero ones)."""
    counts = np.asarray(data.warning.number)
    return {
        mujoco.mjtWarning(i).name: int(n) for i, n in enumerate(counts) if n and i < len(counts)
    }
