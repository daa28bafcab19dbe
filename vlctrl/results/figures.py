"""The paper's figures from one run: tip path, tip error, and the arm moving.

- ``trajectory.png``: reference vs actual tip path (Figs. 10, 12, 14);
- ``error.png``: x and y tip error against time, metric window shaded (Figs. 11, 13, 15);
- ``animation.gif``: the arm moving along the path (Figs. 16-18);
- ``strobe.png``: a stroboscopic still of arm poses over the run.

What is plotted comes from pure functions (`run_series`, `pose_indices`), so
a test can check the figures' data against the log rather than their pixels.
Figures are drawn on matplotlib's Agg canvas directly (never pyplot), so
nothing ever opens a window, whatever the backend.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from vlctrl.arm.kinematics import joint_positions, tip_position
from vlctrl.results.outputs import atomic_write_bytes

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from vlctrl.results.run_dir import RunResult

__all__ = [
    "ANIMATION_FRAMES",
    "FIGURE_FILES",
    "MAX_POINTS",
    "PRODUCTS",
    "STROBE_POSES",
    "SVG_FILES",
    "RunSeries",
    "error_figure",
    "error_scale",
    "figure_title",
    "pose_indices",
    "run_series",
    "strobe_figure",
    "trajectory_figure",
    "write_animation",
    "write_run_figures",
]

FloatArray = NDArray[np.float64]

FIGURE_FILES = ("trajectory.png", "error.png", "strobe.png", "animation.gif")
SVG_FILES = ("trajectory.svg", "error.svg", "strobe.svg")
PRODUCTS = FIGURE_FILES + SVG_FILES  # every file write_run_figures may write

MAX_POINTS = 2000  # samples per plotted line (a uniform stride over the run's steps)
ANIMATION_FRAMES = 100
STROBE_POSES = 12
_MM = 1e3  # m -> mm
_REFERENCE_STYLE: dict[str, Any] = {"color": "tab:purple", "linestyle": "--", "linewidth": 1.2}
_ACTUAL_STYLE: dict[str, Any] = {"color": "tab:blue", "linewidth": 1.0}


@dataclass(frozen=True)
class RunSeries:
    """A run decimated for plotting: every ``stride``-th step, and the last.

    Attributes:
        t: Times [s], ``(K,)``.
        step: Step indices, ``(K,)``.
        reference: Reference tip position [m], ``(K, 2)``.
        actual: Actual tip position [m], ``(K, 2)`` (eq. 2).
        joints: Base, joints and tip of the arm [m], ``(K, N+1, 2)``.
    """

    t: FloatArray
    step: NDArray[np.int64]
    reference: FloatArray
    actual: FloatArray
    joints: FloatArray

    @property
    def error(self) -> FloatArray:
        """Reference minus actual tip [m], ``(K, 2)`` (as `vlctrl.results.metrics`)."""
        return self.reference - self.actual


def run_series(result: RunResult, *, max_points: int = MAX_POINTS) -> RunSeries:
    """The data every figure plots: at most ``max_points`` (+1) steps, uniformly strided."""
    recording = result.recording
    lengths = result.prepared.scenario.arm.lengths
    stride = max(1, math.ceil(recording.steps / max_points))
    steps = np.arange(0, recording.steps, stride)
    if recording.steps and steps[-1] != recording.steps - 1:
        steps = np.append(steps, recording.steps - 1)
    t = recording.t[steps]
    q = recording.q[steps]
    return RunSeries(
        t=t,
        step=steps.astype(np.int64),
        reference=np.asarray(result.prepared.reference.position(t)).reshape(-1, 2),
        actual=tip_position(lengths, q).reshape(-1, 2),
        joints=joint_positions(lengths, q),
    )


def pose_indices(samples: int, count: int) -> NDArray[np.int64]:
    """``count`` indices spread evenly over ``samples`` samples, first and last included."""
    if samples <= 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.round(np.linspace(0, samples - 1, min(count, samples))).astype(np.int64))


def error_scale(series: RunSeries, window: tuple[float, float]) -> tuple[float, str]:
    """Factor and unit for the error axis: mm, or um when the window's error is under 0.1 mm."""
    error = _window_error(series, window)
    largest = float(np.max(np.abs(error))) if error.size else 0.0
    return (1e6, "µm") if largest < 1e-4 else (1e3, "mm")


def _window_error(series: RunSeries, window: tuple[float, float]) -> FloatArray:
    inside = (series.t >= window[0]) & (series.t <= window[1])
    return series.error[inside] if inside.any() else series.error


