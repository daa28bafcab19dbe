"""The paper's figures: the files are real images, and what they plot is the run's log."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import short_scenario
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import GifImagePlugin, Image

from vlctrl.pipeline.runs import RunResult
from vlctrl.results.figures import (
    ANIMATION_FRAMES,
    error_figure,
    pose_indices,
    run_series,
    strobe_figure,
    trajectory_figure,
    write_run_figures,
)
from vlctrl.results.log_reader import read_log
from vlctrl.results.mcap import McapRecorder
from vlctrl.results.metrics import compute_metrics
from vlctrl.sim.loop import run_closed_loop
from vlctrl.sim.runner import prepare

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunResult, Path]:
    """A short run with its MCAP log (every 20 steps) and its figures, SVG included."""
    out = tmp_path_factory.mktemp("figures")
    scenario = short_scenario(name="figure-test")
    prepared = prepare(scenario)
    recorder = McapRecorder(out / "run.mcap", prepared, rate_hz=500)
    recording = run_closed_loop(
        prepared.model,
        prepared.controller,
        scenario.sim.steps,
        reference=prepared.reference,
        recorders=[recorder],
    )
    metrics = compute_metrics(
        recording, scenario.arm.lengths, prepared.reference, scenario.sim.resolved_window()
    )
    result = RunResult(prepared, recording, metrics)
    written = write_run_figures(out, result, svg=True)
    assert [p.name for p in written] == [
        "trajectory.png",
        "trajectory.svg",
        "error.png",
        "error.svg",
        "strobe.png",
        "strobe.svg",
        "animation.gif",
    ]
    return result, out


def test_the_figure_files_are_valid_images_of_sensible_size(run: Any) -> None:
    _, out = run
    for name in ("trajectory.png", "error.png", "strobe.png"):
        path = out / name
        assert path.read_bytes()[:8] == PNG
        assert 10_000 < path.stat().st_size < 1_000_000, name
        with Image.open(path) as image:
            image.verify()
        with Image.open(path) as image:
            width, height = image.size
            assert 400 < width < 1200 and 400 < height < 1200
            # Not blank: a figure has ink, a lot of white, and more than a few colours.
            pixels = np.asarray(image.convert("L"))
            assert 0.5 < (pixels > 250).mean() < 0.99
    gif = out / "animation.gif"
    assert gif.read_bytes()[:6] == b"GIF89a"
    assert 20_000 < gif.stat().st_size < 2_000_000
    with Image.open(gif) as image:
        assert isinstance(image, GifImagePlugin.GifImageFile)
        assert image.n_frames == ANIMATION_FRAMES
        first = np.asarray(image.convert("RGB"))
        image.seek(image.n_frames - 1)
        last = np.asarray(image.convert("RGB"))
        assert (first != last).any()  # the arm moved
    for name in ("trajectory.svg", "error.svg", "strobe.svg"):
        text = (out / name).read_text()
        assert text.startswith("<?xml") and "<svg" in text


def test_the_trajectory_figure_plots_the_logged_tip_path(run: Any) -> None:
    result, out = run
    series = run_series(result)
    figure = trajectory_figure(result, series)
    assert isinstance(figure.canvas, FigureCanvasAgg)  # drawn off-screen, never a window
    lines = {line.get_gid(): line for line in figure.axes[0].get_lines() if line.get_gid()}
    plotted_mm = {
        gid: np.column_stack([line.get_xdata(), line.get_ydata()]) for gid, line in lines.items()
    }
    np.testing.assert_array_equal(plotted_mm["reference"], series.reference * 1e3)
    np.testing.assert_array_equal(plotted_mm["actual"], series.actual * 1e3)
    plotted = {gid: xy / 1e3 for gid, xy in plotted_mm.items()}
    # At every step both the figure and the log hold, they hold the same tip.
    log = read_log(out / "run.mcap")
    common, in_figure, in_log = np.intersect1d(series.step, log.tip.step, return_indices=True)
    assert common.size >= 20
    np.testing.assert_allclose(plotted["actual"][in_figure], log.tip.actual[in_log], atol=1e-15)
    np.testing.assert_allclose(
        plotted["reference"][in_figure], log.tip.reference[in_log], atol=1e-15
    )
    axes = figure.axes[0]
    assert axes.get_xlabel() == "x [mm]" and axes.get_ylabel() == "y [mm]"
    title = axes.get_title()
    assert "figure-test" in title and "virtual-link" in title
    assert "Kp = 0.5 N s/m" in title and "Ki = 0.01 N/m" in title


def test_the_error_figure_plots_the_error_and_marks_the_window(run: Any) -> None:
    result, _ = run
    series = run_series(result)
    figure = error_figure(result, series)
    top, bottom = figure.axes
    for axes, axis in ((top, 0), (bottom, 1)):
        (line,) = [line for line in axes.get_lines() if line.get_gid()]
        np.testing.assert_array_equal(line.get_xdata(), series.t)
        plotted = np.asarray(line.get_ydata(), dtype=float)
        np.testing.assert_allclose(plotted, series.error[:, axis] * 1e3)  # mm
        (window,) = [p for p in axes.patches if p.get_gid() == "window"]
        span = window.get_path().get_extents(window.get_patch_transform())
        assert (span.x0, span.x1) == pytest.approx(result.metrics.window_s)
    assert top.get_ylabel() == "x error [mm]" and bottom.get_ylabel() == "y error [mm]"
    assert bottom.get_xlabel() == "time [s]"


def test_the_strobe_draws_arm_poses_from_base_to_tip(run: Any) -> None:
    result, _ = run
    series = run_series(result)
    figure = strobe_figure(result, series, poses=5)
    poses = [line for line in figure.axes[0].get_lines() if line.get_gid() == "pose"]
    assert len(poses) == 5
    for line, k in zip(poses, pose_indices(series.t.size, 5), strict=True):
        xy = np.column_stack([line.get_xdata(), line.get_ydata()]) / 1e3
        np.testing.assert_allclose(xy[0], [0.0, 0.0], atol=1e-15)
        np.testing.assert_allclose(xy[-1], series.actual[k], atol=1e-12)


def test_run_series_strides_uniformly_and_keeps_the_last_step(run: Any) -> None:
    result, _ = run
    series = run_series(result, max_points=1000)
    steps = result.recording.steps
    assert series.step[0] == 0 and series.step[-1] == steps - 1
    assert set(np.diff(series.step[:-1])) == {5}
    np.testing.assert_array_equal(series.t, result.recording.t[series.step])


def test_pose_indices() -> None:
    np.testing.assert_array_equal(pose_indices(101, 5), [0, 25, 50, 75, 100])
    assert pose_indices(3, 10).tolist() == [0, 1, 2]
    assert pose_indices(0, 10).size == 0


def test_no_figures_for_a_run_that_recorded_nothing(run: Any, tmp_path: Path) -> None:
    result, _ = run
    recording = dataclasses.replace(
        result.recording,
        t=result.recording.t[:0],
        q=result.recording.q[:0],
        qd=result.recording.qd[:0],
        tau=result.recording.tau[:0],
        status="error",
    )
    empty = RunResult(result.prepared, recording, result.metrics)
    assert write_run_figures(tmp_path, empty) == []
    assert list(tmp_path.iterdir()) == []


def test_stills_only_without_animation_or_svg(run: Any, tmp_path: Path) -> None:
    result, _ = run
    written = write_run_figures(tmp_path, result, animation=False)
    assert sorted(p.name for p in written) == ["error.png", "strobe.png", "trajectory.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [p.name for p in sorted(written)]
