"""Read a run's MCAP log back: channels, counts, time span, scenario, and the error metrics.

The metrics are recomputed from /tip alone (reference minus actual tip, per
axis, over the scenario's metric window), so they check the log against the
run's metrics.json: they agree to the log's decimation (docs/inspect.md says
how closely). A truncated file (a run killed hard, or a copy cut short) is
read as far as it goes and says where it stopped.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from numpy.typing import NDArray

from vlctrl.control.registry import check_controller_name, controller_names
from vlctrl.errors import ConfigError, LogReadError
from vlctrl.references.trajectories import SPEED_PARAMETERS, trajectory_names
from vlctrl.results.metrics import CHUNK_STEPS, MetricsAccumulator
from vlctrl.scenario.loading import Registries, build_scenario
from vlctrl.scenario.specs import Scenario

__all__ = [
    "MCAP_MAGIC",
    "ChannelSummary",
    "JsonDecoderFactory",
    "RunLog",
    "TipMetrics",
    "TipSeries",
    "format_report",
    "read_log",
    "tip_metrics",
]

FloatArray = NDArray[np.float64]
MCAP_MAGIC = b"\x89MCAP0\r\n"

# A log's scenario reads back checked against vlctrl's registries, as a run's
# (`vlctrl.pipeline.scenarios.REGISTRIES`, which this stage does not import), except that a
# controller's MODULE:NAME is taken as written: reading a log someone sent never runs its code.
_REGISTRIES = Registries(
    check_controller=check_controller_name,
    controller_names=controller_names,
    trajectory_names=trajectory_names,
    speed_parameters=SPEED_PARAMETERS,
)


class JsonDecoderFactory(DecoderFactory):
    """Decodes messages whose channel says ``message_encoding = "json"``."""

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


@dataclass(frozen=True)
class ChannelSummary:
    """One channel of the log: topic, schema name, message count and time span [ns]."""

    topic: str
    schema: str
    messages: int
    start_ns: int | None
    end_ns: int | None


@dataclass(frozen=True)
class TipSeries:
    """The /tip messages as arrays: times [s], reference and actual tip position [m], ``(K, 2)``."""

    t: FloatArray
    step: NDArray[np.int64]
    reference: FloatArray
    actual: FloatArray

    @property
    def error(self) -> FloatArray:
        """Reference minus actual [m], ``(K, 2)`` (as `vlctrl.results.metrics`)."""
        return self.reference - self.actual


@dataclass(frozen=True)
class TipMetrics:
    """Tip error over the metric window, from /tip alone (same keys as metrics.json) [mm]."""

    max_abs_error_mm: dict[str, float]
    rms_error_mm: dict[str, float]
    window_s: tuple[float, float]
    samples_in_window: int


@dataclass(frozen=True)
class RunLog:
    """What `read_log` found in a file.

    Attributes:
        path: The file.
        channels: By topic, in the order they were registered.
        metadata: Metadata records by name (str -> str maps).
        attachments: ``(name, media type, size in bytes)`` of each attachment.
        tip: The /tip channel as arrays (empty if there is none).
        scenario: The run's scenario from the ``scenario`` record, or None.
        truncated: The file ends before its footer (cut short).
        problem: Why reading stopped early (empty if it did not).
        scenario_problem: Why the scenario record could not be read, if it could not.
        damaged: The file is whole (it ends with its footer) but a record in it does
            not read back: a corrupt chunk or message; ``problem`` says which.
        foreign_tip: /tip messages that are not vlctrl's ``TipState`` (another
            program's channel of that name): counted, not used for the metrics.
    """

    path: Path
    channels: dict[str, ChannelSummary]
    metadata: dict[str, dict[str, str]]
    attachments: list[tuple[str, str, int]]
    tip: TipSeries
    scenario: Scenario | None
    truncated: bool = False
    problem: str = ""
    scenario_problem: str = ""
    damaged: bool = False
    foreign_tip: int = 0

    @property
    def messages(self) -> int:
        """Messages read, on all channels."""
        return sum(c.messages for c in self.channels.values())

    @property
    def span_ns(self) -> tuple[int, int] | None:
        """First and last message log time [ns], or None if there is no message."""
        starts = [c.start_ns for c in self.channels.values() if c.start_ns is not None]
        ends = [c.end_ns for c in self.channels.values() if c.end_ns is not None]
        return (min(starts), max(ends)) if starts else None

    def metrics(self) -> TipMetrics | None:
        """The tip-error metrics over the scenario's window, or None without a scenario."""
        if self.scenario is None:
            return None
        return tip_metrics(self.tip, self.scenario.sim.resolved_window(), self.scenario.sim.dt)


