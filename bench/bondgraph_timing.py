"""The bond-graph reference against MuJoCo: timing, the soft-pad table, the 2 s matrix, the steps.

Part ``pads``: the 3-link closed loop (circle, Table III gains; both planes),
2 s, on the exact formulation and on soft pads of several stiffnesses
(critical damping): the largest tip and joint deviation from MuJoCo and the
reference's wall time for each. This is the table in docs/validation.md; its
exact rows of the horizontal plane are the timing goal (under 30 s).

Part ``matrix``: the exact formulation against MuJoCo for 3 and 5 links, both
planes, free motion and the closed loop with the paper's and the tuned gains,
2 s each.

Part ``steps``: what limits the agreement. One case (3 links, vertical plane,
tuned gains, 0.5 s) with MuJoCo's step divided by 1, 2 and 4 (``substeps``)
and the reference's tolerance at 1e-10 and 1e-12: if the deviation falls with
MuJoCo's step, MuJoCo's discretisation limits it; if it falls with the
reference's tolerance, the reference's solver does. The last column is how
much MuJoCo's own joint angles move when its step is divided.

Part ``energy``: free motion of the 3-link arm in the vertical plane with
no joint damping, 2 s, exact formulation: the largest change of kinetic +
potential energy, relative to the largest kinetic energy and to the initial
total (the issue's bound: 1e-6).

Part ``continuous``: the continuous PI (``pi = "continuous"``: the PI's
integral a state of the closed loop, the law evaluated at every evaluation of
the dynamics, in MuJoCo at each RK4 stage and in the reference inside its one
solve). The 3-link closed loop with Table III's gains in both planes at the
default tolerance; then the tuned gains (horizontal) at dt, dt/2 and dt/4
(1e-4, 5e-5, 2.5e-5 s), against the reference at rtol 3e-14 / atol 1e-16
(LSODA's tightest, the exact solution here) and at the default 1e-12 / 1e-14,
with the ratio per halving of dt (MuJoCo's RK4 is fourth order: 16); last,
the same continuous reference against MuJoCo's digital PI, which it must
not match.

Prints each table and writes bench/results/bondgraph.json (each part with the
versions it ran with; a run of some parts replaces only those). Wall times depend
on the machine's load; the script prints the load average it saw.

    python bench/bondgraph_timing.py [--parts pads,matrix,steps,energy,continuous] [--duration 2]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from pathlib import Path
from typing import Any

import numpy as np

from vlctrl.arm.kinematics import joint_positions, tip_position
from vlctrl.bondgraph_ref import simulate_reference
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.results.records import versions
from vlctrl.scenario.specs import Scenario
from vlctrl.studies.validation import Validation, run_mujoco, validate

PAD_STIFFNESSES = (1e3, 1e4, 1e5, 1e6)  # [N/m]
CONTINUOUS_STEPS = (1e-4, 5e-5, 2.5e-5)  # [s]: dt, dt/2, dt/4
TIGHT_TOLERANCE = (3e-14, 1e-16)  # rtol, atol [state units]: LSODA's tightest (100 eps)
DEVIATION_HEADER = f"{'tip dev [m]':>12} {'joint dev [rad]':>16} {'solver [s]':>11}"
RESULTS = Path(__file__).resolve().parent / "results" / "bondgraph.json"


def scenario(
    links: int,
    plane: str,
    gains: str | None,
    duration: float,
    substeps: int = 1,
    *,
    pi: str = "tustin",
    dt: float = 1e-4,
) -> Scenario:
    mapping: dict[str, Any] = {
        "arm": {"links": links, "plane": plane},
        "sim": {"duration": duration, "window": [0.0], "substeps": substeps, "dt": dt},
    }
    if gains is not None:
        mapping["controller"] = {"gains": gains, "pi": pi}
    return scenario_from_mapping(mapping)


def row(v: Validation, **extra: Any) -> dict[str, Any]:
    return {
        **extra,
        "max_tip_deviation_m": v.max_tip_deviation_m,
        "max_joint_deviation_rad": v.max_joint_deviation_rad,
        "reference_wall_time_s": v.reference.wall_time_s,
        "mujoco_wall_time_s": v.mujoco_wall_time_s,
        "rhs_evaluations": v.reference.nfev,
    }


def pads_table(duration: float) -> list[dict[str, Any]]:
    rows = []
    print(f"\n3-link closed loop (circle, paper gains), {duration:g} s: exact vs soft pads")
    print(f"{'plane':<11} {'formulation':<14} {DEVIATION_HEADER}")
    for plane in ("horizontal", "vertical"):
        s = scenario(3, plane, "paper", duration)
        cases: list[tuple[str, dict[str, Any]]] = [("exact", {"formulation": "exact"})]
        cases += [
            (f"pads K={k:.0e}", {"formulation": "pads", "pad_stiffness": k})
            for k in PAD_STIFFNESSES
        ]
        for label, options in cases:
            v = validate(s, **options)
            rows.append(row(v, plane=plane, **options))
            print(
                f"{plane:<11} {label:<14} {v.max_tip_deviation_m:>12.3e} "
                f"{v.max_joint_deviation_rad:>16.3e} {v.reference.wall_time_s:>11.1f}",
                flush=True,
            )
    return rows


def matrix(duration: float) -> list[dict[str, Any]]:
    rows = []
    print(f"\nexact formulation vs MuJoCo (RK4, dt = 1e-4 s), {duration:g} s")
    print(f"{'links':>5} {'plane':<11} {'control':<8} {DEVIATION_HEADER}")
    for links in (3, 5):
        for plane in ("horizontal", "vertical"):
            for gains in (None, "paper", "tuned"):
                v = validate(scenario(links, plane, gains, duration), controller=gains is not None)
                control = gains or "none"
                rows.append(row(v, links=links, plane=plane, controller=control))
                print(
                    f"{links:>5} {plane:<11} {control:<8} {v.max_tip_deviation_m:>12.3e} "
                    f"{v.max_joint_deviation_rad:>16.3e} {v.reference.wall_time_s:>11.1f}",
                    flush=True,
                )
    return rows


def steps(duration: float) -> list[dict[str, Any]]:
    rows = []
    print(f"\nwhat limits the agreement: 3 links, vertical, tuned gains, {duration:g} s")
    print(
        f"{'substeps':>8} {'rtol':>7} {'tip dev [m]':>12} {'joint dev [rad]':>16} "
        f"{'MuJoCo vs substeps=1 [rad]':>27}"
    )
    first: dict[float, Validation] = {}
    for substeps in (1, 2, 4):
        for rtol, atol in ((1e-10, 1e-12), (1e-12, 1e-14)):
            s = scenario(3, "vertical", "tuned", duration, substeps)
            v = validate(s, rtol=rtol, atol=atol)
            first.setdefault(rtol, v)
            self_change = float(np.max(np.abs(v.mujoco.q - first[rtol].mujoco.q)))
            rows.append(
                row(v, substeps=substeps, rtol=rtol, atol=atol, mujoco_change_rad=self_change)
            )
            print(
                f"{substeps:>8} {rtol:>7.0e} {v.max_tip_deviation_m:>12.3e} "
                f"{v.max_joint_deviation_rad:>16.3e} {self_change:>27.3e}",
                flush=True,
            )
    return rows


def energy(duration: float) -> dict[str, Any]:
    s = scenario_from_mapping(
        {
            "arm": {"links": 3, "plane": "vertical", "joint_damping": 0.0},
            "sim": {"duration": duration, "window": [0.0]},
        }
    )
    arm = s.arm
    ref = simulate_reference(s, controller=False)
    masses = np.asarray(arm.masses)
    p = joint_positions(arm.lengths, ref.q)  # (K, N+1, 2)
    cg = 0.5 * (p[:, :-1] + p[:, 1:])
    cg_velocity = np.zeros_like(cg)
    for k in range(arm.links):
        for i in range(k + 1):
            lever = cg[:, k] - p[:, i]
            cg_velocity[:, k] += ref.qd[:, i, None] * np.stack([-lever[:, 1], lever[:, 0]], -1)
    kinetic = (
        0.5 * arm.joint_inertia * np.sum(ref.qd**2, axis=-1)
        + 0.5 * np.sum(masses * np.sum(cg_velocity**2, axis=-1), axis=-1)
        + 0.5 * np.sum(np.asarray(arm.rod_inertias) * np.cumsum(ref.qd, axis=-1) ** 2, axis=-1)
    )
    total = kinetic + arm.gravity * np.sum(masses * cg[:, :, 1], axis=-1)
    drift = float(np.max(np.abs(total - total[0])))
    out = {
        "duration_s": duration,
        "max_kinetic_energy_j": float(kinetic.max()),
        "initial_energy_j": float(total[0]),
        "max_energy_change_j": drift,
        "relative_to_max_kinetic": drift / float(kinetic.max()),
        "relative_to_initial": drift / abs(float(total[0])),
        "reference_wall_time_s": ref.wall_time_s,
    }
    print(
        f"\nenergy, 3 links, vertical, no damping, free motion, {duration:g} s: max change "
        f"{drift:.3e} J = {out['relative_to_max_kinetic']:.2e} of the largest kinetic energy, "
        f"{out['relative_to_initial']:.2e} of the initial total"
    )
    return out


def continuous(duration: float) -> dict[str, Any]:
    print(f"\ncontinuous PI, 3-link closed loop, circle, {duration:g} s")
    print(f"{'plane':<11} {'gains':<6} {DEVIATION_HEADER}")
    table_iii = []
    for plane in ("horizontal", "vertical"):
        v = validate(scenario(3, plane, "paper", duration, pi="continuous"))
        table_iii.append(row(v, plane=plane, gains="paper"))
        print(
            f"{plane:<11} {'paper':<6} {v.max_tip_deviation_m:>12.3e} "
            f"{v.max_joint_deviation_rad:>16.3e} {v.reference.wall_time_s:>11.1f}",
            flush=True,
        )
    print(
        f"\ntuned gains, horizontal, {duration:g} s: MuJoCo's step against the reference at "
        f"rtol {TIGHT_TOLERANCE[0]:g} (and at the default 1e-12)"
    )
    print(
        f"{'dt [s]':>8} {'tip dev [m]':>12} {'ratio':>6} {'joint dev [rad]':>16} {'ratio':>6} "
        f"{'tip dev, rtol 1e-12':>20} {'solver [s]':>11}"
    )
    steps_rows: list[dict[str, Any]] = []
    for dt in CONTINUOUS_STEPS:
        s = scenario(3, "horizontal", "tuned", duration, pi="continuous", dt=dt)
        tight = validate(s, rtol=TIGHT_TOLERANCE[0], atol=TIGHT_TOLERANCE[1])
        default = validate(s)
        previous = steps_rows[-1] if steps_rows else None
        tip_ratio = (
            previous["max_tip_deviation_m"] / tight.max_tip_deviation_m if previous else None
        )
        joint_ratio = (
            previous["max_joint_deviation_rad"] / tight.max_joint_deviation_rad
            if previous
            else None
        )
        steps_rows.append(
            row(
                tight,
                dt_s=dt,
                rtol=TIGHT_TOLERANCE[0],
                atol=TIGHT_TOLERANCE[1],
                tip_ratio=tip_ratio,
                joint_ratio=joint_ratio,
                argmax_tip_deviation_s=float(tight.mujoco.t[np.argmax(tight.tip_deviation)]),
                max_tip_deviation_default_rtol_m=default.max_tip_deviation_m,
            )
        )
        print(
            f"{dt:>8.2e} {tight.max_tip_deviation_m:>12.3e} "
            f"{'' if tip_ratio is None else f'{tip_ratio:.1f}':>6} "
            f"{tight.max_joint_deviation_rad:>16.3e} "
            f"{'' if joint_ratio is None else f'{joint_ratio:.1f}':>6} "
            f"{default.max_tip_deviation_m:>20.3e} {tight.reference.wall_time_s:>11.1f}",
            flush=True,
        )
    s = scenario(3, "horizontal", "tuned", duration, pi="continuous")
    reference = simulate_reference(s)
    digital = run_mujoco(scenario(3, "horizontal", "tuned", duration, pi="tustin"))
    apart = float(
        np.max(np.linalg.norm(tip_position(s.arm.lengths, digital.q) - reference.tip, axis=-1))
    )
    print(
        f"\nthe continuous reference against MuJoCo's digital (tustin) PI, tuned gains: "
        f"max tip deviation {apart:.3e} m"
    )
    return {
        "table_iii": table_iii,
        "tuned_steps": steps_rows,
        "against_digital_pi_max_tip_deviation_m": apart,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--parts", default="pads,matrix,steps,energy,continuous", help="comma-separated parts"
    )
    parser.add_argument("--duration", type=float, default=2.0, help="run length in s")
    args = parser.parse_args()
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    parts_run = {
        "pads": pads_table,
        "matrix": matrix,
        "steps": steps,
        "energy": energy,
        "continuous": continuous,
    }
    unknown = sorted(set(parts) - set(parts_run))
    if unknown:
        parser.error(f"unknown part {unknown[0]!r} (valid: {', '.join(parts_run)})")
    load = os.getloadavg()
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load average at start {load[0]:.2f}"
    )
    out: dict[str, Any] = {}
    for part in parts:
        duration = min(args.duration, 0.5) if part == "steps" else args.duration
        start_load = os.getloadavg()[0]
        out[part] = {
            "duration_s": duration,
            "load_average_start": start_load,
            "results": parts_run[part](duration),
            "load_average_end": os.getloadavg()[0],
            "versions": versions(),
        }
    if set(parts) == set(parts_run):  # the top-level versions are those of the last full run
        out["versions"] = versions()
    print(f"\nload average at end {os.getloadavg()[0]:.2f}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    previous = json.loads(RESULTS.read_text()) if RESULTS.is_file() else {}
    previous.update(out)
    RESULTS.write_text(json.dumps(previous, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
