"""A control law the compiled loops run: its arrays, its compiled kernel and its layout.

A `Law` is what a controller hands the compiled loops (`Controller.compiled`):
one arm's parameter and state arrays, which only the law's own module lays
out, and the address of its kernel, a numba ``cfunc`` with the one C
signature `LAW_SIGNATURE`. The loops (`vlctrl.sim.step`) call every law
through that address, so they are compiled once for all laws and cached on
disk, and a new law or torque map is a new kernel, with no edit to the loops.

The kernel, called once per arm and control step (or RK4 stage), with
addresses and sizes as ``intp``::

    kernel(params, state, v_ref, seen, links, tau, diag, diag_size, z, rate, tip)

- ``params``, ``state``: the arm's rows of the law's arrays (`Law.params`,
  `Law.state`; the state is the law's to change);
- ``v_ref``: the reference tip velocity, `Law.tip_dim` floats [m/s];
- ``seen``: the joint angles [rad] then rates [rad/s] the controller sees,
  ``2 * links`` floats;
- ``tau``: the joint torques out [N m], ``links`` floats;
- ``diag``: the diagnostics row out, ``diag_size`` floats laid out as
  `Law.diagnostics` names them; ``diag_size`` 0 asks for none;
- ``z``: the law's continuous states to take before the step (as MuJoCo
  integrated them, `Law.continuous_states` floats), or 0 for none;
- ``rate``: where to write their derivative dz/dt, or 0 for none;
- ``tip``: where to write the tip position [m] the law computed from
  ``seen`` (`Law.tip_dim` floats), or 0 for none.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["LAW_ARGUMENTS", "Law", "LawStep", "kernel_address"]

FloatArray = NDArray[np.float64]

# The kernel's arguments, in order; each an intp (numba: ``types.void(*[types.intp] * 11)``).
LAW_ARGUMENTS = (
    "params",
    "state",
    "v_ref",
    "seen",
    "links",
    "tau",
    "diag",
    "diag_size",
    "z",
    "rate",
    "tip",
)


class LawStep(NamedTuple):
    """What one call of a law's kernel gave (`Law.step`)."""

    tau: FloatArray  # joint torques [N m], (N,)
    diagnostics: FloatArray  # the diagnostics row, (diagnostics_size,)
    rate: FloatArray  # dz/dt of its continuous states, (continuous_states,)
    tip: FloatArray  # the tip position it computed [m], (tip_dim,)


_KERNEL_TYPE = ctypes.CFUNCTYPE(None, *[ctypes.c_ssize_t] * len(LAW_ARGUMENTS))


@dataclass(frozen=True)
class Law:
    """One arm's compiled control law: its arrays, its kernel, and what the loops may ask of it.

    Attributes:
        params: The law's constants, float64, laid out by the law's module.
        state: Its mutable state, float64, continued from the controller's.
        kernel: Address of its kernel, a cfunc with the signature above.
        diagnostics: (name, size) of each diagnostic in a step's row, in order.
        link_lengths: The link lengths [m] its kinematics use, ``(N,)``.
        tip_dim: Width of the reference velocity and tip vectors (2 for a planar tip).
        continuous_states: States MuJoCo integrates for it (its ``z``), 0 for a sampled law.
    """

    params: FloatArray
    state: FloatArray
    kernel: int
    diagnostics: tuple[tuple[str, int], ...]
    link_lengths: FloatArray
    tip_dim: int = 2
    continuous_states: int = 0

    @property
    def diagnostics_size(self) -> int:
        """Length of one step's diagnostics row."""
        return sum(size for _, size in self.diagnostics)

    def split_diagnostics(self, row: FloatArray) -> dict[str, FloatArray]:
        """Name the columns of a diagnostics row as the law laid them out."""
        out: dict[str, FloatArray] = {}
        start = 0
        for name, size in self.diagnostics:
            out[name] = row[..., start : start + size]
            start += size
        return out

    def step(
        self,
        v_ref: ArrayLike,
        q: ArrayLike,
        qd: ArrayLike,
        *,
        z: ArrayLike | None = None,
    ) -> LawStep:
        """One call of the kernel from Python, as the loops make it (advances `state`).

        Args:
            v_ref: Reference tip velocity [m/s], ``(tip_dim,)``.
            q, qd: The joint state the law sees [rad, rad/s], ``(N,)`` each.
            z: Continuous states to take first (as MuJoCo integrated them), or None.
        """
        reference = _floats(v_ref, self.tip_dim)
        seen = np.concatenate([np.asarray(q, dtype=float), np.asarray(qd, dtype=float)])
        links = seen.shape[0] // 2
        out = LawStep(
            tau=np.zeros(links),
            diagnostics=np.zeros(self.diagnostics_size),
            rate=np.zeros(self.continuous_states),
            tip=np.zeros(self.tip_dim),
        )
        taken = None if z is None else _floats(z, self.continuous_states)
        for array in (self.params, self.state):
            if not (array.dtype == np.float64 and array.flags.c_contiguous):
                raise ValueError("a law's arrays must be C-contiguous float64")
        _KERNEL_TYPE(self.kernel)(
            self.params.ctypes.data,
            self.state.ctypes.data,
            reference.ctypes.data,
            seen.ctypes.data,
            links,
            out.tau.ctypes.data,
            out.diagnostics.ctypes.data,
            self.diagnostics_size,
            0 if taken is None else taken.ctypes.data,
            out.rate.ctypes.data if self.continuous_states else 0,
            out.tip.ctypes.data,
        )
        return out

    @property
    def layout(self) -> tuple[int, int, int, int]:
        """What arms must share to run in one loop: params, state, tip and continuous widths."""
        return (
            self.params.shape[0],
            self.state.shape[0],
            self.tip_dim,
            self.continuous_states,
        )


def _floats(values: ArrayLike, size: int) -> FloatArray:
    out = np.ascontiguousarray(values, dtype=float)
    if out.shape != (size,):
        raise ValueError(f"expected {size} numbers, got shape {out.shape}")
    return out


def kernel_address(kernel: object) -> int:
    """The address of a numba ``cfunc`` (its ``address``), checked to be one."""
    address = getattr(kernel, "address", None)
    if not isinstance(address, int) or address == 0:
        raise TypeError(f"a law's kernel must be a numba cfunc, got {type(kernel).__name__}")
    return address
