"""Cross-validation: one scenario in MuJoCo and in the bond-graph reference, compared.

`validate` runs the scenario through the ordinary MuJoCo path
(`vlctrl.sim.runner.prepare`, `vlctrl.sim.loop.run_closed_loop`) and through
`vlctrl.bondgraph_ref.simulate_reference`, both sampled at the control steps,
and measures how far apart they are: the tip (MuJoCo's from
`vlctrl.arm.kinematics.tip_position` on its joint angles, the reference's from
its own integrated tip velocity) and the joint angles. The scenario's
``controller.pi`` picks the controller on both sides: ``"tustin"``, the
digital PI held over each step, or ``"continuous"``, the paper's PI as a
state of the closed loop (MuJoCo's control callback at each RK4 stage; the
reference's PI bond graph inside one solve). The scenario's conditions act on
both sides: the payload, the push, torque limits, delay and speed are modelled
by the reference (`vlctrl.bondgraph_ref.simulate_reference`), which refuses
friction and sensor noise. `write_validation` writes ``validation.json`` (with
``"pi"`` and ``"conditions"``) and ``validation.png``.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import scipy
from numpy.typing import NDArray

from vlctrl.arm.kinematics import tip_position
from vlctrl.bondgraph_ref import (
    DEFAULT_ATOL,
    DEFAULT_PAD_STIFFNESS,
    DEFAULT_RTOL,
    ReferenceResult,
    simulate_reference,
)
from vlctrl.control.base import Controller
from vlctrl.results.outputs import atomic_write_bytes, atomic_write_json, json_safe
from vlctrl.results.records import versions
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.loop import Recording, run_closed_loop
from vlctrl.sim.runner import prepare

__all__ = [
    "PRODUCTS",
    "Validation",
    "ZeroTorque",
    "run_mujoco",
    "validate",
    "validation_record",
    "write_validation",
]

FloatArray = NDArray[np.float64]

PRODUCTS = ("validation.json", "validation.png")


class ZeroTorque(Controller):
    """No control: zero torque on every joint (free motion from the initial pose)."""

    name: ClassVar[str] = "none"

    def reset(self, q: FloatArray, qd: FloatArray) -> None:
        pass

    def torques(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        return np.zeros_like(q)


@dataclass(frozen=True)
class Validation:
    """MuJoCo and the reference on one scenario, side by side at the control steps.

    Attributes:
        scenario: What ran.
        controller: True for the virtual-link closed loop, False for free motion.
        mujoco: MuJoCo's recording.
        mujoco_tip: MuJoCo's tip [m], ``(K, 2)``.
        reference: The bond-graph run.
        tip_deviation: |tip_mujoco - tip_reference| per step [m], ``(K,)``.
        joint_deviation: max over joints of |q_mujoco - q_reference| per step [rad], ``(K,)``.
        mujoco_wall_time_s: MuJoCo's wall time, model build included [s].
    """

    scenario: Scenario
    controller: bool
    mujoco: Recording
    mujoco_tip: FloatArray
    reference: ReferenceResult
    tip_deviation: FloatArray
    joint_deviation: FloatArray
    mujoco_wall_time_s: float

    @property
    def max_tip_deviation_m(self) -> float:
        """Largest tip deviation over the run [m]."""
        return float(np.max(self.tip_deviation))

    @property
    def max_joint_deviation_rad(self) -> float:
        """Largest joint-angle deviation over the run [rad]."""
        return float(np.max(self.joint_deviation))


def run_mujoco(scenario: Scenario, *, controller: bool = True) -> Recording:
    """The MuJoCo run of ``scenario``: its controller, or zero torque if ``controller`` is False."""
    prepared = prepare(scenario)
    law: Controller = prepared.controller if controller else ZeroTorque()
    return run_closed_loop(
        prepared.model,
        law,
        scenario.sim.steps,
        reference=prepared.reference,
        substeps=scenario.sim.substeps,
        conditions=scenario.conditions,
    )


def validate(
    scenario: Scenario,
    *,
    formulation: str = "exact",
    controller: bool = True,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    pad_stiffness: float = DEFAULT_PAD_STIFFNESS,
    pad_damping: float | None = None,
    method: str = "LSODA",
) -> Validation:
    """Run ``scenario`` in MuJoCo and in the reference and compare them step by step.

    The arguments after ``scenario`` are `simulate_reference`'s. If MuJoCo
    stopped early, the steps it completed are compared.
    """
    reference = simulate_reference(
        scenario,
        formulation=formulation,
        controller=controller,
        rtol=rtol,
        atol=atol,
        pad_stiffness=pad_stiffness,
        pad_damping=pad_damping,
        method=method,
    )
    start = time.perf_counter()
    recording = run_mujoco(scenario, controller=controller)
    mujoco_wall = time.perf_counter() - start
    steps = recording.steps
    mujoco_tip = tip_position(scenario.arm.lengths, recording.q)
    tip_deviation = np.linalg.norm(mujoco_tip - reference.tip[:steps], axis=-1)
    joint_deviation = np.max(np.abs(recording.q - reference.q[:steps]), axis=-1)
    return Validation(
        scenario=scenario,
        controller=controller,
        mujoco=recording,
        mujoco_tip=mujoco_tip,
        reference=reference,
        tip_deviation=tip_deviation,
        joint_deviation=joint_deviation,
        mujoco_wall_time_s=mujoco_wall,
    )


def validation_record(v: Validation) -> dict[str, Any]:
    """The comparison as plain, JSON-writable values (units in the key names)."""
    s = v.scenario
    ref = v.reference
    steps = v.mujoco.steps
    qd_deviation = float(np.max(np.abs(v.mujoco.qd - ref.qd[:steps]))) if steps else float("nan")
    gains = s.controller.gains
    record: dict[str, Any] = {
        "scenario": s.name,
        "formulation": ref.formulation,
        "controller": s.controller.name if v.controller else "none",
        "links": s.arm.links,
        "lengths_m": list(s.arm.lengths),
        "plane": s.arm.plane,
        "trajectory": s.trajectory.name if v.controller else None,
        "gains": {"kp": gains.kp, "ki": gains.ki, "name": gains.name} if v.controller else None,
        "split": s.controller.resolved_split(s.arm.links) if v.controller else None,
        "pi": s.controller.pi if v.controller else None,
        "conditions": asdict(s.conditions),
        "duration_s": s.sim.duration,
        "dt_s": s.sim.dt,
        "steps_compared": steps,
        "max_tip_deviation_m": v.max_tip_deviation_m,
        "max_joint_deviation_rad": v.max_joint_deviation_rad,
        "max_joint_rate_deviation_rad_s": qd_deviation,
        "final_tip_deviation_m": float(v.tip_deviation[-1]),
        "mujoco": {
            "integrator": s.sim.integrator,
            "substeps": s.sim.substeps,
            "physics_dt_s": s.sim.physics_dt,
            "status": v.mujoco.status,
            "reason": v.mujoco.reason,
            "wall_time_s": v.mujoco_wall_time_s,
        },
        "reference": {
            "formulation": ref.formulation,
            "solver": "scipy.integrate.solve_ivp",
            "method": ref.settings.method,
            "rtol": ref.settings.rtol,
            "atol": ref.settings.atol,
            "pad_stiffness_n_per_m": ref.pad_stiffness,
            "pad_damping_n_s_per_m": ref.pad_damping,
            "pad_damping_rule": (
                None
                if ref.formulation != "pads"
                else ("given" if ref.pad_damping is not None else "critical per link mass")
            ),
            "rhs_evaluations": ref.nfev,
            "wall_time_s": ref.wall_time_s,
        },
        "versions": {**versions(), "scipy": scipy.__version__},
    }
    return json_safe(record)


def write_validation(out: Path, v: Validation) -> list[Path]:
    """Write ``validation.json`` and ``validation.png`` into ``out``; return the paths."""
    json_path = atomic_write_json(out / "validation.json", validation_record(v))
    return [json_path, write_plot(out / "validation.png", v)]


def write_plot(path: Path, v: Validation) -> Path:
    """Both tip paths, and the tip and joint deviations over time (log scale)."""
    import io

    from matplotlib.figure import Figure  # no pyplot: renders off-screen, never opens a window

    figure = Figure(figsize=(11, 4.5), constrained_layout=True)
    paths, deviation = figure.subplots(1, 2)
    ref = v.reference
    steps = v.mujoco.steps
    paths.plot(1e3 * v.mujoco_tip[:, 0], 1e3 * v.mujoco_tip[:, 1], lw=2.5, label="MuJoCo")
    paths.plot(
        1e3 * ref.tip[:steps, 0],
        1e3 * ref.tip[:steps, 1],
        "--",
        lw=1.2,
        label=f"bond graph ({ref.formulation})",
    )
    paths.set_xlabel("tip x [mm]")
    paths.set_ylabel("tip y [mm]")
    paths.set_aspect("equal", adjustable="datalim")
    paths.legend()
    s = v.scenario
    what = (
        "free motion"
        if not v.controller
        else f"{s.controller.name} ({s.controller.pi} PI), {s.trajectory.name}"
    )
    paths.set_title(f"{s.arm.links} links, {s.arm.plane} plane, {what}")
    t = v.mujoco.t
    floor = 1e-16  # log axes cannot show an exact zero
    deviation.semilogy(t, np.maximum(v.tip_deviation, floor), label="tip [m]")
    deviation.semilogy(t, np.maximum(v.joint_deviation, floor), label="joint angle, max [rad]")
    deviation.set_xlabel("time [s]")
    deviation.set_ylabel("|MuJoCo - bond graph|")
    deviation.set_title(
        f"max tip {v.max_tip_deviation_m:.2e} m, max joint {v.max_joint_deviation_rad:.2e} rad"
    )
    deviation.grid(True, which="both", alpha=0.3)
    deviation.legend()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    return atomic_write_bytes(path, buffer.getvalue())
