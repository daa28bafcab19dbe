"""An MCAP log of a run that opens in Foxglove: the arm in 3D, the tip, the joints, the controller.

`McapRecorder` is a `vlctrl.sim.loop.Recorder`. Every message is JSON on a
JSON-schema channel, logged at the simulation time in nanoseconds:

- ``/tf`` (``foxglove.FrameTransforms``): frames ``link1`` ... ``linkN`` at the
  joints, x along each link, and ``tip``, all children of ``world`` (the
  paper's frames {1}-{4} and {0} of Fig. 1);
- ``/scene`` (``foxglove.SceneUpdate``): each link as a cylinder frame-locked
  to its link frame, the tip as a sphere, and the reference path in ``world``;
  sent at the start and every `SCENE_PERIOD_S` so a seek in Foxglove finds it;
- ``/joints`` (``foxglove.JointStates``): per joint, position [rad], velocity
  [rad/s] and effort, the applied torque [N*m];
- ``/tip`` (``vlctrl.TipState``): reference and actual tip position [m] and
  velocity [m/s], and the error (reference minus actual), per axis;
- ``/controller`` (``vlctrl.ControllerDiagnostics``): whatever the controller's
  ``diagnostics`` holds, by name.

Metadata records ``scenario`` (key ``json``: the resolved scenario),
``versions``, ``log`` (rate and stride) and, when the run ends however it
ends, ``status``; the MJCF is attached as ``model.xml``. The file is written
under a temporary name in the target folder and renamed when finished, so a
file called run.mcap is always complete; an interrupted run still finishes it.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np
import orjson
from mcap.writer import CompressionType, Writer
from numpy.typing import NDArray

from vlctrl import interrupts
from vlctrl.arm.kinematics import absolute_angles, joint_positions, tip_position, tip_velocity
from vlctrl.errors import ConfigError, OutputWriteError
from vlctrl.recording import Recording, Sample
from vlctrl.results import outputs
from vlctrl.results.mcap.schemas import (
    CONTROLLER_SCHEMA_NAME,
    TIP_SCHEMA,
    TIP_SCHEMA_NAME,
    controller_schema,
    foxglove_schema,
)
from vlctrl.results.outputs import publish_temporary, temporary_for, write_error
from vlctrl.results.records import versions
from vlctrl.scenario.loading import scenario_to_mapping

if TYPE_CHECKING:
    from vlctrl.sim.runner import Prepared

__all__ = [
    "DEFAULT_LOG_RATE_HZ",
    "SCENE_PERIOD_S",
    "TOPICS",
    "McapRecorder",
    "frame_names",
    "log_stride",
]

FloatArray = NDArray[np.float64]

# 200 Hz: every 50th step at the default dt, a log small and cheap beside the run it records
# (bench/logging_overhead.py measures size and cost against the rate; docs/inspect.md).
DEFAULT_LOG_RATE_HZ = 200.0
SCENE_PERIOD_S = 1.0  # how often /scene is sent again [s of simulation time]
PATH_POINTS = 600  # points of the reference path drawn in /scene
_BATCH = 64  # samples turned into messages at once (kinematics vectorised over the batch)
# Chunk size before compression: a file cut short (a run killed hard) loses at most the chunk
# being built, about 0.5 s of simulation at the default rate.
_CHUNK_BYTES = 256 * 1024

TOPICS = {
    "/tf": "foxglove.FrameTransforms",
    "/scene": "foxglove.SceneUpdate",
    "/joints": "foxglove.JointStates",
    "/tip": TIP_SCHEMA_NAME,
    "/controller": CONTROLLER_SCHEMA_NAME,
}

_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
# Turns a cylinder's axis (its z) onto the link's x axis: 90 degrees about y.
_Z_TO_X = {"x": 0.0, "y": math.sqrt(0.5), "z": 0.0, "w": math.sqrt(0.5)}
_LINK_COLOURS = ((0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16))


def log_stride(rate_hz: float, dt: float) -> int:
    """Control steps between logged samples for a log rate [Hz] at control step ``dt`` [s].

    Raises:
        ConfigError: the rate is not positive and finite, or is above the control rate.
    """
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, int | float):
        raise ConfigError(f"log rate must be a number in Hz, got {rate_hz!r}")
    if not math.isfinite(rate_hz) or rate_hz <= 0:
        raise ConfigError(f"log rate must be positive and finite, got {rate_hz!r} Hz")
    control_rate = 1.0 / dt
    if rate_hz > control_rate * (1 + 1e-9):
        raise ConfigError(
            f"log rate {rate_hz:g} Hz is above the control rate 1/dt = {control_rate:g} Hz"
        )
    return max(1, round(control_rate / rate_hz))


def frame_names(links: int) -> list[str]:
    """The /tf child frames: ``link1`` ... ``linkN`` then ``tip`` (parent of all: ``world``)."""
    return [f"link{i + 1}" for i in range(links)] + ["tip"]


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _encode(message: dict[str, Any]) -> bytes:
    # orjson rather than json: encoding sets the logging overhead, and orjson is the faster
    # encoder; it writes the shortest repr that round-trips each float, and NaN/Inf (never
    # expected from a finished step) as null.
    return orjson.dumps(message)


def _colour(rgb: Sequence[float], alpha: float = 1.0) -> dict[str, float]:
    return {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": alpha}


def _entity(stamp: dict[str, int], frame: str, entity_id: str, **primitives: Any) -> dict[str, Any]:
    # foxglove.SceneEntity requires every primitive list, empty or not.
    entity: dict[str, Any] = {
        "timestamp": stamp,
        "frame_id": frame,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame != "world",
        "metadata": [],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts"):
        entity[kind] = primitives.get(kind, [])
    entity["models"] = []
    return entity


def _sphere(x: float, diameter: float, colour: dict[str, float]) -> dict[str, Any]:
    return {
        "pose": {"position": {"x": x, "y": 0.0, "z": 0.0}, "orientation": _IDENTITY},
        "size": {"x": diameter, "y": diameter, "z": diameter},
        "color": colour,
    }


def scene_update(
    stamp: dict[str, int], lengths: Sequence[float], path: FloatArray
) -> dict[str, Any]:
    """The /scene message: links frame-locked to their frames, tip, reference path [m]."""
    thickness = 0.08 * min(lengths)
    entities = []
    for i, length in enumerate(lengths):
        colour = _colour(_LINK_COLOURS[i % len(_LINK_COLOURS)])
        cylinder = {
            "pose": {"position": {"x": length / 2, "y": 0.0, "z": 0.0}, "orientation": _Z_TO_X},
            "size": {"x": thickness, "y": thickness, "z": length},
            "bottom_scale": 1.0,
            "top_scale": 1.0,
            "color": colour,
        }
        joint = _sphere(0.0, 1.6 * thickness, _colour((0.3, 0.3, 0.3)))
        entities.append(
            _entity(stamp, f"link{i + 1}", f"link{i + 1}", cylinders=[cylinder], spheres=[joint])
        )
    entities.append(
        _entity(stamp, "tip", "tip", spheres=[_sphere(0.0, 1.2 * thickness, _colour((0, 0, 0)))])
    )
    line = {
        "type": 0,  # LINE_STRIP
        "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _IDENTITY},
        "thickness": 2.0,
        "scale_invariant": True,  # 2 px whatever the zoom
        "points": [{"x": x, "y": y, "z": 0.0} for x, y in path.tolist()],
        "color": _colour((0.58, 0.4, 0.74)),
        "colors": [],
        "indices": [],
    }
    entities.append(_entity(stamp, "world", "reference", lines=[line]))
    return {"deletions": [], "entities": entities}


class McapRecorder:
    """Write a run to an MCAP file for Foxglove and `vlctrl inspect` (see the module docstring).

    Args:
        path: The file to write (e.g. ``DIR/run.mcap``); its folder must exist.
            Until `finish` it is written under a temporary name beside it.
        prepared: The run's scenario, model, reference and controller.
        rate_hz: Log rate [Hz], rounded to a whole number of control steps
            (`every`); the actual rate is `rate_hz` after construction.

    Raises:
        ConfigError: bad rate, or the file cannot be created.
    """

    def __init__(
        self, path: str | Path, prepared: Prepared, *, rate_hz: float = DEFAULT_LOG_RATE_HZ
    ) -> None:
        scenario = prepared.scenario
        self.path = Path(path)
        self.every = log_stride(rate_hz, scenario.sim.dt)
        self.rate_hz = 1.0 / (self.every * scenario.sim.dt)
        self.finished = False
        self.messages = 0
        self._lengths = np.asarray(scenario.arm.lengths, dtype=float)
        self._reference = prepared.reference
        self._frames = frame_names(scenario.arm.links)
        self._joint_names = [f"joint{i + 1}" for i in range(scenario.arm.links)]
        self._scene_every = max(1, round(SCENE_PERIOD_S / scenario.sim.dt))
        self._next_scene = 0
        self._path_xy = np.asarray(
            prepared.reference.position(np.linspace(0.0, scenario.sim.duration, PATH_POINTS))
        )
        self._pending: list[Sample] = []
        self._sequence: dict[str, int] = dict.fromkeys(TOPICS, 0)
        self._last_ns: int | None = None
        self.error = ""  # why the file could not be written, if it could not
        handle, self._temporary = temporary_for(self.path)
        self._stream: IO[bytes] = outputs.open_temporary(handle, self.path)
        try:
            self._writer = Writer(
                self._stream, chunk_size=_CHUNK_BYTES, compression=CompressionType.ZSTD
            )
            self._writer.start(profile="", library=f"vlctrl {versions()['vlctrl']}")
            self._channels: dict[str, int] = {}
            for topic in ("/tf", "/scene", "/joints"):
                self._channels[topic] = self._register(topic, foxglove_schema(TOPICS[topic]))
            self._channels["/tip"] = self._register("/tip", TIP_SCHEMA)
            self._writer.add_metadata(
                "scenario", {"json": json.dumps(scenario_to_mapping(scenario))}
            )
            self._writer.add_metadata("versions", versions())
            self._writer.add_metadata(
                "log",
                {
                    "rate_hz": repr(self.rate_hz),
                    "stride_steps": str(self.every),
                    "dt_s": repr(scenario.sim.dt),
                    "scene_period_s": repr(SCENE_PERIOD_S),
                    "time": "simulation time since the start of the run, ns",
                    "frames": ", ".join(["world", *self._frames]),
                },
            )
            self._writer.add_attachment(
                create_time=time.time_ns(),
                log_time=0,
                name="model.xml",
                media_type="application/xml",
                data=prepared.mjcf.encode("utf-8"),
            )
        except OSError as exc:
            raise self._failed(exc) from None
        except BaseException:
            self._abandon()
            raise

    def _register(self, topic: str, schema: dict[str, Any]) -> int:
        schema_id = self._writer.register_schema(
            name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode("utf-8")
        )
        return self._writer.register_channel(
            topic=topic, message_encoding="json", schema_id=schema_id
        )

    def discard(self) -> None:
        """Close and delete the unfinished file, for a run that never reached the loop."""
        if not self.finished:
            self._abandon()

    def _abandon(self) -> None:
        self.finished = True
        with contextlib.suppress(OSError):  # closing flushes: a full disk fails again here
            self._stream.close()
        self._temporary.unlink(missing_ok=True)

    def _failed(self, exc: OSError) -> OutputWriteError:
        """Give up on a file that cannot be written: remove it, say why once."""
        error = write_error(self.path, exc)
        self.error = str(error)
        self._abandon()
        return error

    # -- Recorder protocol -------------------------------------------------

    def record(self, sample: Sample) -> None:
        """Queue one sample; every `_BATCH` samples are turned into messages and written."""
        if self.finished:
            raise RuntimeError("McapRecorder.record after finish")
        self._pending.append(sample)
        if len(self._pending) >= _BATCH:
            # A signal inside the mcap writer could leave half a record in the chunk being
            # built, and the file unreadable from there on: held, it arrives between batches.
            with interrupts.deferred():
                try:
                    self._flush()
                except OSError as exc:
                    raise self._failed(exc) from None

    def finish(self, recording: Recording) -> None:
        """Write what is queued and the ``status`` record, close the file and rename it."""
        if self.finished:
            return
        with interrupts.deferred():
            self._finish(recording)

    def _finish(self, recording: Recording) -> None:
        try:
            self._flush()
            end = float(recording.t[-1]) if recording.steps else 0.0
            self._writer.add_metadata(
                "status",
                {
                    "status": recording.status,
                    "reason": recording.reason,
                    "steps_completed": str(recording.steps),
                    "steps_planned": str(recording.steps_planned),
                    "end_time_s": repr(end),
                    "last_message_time_ns": "" if self._last_ns is None else str(self._last_ns),
                    "messages": str(self.messages),
                    "wall_time_s": repr(recording.wall_time_s),
                },
            )
            self._writer.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
            self._stream.close()
            publish_temporary(self._temporary, self.path)
            self.finished = True
        except OSError as exc:
            raise self._failed(exc) from None
        except BaseException:
            self._abandon()
            raise

    # -- messages ------------------------------------------------------------

    def _write(self, topic: str, ns: int, message: dict[str, Any]) -> None:
        sequence = self._sequence[topic]
        self._sequence[topic] = sequence + 1
        self._writer.add_message(
            self._channels[topic],
            log_time=ns,
            data=_encode(message),
            publish_time=ns,
            sequence=sequence,
        )
        self.messages += 1

    def _flush(self) -> None:
        samples, self._pending = self._pending, []
        if not samples:
            return
        if "/controller" not in self._channels:
            sizes = {name: int(np.size(v)) for name, v in samples[0].diagnostics.items()}
            self._channels["/controller"] = self._register("/controller", controller_schema(sizes))
        t = np.array([s.t for s in samples])
        q = np.stack([s.q for s in samples])
        qd = np.stack([s.qd for s in samples])
        joints = joint_positions(self._lengths, q)  # (K, N+1, 2)
        phi = absolute_angles(q)  # (K, N)
        phi = np.concatenate([phi, phi[:, -1:]], axis=1)  # the tip frame continues the last link
        quat_z, quat_w = np.sin(phi / 2).tolist(), np.cos(phi / 2).tolist()
        frames_xy = joints.tolist()  # link i+1's frame sits at joint i (row 0 the base), tip last
        tip = tip_position(self._lengths, q)
        tip_v = tip_velocity(self._lengths, q, qd)
        ref = np.asarray(self._reference.position(t))
        ref_v = np.asarray(self._reference.velocity(t))
        tip_rows = np.concatenate([ref, ref_v, tip, tip_v, ref - tip, ref_v - tip_v], axis=1)
        for i, sample in enumerate(samples):
            ns = round(sample.t * 1e9)
            stamp = _stamp(ns)
            if sample.step >= self._next_scene:
                self._write(
                    "/scene", ns, scene_update(stamp, self._lengths.tolist(), self._path_xy)
                )
                self._next_scene = (sample.step // self._scene_every + 1) * self._scene_every
            self._write("/tf", ns, self._transforms(stamp, frames_xy[i], quat_z[i], quat_w[i]))
            self._write(
                "/joints",
                ns,
                {
                    "timestamp": stamp,
                    "joints": [
                        {"name": name, "position": p, "velocity": v, "effort": e}
                        for name, p, v, e in zip(
                            self._joint_names,
                            sample.q.tolist(),
                            sample.qd.tolist(),
                            sample.tau.tolist(),
                            strict=True,
                        )
                    ],
                },
            )
            r = tip_rows[i].tolist()
            self._write(
                "/tip",
                ns,
                {
                    "timestamp": stamp,
                    "step": sample.step,
                    "reference": _point(r[0:4]),
                    "actual": _point(r[4:8]),
                    "error": _point(r[8:12]),
                },
            )
            controller: dict[str, Any] = {"timestamp": stamp, "step": sample.step}
            for name, value in sample.diagnostics.items():
                controller[name] = np.ravel(value).tolist()
            self._write("/controller", ns, controller)
            self._last_ns = ns

    def _transforms(
        self,
        stamp: dict[str, int],
        origins: list[list[float]],
        quat_z: list[float],
        quat_w: list[float],
    ) -> dict[str, Any]:
        # Frame i (link i+1) sits at joint i; the tip frame at the tip; all in world.
        return {
            "transforms": [
                {
                    "timestamp": stamp,
                    "parent_frame_id": "world",
                    "child_frame_id": frame,
                    "translation": {"x": xy[0], "y": xy[1], "z": 0.0},
                    "rotation": {"x": 0.0, "y": 0.0, "z": z, "w": w},
                }
                for frame, xy, z, w in zip(self._frames, origins, quat_z, quat_w, strict=True)
            ]
        }


def _point(values: list[float]) -> dict[str, dict[str, float]]:
    return {
        "position": {"x": values[0], "y": values[1]},
        "velocity": {"x": values[2], "y": values[3]},
    }