def figure_title(result: RunResult, what: str) -> str:
    """``what`` and the scenario, controller and gains, in three lines, for a figure's title."""
    s = result.prepared.scenario
    gains = s.controller.gains
    status = "" if result.recording.status == "completed" else f" [{result.recording.status}]"
    return (
        f"{what}: {s.name}{status}\n"
        f"{s.controller.name} controller, {s.trajectory.name}, {s.arm.links} links\n"
        f"gains {gains.name}: Kp = {gains.kp:g} N s/m, Ki = {gains.ki:g} N/m"
    )


def _figure(
    width: float, height: float, layout: Literal["constrained"] | None = "constrained"
) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(figure)
    return figure


def trajectory_figure(result: RunResult, series: RunSeries) -> Figure:
    """Reference vs actual tip path in the plane [mm] (Figs. 10, 12, 14)."""
    figure = _figure(5.6, 5.8)
    axes = figure.add_subplot()
    axes.plot(*(series.reference * _MM).T, label="reference", gid="reference", **_REFERENCE_STYLE)
    axes.plot(*(series.actual * _MM).T, label="actual tip", gid="actual", **_ACTUAL_STYLE)
    axes.plot(*(series.actual[0] * _MM), "o", color="black", markersize=4, label="start")
    axes.set_xlabel("x [mm]")
    axes.set_ylabel("y [mm]")
    axes.set_aspect("equal", adjustable="datalim")
    axes.grid(True, alpha=0.3)
    axes.legend(loc="best", fontsize="small")
    axes.set_title(figure_title(result, "Tip trajectory"), fontsize="medium")
    return figure


def error_figure(result: RunResult, series: RunSeries) -> Figure:
    """x and y tip error (reference minus actual) against time, window shaded (Figs. 11, 13, 15)."""
    window = result.metrics.window_s
    scale, unit = error_scale(series, window)
    in_window = _window_error(series, window)
    figure = _figure(7.0, 5.4)
    axes_x, axes_y = figure.subplots(2, 1, sharex=True)
    for axis, (axes, name) in enumerate(((axes_x, "x"), (axes_y, "y"))):
        axes.plot(series.t, series.error[:, axis] * scale, gid=f"error_{name}", **_ACTUAL_STYLE)
        rms = result.metrics.rms_error_mm[name] * scale / 1e3
        peak = result.metrics.max_abs_error_mm[name] * scale / 1e3
        label = f"metric window [{window[0]:g}, {window[1]:g}] s"
        if math.isfinite(rms):
            label += f": RMS {rms:.3g} {unit}, max |e| {peak:.3g} {unit}"
        # Scale to the window: a start-up transient many times larger would flatten the rest.
        limit = 1.3 * float(np.max(np.abs(in_window[:, axis]))) * scale
        peak_run = float(np.max(np.abs(series.error[:, axis]))) * scale
        if 0 < limit < peak_run / 1.3 and math.isfinite(limit):
            axes.set_ylim(-limit, limit)
            label += f"\n(start-up transient clipped: peak {peak_run:.3g} {unit})"
        axes.axvspan(*window, color="tab:green", alpha=0.12, gid="window", label=label)
        axes.set_ylabel(f"{name} error [{unit}]")
        axes.grid(True, alpha=0.3)
        axes.legend(loc="best", fontsize="small", framealpha=0.9)
    axes_y.set_xlabel("time [s]")
    axes_x.set_title(figure_title(result, "Tip error (reference - actual)"), fontsize="medium")
    return figure


def _arm_limits(series: RunSeries) -> tuple[tuple[float, float], tuple[float, float]]:
    # A square box around every arm pose and the path, so equal axes fill a square plot.
    points = np.concatenate([series.joints.reshape(-1, 2), series.reference]) * _MM
    low, high = points.min(axis=0), points.max(axis=0)
    centre = (low + high) / 2
    half = 0.55 * float(max(high - low)) + 1.0
    return (centre[0] - half, centre[0] + half), (centre[1] - half, centre[1] + half)


def _arm_axes(axes: Axes, series: RunSeries) -> None:
    xlim, ylim = _arm_limits(series)
    axes.set_xlim(*xlim)
    axes.set_ylim(*ylim)
    axes.set_aspect("equal")
    axes.set_xlabel("x [mm]")
    axes.set_ylabel("y [mm]")
    axes.grid(True, alpha=0.3)


