"""Regenerate `fleetcast_log.fds` from `fleetcast_log.proto`. Dev-time only: needs grpcio-tools.

    python -m core.logs.schemas.build_descriptors

The runtime never runs protoc and never imports generated `_pb2` modules: it builds message classes
from the checked-in FileDescriptorSet, so the log code works with any protobuf runtime the project
pins. tests/core/logs/test_schemas.py regenerates the set and fails when it drifts from the .proto.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from core.logs.schemas import DESCRIPTOR_SET_PATH, PROTO_PATH


def build_descriptor_set(proto: Path = PROTO_PATH) -> bytes:
    """Compile `proto` with grpcio-tools' bundled protoc; returns the serialized FileDescriptorSet."""
    from grpc_tools import protoc  # dev dependency, imported here so the runtime never needs it

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.fds"
        # No --include_source_info: comments would make the embedded schema larger in every log.
        rc = protoc.main(
            ["protoc", f"--proto_path={proto.parent}", f"--descriptor_set_out={out}", proto.name]
        )
        if rc != 0:
            raise RuntimeError(f"protoc exited with {rc} compiling {proto} (its message is above)")
        return out.read_bytes()


def main() -> int:
    data = build_descriptor_set()
    DESCRIPTOR_SET_PATH.write_bytes(data)
    print(f"wrote {DESCRIPTOR_SET_PATH} ({len(data)} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
