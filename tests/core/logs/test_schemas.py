"""The checked-in schema files agree with each other, so the .proto, the compiled descriptor set and
the JSON Schemas cannot drift apart; and schema revision 2 only adds to revision 1."""

from pathlib import Path

import fastjsonschema
import pytest
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.descriptor_pb2 import FileDescriptorSet

from core.logs.contract import ObstacleType
from core.logs.schemas import (
    JSON_SCHEMA_PATHS,
    OBSTACLE_COLUMNS,
    POINT_COLUMNS,
    PROTO_NAMES,
    REVISION_2_FIELDS,
    MessageKind,
    descriptor_set_bytes,
    json_schema,
    message_class,
    revision_1_descriptor_set_bytes,
)

# fleetcast_log.fds as it was checked in before revision 2: what older logs embed.
REVISION_1_FDS = Path(__file__).parent / "data" / "fleetcast_log_revision_1.fds"


def test_checked_in_descriptor_set_is_what_protoc_makes_of_the_proto():
    pytest.importorskip("grpc_tools", reason="grpcio-tools (a dev dependency) compiles the .proto")
    from core.logs.schemas.build_descriptors import build_descriptor_set

    fresh = FileDescriptorSet.FromString(build_descriptor_set())
    checked_in = FileDescriptorSet.FromString(descriptor_set_bytes())
    # Compared as messages, not bytes: field order in the serialization is not part of the contract.
    assert fresh == checked_in, (
        "core/logs/schemas/fleetcast_log.fds is stale: run python -m core.logs.schemas.build_descriptors"
    )


def _resolve(schema: dict, node: dict) -> dict:
    ref = node.get("$ref")
    if ref is None:
        return node
    assert ref.startswith("#/definitions/"), ref
    return schema["definitions"][ref.removeprefix("#/definitions/")]


def _json_type(prop: dict) -> str:
    if "enum" in prop:
        return "enum"
    kinds = prop["type"] if isinstance(prop["type"], list) else [prop["type"]]
    return next(k for k in kinds if k != "null")


_PB_TO_JSON = {
    FieldDescriptor.TYPE_DOUBLE: "number",
    FieldDescriptor.TYPE_INT64: "integer",
    FieldDescriptor.TYPE_STRING: "string",
    FieldDescriptor.TYPE_ENUM: "enum",
}


def _compare(schema: dict, node: dict, descriptor, where: str, skip: tuple[str, ...] = ()) -> None:
    node = _resolve(schema, node)
    props = node["properties"]
    fields = {f.name: f for f in descriptor.fields if f.name not in skip}
    assert set(props) == set(fields), f"{where}: JSON {sorted(props)} vs proto {sorted(fields)}"
    for name, field in fields.items():
        prop = _resolve(schema, props[name])
        if field.is_repeated:
            assert _json_type(prop) == "array", f"{where}.{name} is repeated in the proto"
            prop = _resolve(schema, prop["items"])
        if field.type == FieldDescriptor.TYPE_MESSAGE:
            _compare(schema, prop, field.message_type, f"{where}.{name}")
        else:
            assert _json_type(prop) == _PB_TO_JSON[field.type], f"{where}.{name}"


@pytest.mark.parametrize("kind", list(MessageKind))
def test_json_schema_has_the_protobuf_message_fields_and_types(kind):
    # JSON keeps one object per obstacle and per point: the protobuf messages less revision 2's columns.
    schema = json_schema(kind)
    assert schema["title"] == PROTO_NAMES[kind]
    _compare(schema, schema, message_class(kind).DESCRIPTOR, PROTO_NAMES[kind], REVISION_2_FIELDS.get(kind, ()))


def test_revision_1_is_revision_2_without_the_added_fields():
    derived = FileDescriptorSet.FromString(revision_1_descriptor_set_bytes())
    assert derived == FileDescriptorSet.FromString(REVISION_1_FDS.read_bytes())
    current = FileDescriptorSet.FromString(descriptor_set_bytes())
    added = {PROTO_NAMES[k].removeprefix("fleetcast.log."): names for k, names in REVISION_2_FIELDS.items()}
    for old, new in zip(derived.file[0].message_type, current.file[0].message_type, strict=True):
        kept = [f for f in new.field if f.name not in added.get(new.name, ())]
        assert list(old.field) == kept, new.name  # nothing renumbered, retyped or removed
        if new.name in added:
            assert [f.name for f in new.field if f.name in added[new.name]] == list(added[new.name])


@pytest.mark.parametrize(
    ("kind", "rows", "columns"),
    [(MessageKind.FRAME, "obstacles", OBSTACLE_COLUMNS), (MessageKind.PLAN, "points", POINT_COLUMNS)],
)
def test_each_column_is_a_repeated_copy_of_its_row_field(kind, rows, columns):
    message = message_class(kind).DESCRIPTOR
    row = message.fields_by_name[rows].message_type
    for name in columns:
        column, field = message.fields_by_name[name], row.fields_by_name[name]
        assert column.is_repeated and not field.is_repeated, name
        assert (column.type, column.enum_type and column.enum_type.full_name) == (
            field.type, field.enum_type and field.enum_type.full_name), name


def test_obstacle_type_enums_match_the_domain_type():
    frame = json_schema(MessageKind.FRAME)
    assert frame["definitions"]["Obstacle"]["properties"]["type"]["enum"] == [t.value for t in ObstacleType]
    obstacle = message_class(MessageKind.FRAME).DESCRIPTOR.fields_by_name["obstacles"].message_type
    enum = obstacle.fields_by_name["type"].enum_type
    assert [v.name for v in enum.values] == ["OBSTACLE_TYPE_UNSPECIFIED"] + [
        f"OBSTACLE_TYPE_{t.name}" for t in ObstacleType
    ]


@pytest.mark.parametrize("kind", list(MessageKind))
def test_json_schemas_compile_as_draft_07(kind):
    assert JSON_SCHEMA_PATHS[kind].is_file()
    assert json_schema(kind)["$schema"] == "http://json-schema.org/draft-07/schema#"
    fastjsonschema.compile(json_schema(kind))