def strobe_figure(result: RunResult, series: RunSeries, poses: int = STROBE_POSES) -> Figure:
    """Arm poses at evenly spaced times over the run, over the reference and tip paths."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    figure = _figure(6.0, 5.8)
    axes = figure.add_subplot()
    _arm_axes(axes, series)
    axes.plot(*(series.reference * _MM).T, label="reference", **_REFERENCE_STYLE)
    axes.plot(*(series.actual * _MM).T, label="actual tip", color="black", linewidth=0.6)
    cmap = colormaps["viridis"]
    span = float(series.t[-1]) if series.t[-1] > 0 else 1.0
    norm = Normalize(0.0, span)
    for k in pose_indices(series.t.size, poses):
        arm = series.joints[k] * _MM
        axes.plot(
            arm[:, 0],
            arm[:, 1],
            "-o",
            color=cmap(norm(series.t[k])),
            linewidth=2.0,
            markersize=3,
            alpha=0.85,
            gid="pose",
        )
    axes.plot(0, 0, "ks", markersize=6, label="base")
    axes.legend(loc="best", fontsize="small")
    figure.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=axes, label="time [s]", shrink=0.8)
    axes.set_title(figure_title(result, "Arm poses"), fontsize="medium")
    return figure


def write_animation(
    path: str | Path, result: RunResult, series: RunSeries, frames: int = ANIMATION_FRAMES
) -> Path:
    """The arm moving along the path as a GIF (Figs. 16-18), in real time, ~``frames`` frames.

    The still parts are drawn once and each frame only redraws the arm, the
    tip's trace and the clock on top (blitting), so 100 frames take well under a
    second; Pillow writes the GIF as matplotlib's PillowWriter would.
    """
    from PIL import Image

    target = Path(path)
    figure = _figure(3.6, 3.6, layout=None)  # a fixed layout: blitted frames must not move
    figure.subplots_adjust(left=0.17, right=0.96, bottom=0.13, top=0.9)
    axes = figure.add_subplot()
    _arm_axes(axes, series)
    s = result.prepared.scenario
    axes.set_title(
        f"{s.name}: {s.controller.name}, gains {s.controller.gains.name}", fontsize="small"
    )
    axes.plot(*(series.reference * _MM).T, **{**_REFERENCE_STYLE, "linewidth": 1.0})
    (trace,) = axes.plot([], [], color="black", linewidth=0.7, animated=True)
    (arm,) = axes.plot([], [], "-o", color="tab:orange", linewidth=2.5, markersize=3, animated=True)
    clock = axes.text(
        0.03, 0.95, "", transform=axes.transAxes, va="top", fontsize="small", animated=True
    )
    figure.set_dpi(72)
    canvas = figure.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(figure.bbox)  # type: ignore[attr-defined]
    frames_rgb = []
    for k in pose_indices(series.t.size, frames):
        canvas.restore_region(background)  # type: ignore[attr-defined]
        joints = series.joints[k] * _MM
        arm.set_data(joints[:, 0], joints[:, 1])
        trace.set_data(series.actual[: k + 1, 0] * _MM, series.actual[: k + 1, 1] * _MM)
        clock.set_text(f"t = {series.t[k]:.2f} s")
        for artist in (trace, arm, clock):
            axes.draw_artist(artist)
        rgba = np.asarray(canvas.buffer_rgba())  # type: ignore[attr-defined]
        frames_rgb.append(Image.fromarray(rgba[..., :3].copy()))
    # One palette for all frames, from the last (it holds every colour drawn): small and fast.
    palette = frames_rgb[-1].quantize(colors=64)
    images = [frame.quantize(palette=palette, dither=Image.Dither.NONE) for frame in frames_rgb]
    duration = max(float(series.t[-1]), 1e-9)
    frame_ms = round(1000 * min(0.2, max(0.04, duration / len(images))))
    buffer = io.BytesIO()
    images[0].save(
        buffer,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=frame_ms,
        loop=0,
        optimize=False,
    )
    return atomic_write_bytes(target, buffer.getvalue())


def _save(figure: Figure, path: Path) -> Path:
    buffer = io.BytesIO()
    figure.savefig(buffer, format=path.suffix[1:], dpi=110)
    return atomic_write_bytes(path, buffer.getvalue())


def write_run_figures(
    out_dir: str | Path, result: RunResult, *, svg: bool = False, animation: bool = True
) -> list[Path]:
    """Write the run's figures into ``out_dir`` (which must exist); return the files written.

    Args:
        out_dir: Folder to write into.
        result: The run (its recording at every step, its scenario and metrics).
        svg: Also write the stills as SVG.
        animation: Write ``animation.gif`` (the slowest figure, about 0.5 s).

    A run that recorded no step has nothing to plot: no file is written.
    """
    out = Path(out_dir)
    if result.recording.steps == 0:
        return []
    series = run_series(result)
    stills: Sequence[tuple[str, Figure]] = (
        ("trajectory", trajectory_figure(result, series)),
        ("error", error_figure(result, series)),
        ("strobe", strobe_figure(result, series)),
    )
    written = []
    for name, figure in stills:
        written.append(_save(figure, out / f"{name}.png"))
        if svg:
            written.append(_save(figure, out / f"{name}.svg"))
    if animation:
        written.append(write_animation(out / "animation.gif", result, series))
    return written
