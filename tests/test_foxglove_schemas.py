"""Foxglove's schemas as published, pinned by hash, and the recorder's messages against them.

Each SHA-256 below is that of the file Foxglove publishes at
github.com/foxglove/foxglove-sdk, ``schemas/jsonschema/<name>``, at the commit
vlctrl/results/mcap/foxglove/README.md names for it (FrameTransforms.json and
JointStates.json compared byte for byte with the published text; SceneUpdate.json
by its length, 56 980 characters, and its opening and closing pages). A stored
file that drifts from the published one fails here, whatever the recorder writes.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from mcap.reader import make_reader

import vlctrl.results.mcap
from vlctrl.cli import main
from vlctrl.results.mcap.schemas import foxglove_schema

FOXGLOVE_DIR = Path(vlctrl.results.mcap.__file__).parent / "foxglove"

PUBLISHED = {  # schema name: (file, commit, SHA-256 of the published file)
    "foxglove.FrameTransforms": (
        "FrameTransforms.json",
        "40ea5ebec26678aeca786d5480f6316ba94de05a",
        "976b764385b2599515f8c35b322756243e76ce933d5b87f6c8eb6149079143ad",
    ),
    "foxglove.SceneUpdate": (
        "SceneUpdate.json",
        "40ea5ebec26678aeca786d5480f6316ba94de05a",
        "a9fbaa1f728166831d2d6ea06d3142379829701892b87ad8fe430f794abb1b91",
    ),
    "foxglove.JointStates": (
        "JointStates.json",
        "1303848386a59d1d8995349dd48c679b4edd39bb",
        "74ba78ad3621a3dfdc86e424e0bd5bbd3209ed8e7430527e96f3714bb0eb320b",
    ),
}
TOPICS = {"/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate"}
TOPICS["/joints"] = "foxglove.JointStates"


def stored(name: str) -> dict[str, Any]:
    schema: dict[str, Any] = json.loads((FOXGLOVE_DIR / PUBLISHED[name][0]).read_bytes())
    return schema


@pytest.mark.parametrize("name", list(PUBLISHED))
def test_stored_schema_is_the_published_file(name: str) -> None:
    file, commit, digest = PUBLISHED[name]
    assert hashlib.sha256((FOXGLOVE_DIR / file).read_bytes()).hexdigest() == digest
    readme = (FOXGLOVE_DIR / "README.md").read_text(encoding="utf-8")
    assert f"`{file}` | `schemas/jsonschema/{file}` | {commit}" in readme
    assert stored(name)["title"] == name
    assert foxglove_schema(name) == stored(name)  # what the recorder loads is the pinned file


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("fox") / "run"
    argv = ["run", "--duration", "1.2", "--window", "0.2", "--no-figures", "--out", str(out)]
    assert main(argv) == 0
    channels: dict[str, tuple[str, dict[str, Any]]] = {}
    messages: dict[str, list[Any]] = {}
    with (out / "run.mcap").open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            channels[channel.topic] = (schema.name, json.loads(schema.data))
        for _schema, channel, message in reader.iter_messages():
            messages.setdefault(channel.topic, []).append(json.loads(message.data))
    return {"channels": channels, "messages": messages}


@pytest.mark.parametrize("topic", list(TOPICS))
def test_recorded_messages_validate_against_the_pinned_schema(
    log: dict[str, Any], topic: str
) -> None:
    name, schema = log["channels"][topic]
    assert name == TOPICS[topic]
    assert schema == stored(name)  # the channel carries the pinned schema, unchanged
    validator = jsonschema.validators.validator_for(schema)(schema)
    messages = log["messages"][topic]
    # 200 Hz over 1.2 s; /scene at t = 0 and every 1 s of simulation
    assert len(messages) == (2 if topic == "/scene" else 240)
    for message in messages:
        validator.validate(message)