def tip_metrics(tip: TipSeries, window: tuple[float, float], dt: float) -> TipMetrics:
    """Max-abs and RMS of the tip error per axis over ``window`` [s], in mm (NaN if empty).

    ``dt`` is the control step [s]; it sets the tolerance on the window's ends.
    The numbers come from `vlctrl.results.metrics.MetricsAccumulator`, fed the
    logged samples, as a run's own metrics are fed its steps.
    """
    accumulator = MetricsAccumulator([window], 0, dt)
    for first in range(0, tip.t.shape[0], CHUNK_STEPS):
        chunk = slice(first, first + CHUNK_STEPS)
        t = tip.t[chunk]
        accumulator.add(t, tip.error[chunk][None], None, [t.shape[0]])
    scored = accumulator.metrics(0, steps_planned=tip.t.shape[0])
    return TipMetrics(
        max_abs_error_mm=scored.max_abs_error_mm,
        rms_error_mm=scored.rms_error_mm,
        window_s=window,
        samples_in_window=scored.samples_in_window,
    )


# ---------------------------------------------------------------------------
# Reading


class _Collector:
    """Accumulates what a pass over the file finds."""

    def __init__(self) -> None:
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = {}
        self.starts: dict[int, int] = {}
        self.ends: dict[int, int] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: list[tuple[str, str, int]] = []
        self.tip_rows: list[tuple[float, int, float, float, float, float]] = []
        self.foreign_tip = 0  # /tip messages that are not a vlctrl TipState
        self.undecodable = 0  # messages whose bytes are not JSON

    def channel(self, channel: Channel, schema_name: str) -> None:
        if channel.id not in self.channels:
            self.channels[channel.id] = channel
            self.schemas[channel.id] = schema_name
            self.counts[channel.id] = 0

    def message(self, message: Message) -> None:
        cid = message.channel_id
        self.counts[cid] = self.counts.get(cid, 0) + 1
        self.starts[cid] = min(self.starts.get(cid, message.log_time), message.log_time)
        self.ends[cid] = max(self.ends.get(cid, message.log_time), message.log_time)

    def tip(self, log_time: int, data: bytes) -> None:
        """One /tip message, if it is a vlctrl TipState; counted as foreign otherwise."""
        try:
            tip = json.loads(data)
        except (ValueError, RecursionError):
            self.undecodable += 1
            return
        try:
            ref, act = tip["reference"]["position"], tip["actual"]["position"]
            step = int(tip["step"])
            xy = (float(ref["x"]), float(ref["y"]), float(act["x"]), float(act["y"]))
        except (KeyError, TypeError, ValueError, OverflowError):
            self.foreign_tip += 1
            return
        self.tip_rows.append((log_time * 1e-9, step, *xy))

    def tip_series(self) -> TipSeries:
        rows = np.array(self.tip_rows, dtype=float).reshape(-1, 6)
        order = np.argsort(rows[:, 0], kind="stable")
        rows = rows[order]
        return TipSeries(
            t=rows[:, 0].copy(),
            step=rows[:, 1].astype(np.int64),
            reference=rows[:, 2:4].copy(),
            actual=rows[:, 4:6].copy(),
        )

    def summaries(self) -> dict[str, ChannelSummary]:
        return {
            channel.topic: ChannelSummary(
                topic=channel.topic,
                schema=self.schemas[cid],
                messages=self.counts.get(cid, 0),
                start_ns=self.starts.get(cid),
                end_ns=self.ends.get(cid),
            )
            for cid, channel in self.channels.items()
        }


def _read_indexed(stream: IO[bytes], found: _Collector) -> None:
    """Read a complete file through its summary (raises if the footer or summary is bad)."""
    reader = make_reader(stream, validate_crcs=True)
    summary = reader.get_summary()
    if summary is None:
        raise LogReadError("the file has no summary section")
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        found.channel(channel, schema.name if schema else "")
    others = [c.topic for c in summary.channels.values() if c.topic != "/tip"]
    if others:
        for _schema, _channel, message in reader.iter_messages(others, log_time_order=False):
            found.message(message)
    for _schema, _channel, message in reader.iter_messages(topics=["/tip"]):
        found.message(message)
        found.tip(message.log_time, message.data)
    for record in reader.iter_metadata():
        found.metadata[record.name] = dict(record.metadata)
    for attachment in reader.iter_attachments():
        found.attachments.append((attachment.name, attachment.media_type, len(attachment.data)))


