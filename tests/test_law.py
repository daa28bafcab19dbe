"""A compiled law owns its layout: what the loops may ask of it, and a torque map from outside.

Every law is a `vlctrl.control.law.Law`; the loops call its kernel through its
address and read only its accessors. These tests hold a law's kernel to its
controller's numpy law through `Law.step` (the kernel called as the loops call
it), check the accessors by behaviour (the tip it computed, its integral taken
from MuJoCo's activations, its diagnostics' names), and run a torque map
written outside the package (examples/outside_torque_map.py) through the
command line, single and batched, in the compiled loop.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import EXAMPLES, REPO, short_scenario
from numpy.typing import ArrayLike, NDArray

from vlctrl.arm.kinematics import joint_positions, tip_jacobian, tip_position, tip_velocity
from vlctrl.control.kernels import (
    jacobian_transpose_map,
    null_space_posture,
    tip_pi_law_for,
    virtual_link_map,
)
from vlctrl.control.law import Law, kernel_address
from vlctrl.control.null_space import Posture
from vlctrl.control.pi import ContinuousPI, DiscretePI
from vlctrl.control.tip_pi import JacobianTransposeMap, TipPIController, TorqueMap
from vlctrl.controller import VirtualLinkMap, reduce_chain
from vlctrl.pipeline.runs import prepare, run_batch, run_prepared, score
from vlctrl.references.trajectories import make_trajectory

LENGTHS = np.array([0.05, 0.04, 0.03, 0.02])
Q = np.array([0.3, -0.5, 0.8, 0.2])
QD = np.array([0.1, 0.2, -0.3, 0.4])
REFERENCE = make_trajectory("circle", {}, np.zeros(2))


def _law(
    torque_map: TorqueMap,
    pi: DiscretePI | ContinuousPI | None = None,
    posture: Posture | None = None,
) -> tuple[Law, TipPIController]:
    pi = pi or DiscretePI.from_gains(2.0, 8.0, 1e-3)
    controller = TipPIController("test", torque_map, REFERENCE, pi, posture)
    controller.reset(Q, QD)
    law = controller.compiled()
    assert law is not None
    return law, controller


def test_the_law_computes_the_tip_as_the_kinematics_do() -> None:
    law, _ = _law(VirtualLinkMap(LENGTHS, 2))
    for q in (Q, -Q, Q[::-1]):
        step = law.step(np.array([0.1, 0.0]), q, QD)
        np.testing.assert_allclose(step.tip, tip_position(LENGTHS, q), rtol=1e-15, atol=1e-18)
    np.testing.assert_array_equal(law.link_lengths, LENGTHS)
    assert (law.tip_dim, law.continuous_states) == (2, 0)


def test_the_diagnostics_row_is_force_integral_then_the_virtual_arm() -> None:
    for split in (1, 3):
        law, controller = _law(VirtualLinkMap(LENGTHS, split))
        controller._integral = np.array([1e-3, -2e-3])
        first = law.step(REFERENCE.velocity(0.0), Q, QD)  # from zero: integral then error
        np.testing.assert_array_equal(law.split_diagnostics(first.diagnostics)["integral"], 0)
        step = law.step(REFERENCE.velocity(0.0), Q, QD)
        named = law.split_diagnostics(step.diagnostics)
        assert list(named) == ["force", "integral", "virtual_lengths", "virtual_angles"]
        error = REFERENCE.velocity(0.0) - tip_velocity(LENGTHS, Q, QD)
        np.testing.assert_allclose(named["integral"], 1e-3 * error, rtol=1e-12)
        arm = reduce_chain(LENGTHS, Q, split)
        np.testing.assert_allclose(named["virtual_lengths"], arm.lengths, rtol=1e-12)
        np.testing.assert_allclose(named["virtual_angles"], arm.angles, rtol=1e-12)
    transpose, _ = _law(JacobianTransposeMap(LENGTHS))
    assert [name for name, _ in transpose.diagnostics] == ["force", "integral"]


def test_the_law_runs_the_controllers_own_pi_map_and_posture() -> None:
    # Each of the controller's objects changes the compiled torques as it changes the numpy ones.
    rng = np.random.default_rng(5)
    for torque_map in (VirtualLinkMap(LENGTHS, 1), VirtualLinkMap(LENGTHS, 3)):
        for gains in ((2.0, 8.0), (30.0, 500.0)):
            for posture in (None, Posture(1.5, 0.25, rng.normal(size=4))):
                pi = DiscretePI.from_gains(*gains, 0.25)
                _, controller = _law(torque_map, pi, posture)
                controller.initial_integral = np.array([1e-3, -2e-3])
                controller.reset(Q, QD)
                compiled = controller.compiled()
                assert compiled is not None
                for t in (0.0, 0.25, 0.5):
                    q, qd = rng.uniform(-1, 1, 4), rng.normal(size=4)
                    expected = controller.torques(t, q, qd)
                    step = compiled.step(REFERENCE.velocity(t), q, qd)
                    np.testing.assert_allclose(step.tau, expected, rtol=1e-9, atol=1e-15)
                    np.testing.assert_allclose(
                        compiled.split_diagnostics(step.diagnostics)["force"],
                        controller.diagnostics()["force"],
                        rtol=1e-12,
                    )


def test_an_initial_integral_is_where_the_law_starts() -> None:
    _, controller = _law(VirtualLinkMap(LENGTHS, 1))
    controller.initial_integral = np.array([1e-3, -2e-3])
    controller.reset(Q, QD)
    law = controller.compiled()
    assert law is not None
    step = law.step(REFERENCE.velocity(0.0), Q, QD)
    named = law.split_diagnostics(step.diagnostics)
    np.testing.assert_array_equal(named["integral"], [1e-3, -2e-3])


def test_the_continuous_law_takes_mujocos_integral_and_gives_its_rate() -> None:
    pi = ContinuousPI(2.0, 8.0, 0.25)
    law, controller = _law(VirtualLinkMap(LENGTHS, 1), pi)
    assert law.continuous_states == 2
    z = np.array([1e-3, -1e-3])
    for _ in range(2):  # the integral is MuJoCo's: the law does not advance it
        step = law.step(REFERENCE.velocity(0.1), Q, QD, z=z)
        tau, rate = controller.derivatives(0.1, Q, QD, z)
        np.testing.assert_allclose(step.rate, rate, rtol=1e-12)
        np.testing.assert_allclose(step.tau, tau, rtol=1e-9)
        np.testing.assert_array_equal(law.split_diagnostics(step.diagnostics)["integral"], z)


def test_a_kernel_must_be_a_cfunc() -> None:
    with pytest.raises(TypeError, match="numba cfunc"):
        kernel_address(lambda: None)
    with pytest.raises(ValueError, match="expected 2 numbers"):
        _law(JacobianTransposeMap(LENGTHS))[0].step(np.zeros(3), Q, QD)


class _NumpyOnlyMap(TorqueMap):
    name = "numpy only"

    def torques(self, q: ArrayLike, force: ArrayLike) -> NDArray[np.float64]:
        jacobian = tip_jacobian(self.lengths, q)
        return np.asarray(np.einsum("...ji,...j->...i", jacobian, np.asarray(force, dtype=float)))


def test_a_map_without_a_kernel_runs_in_python() -> None:
    controller = TipPIController(
        "t", _NumpyOnlyMap(LENGTHS), REFERENCE, DiscretePI.from_gains(1, 1, 1e-3)
    )
    controller.reset(Q, QD)
    assert controller.compiled() is None


def test_the_map_kernels_python_source_gives_the_compiled_numbers() -> None:
    # numba does not bounds-check: an index past an array's end runs when compiled, while
    # the kernels' Python source raises on it.
    p = joint_positions(LENGTHS, Q)
    px, py = p[:, 0].copy(), p[:, 1].copy()
    cases: list[tuple[Any, NDArray[np.float64], int]] = [
        (virtual_link_map, np.array([1.0]), 4),
        (virtual_link_map, np.array([3.0]), 4),
        (virtual_link_map, np.array([2.0]), 0),
        (jacobian_transpose_map, np.zeros(0), 0),
    ]
    for kernel, map_params, room in cases:
        runs: list[Any] = []
        for form in (kernel, kernel.py_func):
            tau, diag = np.zeros(4), np.zeros(room)
            form(map_params, px, py, 0.3, -0.2, tau, diag)
            runs.append((tau, diag))
        for compiled, python in zip(*runs, strict=True):
            np.testing.assert_allclose(python, compiled, rtol=1e-12, atol=1e-18)
    runs = []
    posture_forms: tuple[Any, Any] = (null_space_posture, null_space_posture.py_func)
    for form in posture_forms:
        tau = np.ones(4)
        form(np.array([0.1, 0.2, 0.3, 0.4]), px, py, Q, QD, 1.5, 0.25, tau)
        runs.append(tau)
    np.testing.assert_allclose(runs[1], runs[0], rtol=1e-12)


# ---------------------------------------------------------------------------
# A torque map from outside the package


def _outside() -> object:
    sys.path.insert(0, str(EXAMPLES))
    try:
        import outside_torque_map
    finally:
        sys.path.remove(str(EXAMPLES))
    return outside_torque_map


def test_the_outside_map_kernel_gives_its_numpy_torques() -> None:
    module = _outside()
    weights = np.array([1.0, 0.9, 0.7, 0.5])
    torque_map = module.WeightedTransposeMap(LENGTHS, weights)  # type: ignore[attr-defined]
    rng = np.random.default_rng(11)
    for posture in (None, Posture(1.5, 0.25, rng.normal(size=4))):
        law, controller = _law(torque_map, DiscretePI.from_gains(20.0, 1000.0, 1e-4), posture)
        for t in (0.0, 1e-4, 2e-4):
            q, qd = rng.uniform(-1, 1, 4), rng.normal(size=4)
            expected = controller.torques(t, q, qd)
            np.testing.assert_allclose(
                law.step(REFERENCE.velocity(t), q, qd).tau, expected, rtol=1e-9, atol=1e-15
            )
    by_hand = weights * (tip_jacobian(LENGTHS, Q).T @ np.array([0.3, -0.2]))
    np.testing.assert_allclose(torque_map.torques(Q, [0.3, -0.2]), by_hand, rtol=1e-14)
    # the same map's law made at run time (compiled in each process) gives the same numbers
    made = tip_pi_law_for(module.weighted_transpose_map)  # type: ignore[attr-defined]
    law, _ = _law(torque_map)
    twin = Law(**{**law.__dict__, "state": law.state.copy(), "kernel": made.address})
    first, second = law.step([0.1, 0.0], Q, QD), twin.step([0.1, 0.0], Q, QD)
    np.testing.assert_array_equal(first.tau, second.tau)


OUTSIDE = "outside_torque_map:weighted_transpose"
RUN_FLAGS = ["--kp", "20", "--ki", "1000", "--duration", "0.05", "--window", "0.02"]


def test_the_outside_map_runs_compiled_from_the_command_line(tmp_path: Path) -> None:
    # The command line, in a fresh process, with the recording's loop printed.
    code = (
        "import sys, vlctrl.sim.loop as loop\n"
        "run = loop.run_closed_loop\n"
        "def spy(*args, **kwargs):\n"
        "    recording = run(*args, **kwargs)\n"
        "    print('LOOP', recording.loop, file=sys.stderr)\n"
        "    return recording\n"
        "loop.run_closed_loop = spy\n"
        "from vlctrl.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    out = tmp_path / "run"
    argv = ["run", "--controller", OUTSIDE, *RUN_FLAGS, "--no-log", "--no-figures"]
    done = subprocess.run(
        [sys.executable, "-c", code, *argv, "--out", str(out)],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLES), str(REPO)])},
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "LOOP compiled" in done.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["controller"] == OUTSIDE and metrics["status"] == "completed"


def test_the_outside_map_runs_compiled_in_batches_as_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(EXAMPLES))
    scenarios = [
        short_scenario(
            controller={"name": OUTSIDE, "gains": {"kp": kp, "ki": 1000.0}},
            sim={"duration": 0.05, "window": [0.02]},
        )
        for kp in (10.0, 20.0, 30.0)
    ]
    batch = run_batch([prepare(s) for s in scenarios])
    assert [run.loop for run in batch] == ["compiled"] * 3
    for scenario, run in zip(scenarios, batch, strict=True):
        prepared = prepare(scenario)
        alone = run_prepared(prepared)
        assert alone.loop == "compiled"
        slow = run_prepared(prepare(scenario), compiled=False)
        assert slow.loop == "python"
        np.testing.assert_allclose(alone.tau, slow.tau, rtol=1e-9, atol=1e-15)
        metrics = score(prepared, alone)
        assert run.metrics.rms_error_mm == metrics.rms_error_mm
        assert run.metrics.peak_torque_nm == metrics.peak_torque_nm
