"""Small scenario builders shared by the tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from vlctrl.scenario.loading import merge_mappings, scenario_from_mapping
from vlctrl.scenario.specs import Scenario


def short_scenario(**overrides: Any) -> Scenario:
    """A 0.5 s run scored over [0.2, 0.5] s, with any section overridden."""
    base: dict[str, Any] = {"sim": {"duration": 0.5, "window": [0.2]}}
    return scenario_from_mapping(merge_mappings(base, overrides))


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
