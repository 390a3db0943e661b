"""Build MCAP files with the plain `mcap` package, as a third party following docs/log-format.md would.

No project code here, so tests can make logs the project's own writer refuses to write (NaN, time
going backwards, foreign schemas) and prove the reader accepts what the docs promise.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.writer import Writer

SCHEMA_DIR = Path(__file__).resolve().parents[3] / "core" / "logs" / "schemas"
T0_NS = 1_700_000_000_000_000_000


def schema_file(name: str) -> bytes:
    return (SCHEMA_DIR / name).read_bytes()


@dataclass
class RawChannel:
    topic: str
    messages: list[bytes]  # written 100 ms apart from T0_NS
    message_encoding: str = "json"
    schema_name: str = "fleetcast.log.PerceptionFrame"
    schema_encoding: str = "jsonschema"
    schema_data: bytes = field(default_factory=lambda: schema_file("perception_frame.schema.json"))


def write_raw(path: Path, channels: list[RawChannel], **writer_options: Any) -> Path:
    with open(path, "wb") as stream:
        writer = Writer(stream, **writer_options)
        writer.start()
        for ch in channels:
            schema_id = writer.register_schema(ch.schema_name, ch.schema_encoding, ch.schema_data)
            channel_id = writer.register_channel(ch.topic, ch.message_encoding, schema_id)
            for k, data in enumerate(ch.messages):
                t = T0_NS + k * 100_000_000
                writer.add_message(channel_id, log_time=t, data=data, publish_time=t)
        writer.finish()
    return path


def obstacle(track_id: str = "car-1", x: float = 0.0, **overrides: Any) -> dict[str, Any]:
    out = {"track_id": track_id, "type": "vehicle", "x": x, "y": 2.0, "heading": 0.1, "vx": 5.0,
           "vy": 0.0, "length": 4.5, "width": 1.8}
    out.update(overrides)
    return out


def frame(k: int, obstacles: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    return {"timestamp_ns": T0_NS + k * 100_000_000,
            "obstacles": [obstacle(x=0.5 * k)] if obstacles is None else obstacles}


def json_messages(docs: list[dict[str, Any]]) -> list[bytes]:
    # json.dumps writes NaN and Infinity unless told not to: exactly what a careless writer produces.
    return [json.dumps(d).encode() for d in docs]


def frames_channel(docs: list[dict[str, Any]], topic: str = "/perception/obstacles") -> RawChannel:
    return RawChannel(topic, json_messages(docs))