def _read_stream(stream: IO[bytes], found: _Collector) -> str:
    """Read records in file order as far as they go; return why it stopped ('' at the footer)."""
    schemas: dict[int, Schema] = {}
    tip_channels: set[int] = set()
    try:
        for record in StreamReader(stream, record_size_limit=1 << 30, validate_crcs=True).records:
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                schema = schemas.get(record.schema_id)
                found.channel(record, schema.name if schema else "")
                if record.topic == "/tip" and record.message_encoding == "json":
                    tip_channels.add(record.id)
            elif isinstance(record, Message):
                found.message(record)
                if record.channel_id in tip_channels:
                    found.tip(record.log_time, record.data)
            elif isinstance(record, Metadata):
                found.metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Attachment):
                found.attachments.append((record.name, record.media_type, len(record.data)))
            elif isinstance(record, Footer):
                return ""
    except Exception as exc:  # any failure to parse a damaged file ends the read, no more
        return _describe(exc)
    return "the file ends without a footer"


def _describe(exc: Exception) -> str:
    text = str(exc).strip()
    name = type(exc).__name__
    if name == "EndOfFile" or not text:
        return "the file ends in the middle of a record"
    return f"{name}: {text.splitlines()[0]}"


def _ends_with_magic(stream: IO[bytes]) -> bool:
    """Whether the file ends with the MCAP magic, as a whole file does (after its footer)."""
    stream.seek(0, 2)
    size = stream.tell()
    if size < 2 * len(MCAP_MAGIC):
        return False
    stream.seek(size - len(MCAP_MAGIC))
    return stream.read(len(MCAP_MAGIC)) == MCAP_MAGIC


def _open(path: Path) -> IO[bytes]:
    if not path.exists():
        raise LogReadError(f"{path} does not exist")
    if path.is_dir():
        raise LogReadError(f"{path} is a directory, not an MCAP file (try {path}/run.mcap)")
    try:
        stream = path.open("rb")
    except OSError as exc:
        raise LogReadError(f"cannot read {path}: {exc.strerror}") from None
    head = stream.read(len(MCAP_MAGIC))
    stream.seek(0)
    if head != MCAP_MAGIC:
        stream.close()
        if not head:
            raise LogReadError(f"{path} is empty, not an MCAP file")
        if MCAP_MAGIC.startswith(head):
            raise LogReadError(f"{path} is truncated inside its first 8 bytes: nothing to read")
        raise LogReadError(f"{path} is not an MCAP file (it does not start with the MCAP magic)")
    return stream


def read_log(path: str | Path) -> RunLog:
    """Read an MCAP run log written by `vlctrl.results.mcap.McapRecorder` (or any MCAP file).

    A complete file is read through its index with the ``mcap`` reader; one
    cut short is read record by record up to the cut, and comes back with
    ``truncated`` set and ``problem`` saying where reading stopped.

    Raises:
        LogReadError: the file is missing, unreadable, or not MCAP at all.
    """
    path = Path(path)
    with _open(path) as stream:
        found = _Collector()
        problem = ""
        try:
            _read_indexed(stream, found)
        except Exception:  # no valid footer, summary or chunk: read what is there, in order
            stream.seek(0)
            found = _Collector()
            problem = _read_stream(stream, found)
        whole = _ends_with_magic(stream)
    # A file that ends with its footer but does not read through was damaged, not cut short.
    damaged = bool(problem) and whole
    truncated = bool(problem) and not whole
    if not problem and found.undecodable:
        damaged = True
        problem = f"{found.undecodable} /tip messages are not JSON"
    scenario, scenario_problem = _scenario(found.metadata)
    return RunLog(
        path=path,
        channels=found.summaries(),
        metadata=found.metadata,
        attachments=found.attachments,
        tip=found.tip_series(),
        scenario=scenario,
        truncated=truncated,
        problem=problem,
        scenario_problem=scenario_problem,
        damaged=damaged,
        foreign_tip=found.foreign_tip,
    )


def _scenario(metadata: dict[str, dict[str, str]]) -> tuple[Scenario | None, str]:
    record = metadata.get("scenario")
    if record is None or "json" not in record:
        return None, "" if record is None else "the scenario record has no 'json' key"
    try:
        data = json.loads(record["json"])
    except (ValueError, RecursionError) as exc:
        return None, f"the scenario record is not JSON: {str(exc).splitlines()[0][:200]}"
    try:
        return build_scenario(data, _REGISTRIES, source="log scenario"), ""
    except ConfigError as exc:
        return None, f"the scenario record does not read back: {str(exc)[:500]}"
    except RecursionError:
        return None, "the scenario record does not read back: it is nested too deeply"


