"""Small scenario builders shared by the tests."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, cast

from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.scenario.loading import merge_mappings
from vlctrl.scenario.specs import Scenario


def short_scenario(**overrides: Any) -> Scenario:
    """A 0.5 s run scored over [0.2, 0.5] s, with any section overridden.

    The mapping is the test's own code, so a ``MODULE:NAME`` controller in it may be imported.
    """
    base: dict[str, Any] = {"sim": {"duration": 0.5, "window": [0.2]}}
    return scenario_from_mapping(merge_mappings(base, overrides), imports_allowed=True)


REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"


@contextlib.contextmanager
def restored_registries() -> Iterator[None]:
    """Undo, on exit, every controller, gain space and tuned set registered inside."""
    from vlctrl.control import plugins
    from vlctrl.control.registry import CONTROLLERS
    from vlctrl.scenario.gains import GAIN_SPACES, TUNED_GAINS

    saved: list[tuple[dict[str, Any], dict[str, Any]]] = [
        (table, dict(table))
        for table in (
            cast(dict[str, Any], CONTROLLERS._factories),
            CONTROLLERS._summaries,
            GAIN_SPACES,
            TUNED_GAINS,
            plugins._LOADED,
        )
    ]
    try:
        yield
    finally:
        for table, contents in saved:
            table.clear()
            table.update(contents)


def vlctrl_subprocess(
    *argv: str, pythonpath: Sequence[Path] = (), cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    """``python -m vlctrl ARGV`` in a fresh process with ``pythonpath`` prepended."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [*map(str, pythonpath), *filter(None, [env.get("PYTHONPATH")])]
    )
    return subprocess.run(
        [sys.executable, "-m", "vlctrl", *argv],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=600,
        check=False,
    )


def write_mcap(
    path: Path,
    *,
    metadata: dict[str, dict[str, str]],
    tip: list[dict[str, Any]] | None = None,
    compression: bool = True,
) -> Path:
    """A small valid MCAP file with these metadata records and /tip messages (JSON)."""
    from mcap.writer import CompressionType, Writer

    with path.open("wb") as stream:
        writer = Writer(
            stream, compression=CompressionType.ZSTD if compression else CompressionType.NONE
        )
        writer.start(profile="", library="tests")
        if tip is not None:
            schema = writer.register_schema(name="other.Tip", encoding="jsonschema", data=b"{}")
            channel = writer.register_channel(
                topic="/tip", message_encoding="json", schema_id=schema
            )
            for k, message in enumerate(tip):
                writer.add_message(
                    channel,
                    log_time=k * 1_000_000,
                    publish_time=k * 1_000_000,
                    data=json.dumps(message).encode(),
                )
        for name, record in metadata.items():
            writer.add_metadata(name, record)
        writer.finish()
    return path