# ---------------------------------------------------------------------------
# Report


def _number(text: str | None, spec: str) -> str:
    """A metadata value that should be a number, formatted; as written (quoted) if it is not."""
    try:
        value = float(text) if text is not None else math.nan
    except ValueError:
        return repr(text)
    return format(value, spec)


def _seconds(ns: int | None) -> str:
    return "-" if ns is None else f"{ns * 1e-9:.4f}"


def format_report(log: RunLog) -> str:
    """What `vlctrl inspect` prints: a readable account of the log."""
    lines = [f"{log.path}: {log.messages} messages on {len(log.channels)} channels"]
    span = log.span_ns
    if span is not None:
        lines[0] += f", t = {span[0] * 1e-9:.4f} to {span[1] * 1e-9:.4f} s (simulation time)"
    if log.truncated:
        lines.append(f"  TRUNCATED: {log.problem}; what follows is what could be read")
    if log.damaged:
        lines.append(f"  DAMAGED: {log.problem}; what follows is what could be read")
    status = log.metadata.get("status")
    if status is not None:
        text = f"  run status: {status.get('status', '?')}"
        if status.get("reason"):
            text += f" ({status['reason']})"
        text += (
            f"; {status.get('steps_completed', '?')} of {status.get('steps_planned', '?')} "
            f"steps, run end t = {_number(status.get('end_time_s'), '.4f')} s"
        )
        lines.append(text)
    elif not log.truncated:
        lines.append("  run status: not recorded (not a vlctrl log?)")
    else:
        lines.append("  run status: not recorded (the file was cut before the run finished)")
    versions = log.metadata.get("versions")
    if versions:
        lines.append("  versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()))
    log_info = log.metadata.get("log")
    if log_info:
        lines.append(
            f"  log rate {_number(log_info.get('rate_hz'), 'g')} Hz (every "
            f"{log_info.get('stride_steps', '?')} control steps of {log_info.get('dt_s', '?')} s)"
        )
    lines.append("channels:")
    width = max([len(c.topic) for c in log.channels.values()] + [5])
    schema_width = max([len(c.schema) for c in log.channels.values()] + [6])
    for c in log.channels.values():
        lines.append(
            f"  {c.topic:<{width}}  {c.schema:<{schema_width}}  {c.messages:>7} messages  "
            f"t = {_seconds(c.start_ns)} to {_seconds(c.end_ns)} s"
        )
    for name, media_type, size in log.attachments:
        lines.append(f"attachment: {name} ({media_type}, {size} bytes)")
    lines.extend(_scenario_lines(log))
    lines.extend(_metric_lines(log))
    return "\n".join(lines)


def _scenario_lines(log: RunLog) -> list[str]:
    s = log.scenario
    if s is None:
        lines = [f"scenario: {log.scenario_problem or 'none recorded'}"]
        if log.foreign_tip:
            lines.append(
                f"  /tip: {log.foreign_tip} messages that are not vlctrl's TipState "
                "(another program's channel?)"
            )
        return lines
    from vlctrl.results.records import describe_scenario
    from vlctrl.scenario.loading import scenario_to_mapping

    lines = [f"scenario {s.name}: {describe_scenario(s)}"]
    for section, values in scenario_to_mapping(s).items():
        if isinstance(values, dict):
            items = ", ".join(f"{key} = {json.dumps(value)}" for key, value in values.items())
            lines.append(f"  [{section}] {items}")
    return lines


def _metric_lines(log: RunLog) -> list[str]:
    metrics = log.metrics()
    if metrics is None:
        return ["tip error: no scenario, so no metric window"]
    if "/tip" not in log.channels:
        return ["tip error: the log has no /tip channel"]
    if log.foreign_tip:
        return [
            f"tip error: {log.foreign_tip} messages on /tip are not vlctrl's TipState "
            "(another program's channel?): not used"
        ]
    start, end = metrics.window_s
    head = f"tip error from /tip over [{start:g}, {end:g}] s ({metrics.samples_in_window} samples)"
    if not metrics.samples_in_window:
        return [f"{head}: no samples in the window"]
    mx, rms = metrics.max_abs_error_mm, metrics.rms_error_mm
    return [
        f"{head}:",
        f"  max |e| x {mx['x']:.4g} mm, y {mx['y']:.4g} mm; "
        f"RMS x {rms['x']:.4g} mm, y {rms['y']:.4g} mm",
    ]
