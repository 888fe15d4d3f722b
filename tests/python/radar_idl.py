"""Cyclone DDS (Python) types for RADAR's messages, built from the `.msg` files.

The `.msg` files in `msgs/radar_msgs/msg/` and `msgs/std_interfaces/` are parsed here and
turned into `cyclonedds.idl.IdlStruct` classes named as ROS 2 names them on DDS
(`radar_msgs::msg::dds_::Observation_`), final extensibility, so that they encode as plain
XCDR1 like our Rust types. `rmw_dds_common`'s discovery types are declared by hand (Jazzy
layout: 16-byte gids).
"""

from __future__ import annotations

import dataclasses
import re
import types as pytypes
from pathlib import Path

from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as t

ROOT = Path(__file__).resolve().parents[2]
MSG_DIRS = {
    "radar_msgs": ROOT / "msgs" / "radar_msgs" / "msg",
    "std_msgs": ROOT / "msgs" / "std_interfaces" / "std_msgs" / "msg",
    "builtin_interfaces": ROOT / "msgs" / "std_interfaces" / "builtin_interfaces" / "msg",
    "rosgraph_msgs": ROOT / "msgs" / "std_interfaces" / "rosgraph_msgs" / "msg",
    "diagnostic_msgs": ROOT / "msgs" / "std_interfaces" / "diagnostic_msgs" / "msg",
    "ackermann_msgs": ROOT / "msgs" / "std_interfaces" / "ackermann_msgs" / "msg",
}

PRIMITIVES = {
    "bool": bool,
    "byte": t.uint8,
    "char": t.uint8,
    "int8": t.int8,
    "uint8": t.uint8,
    "int16": t.int16,
    "uint16": t.uint16,
    "int32": t.int32,
    "uint32": t.uint32,
    "int64": t.int64,
    "uint64": t.uint64,
    "float32": t.float32,
    "float64": t.float64,
    "string": str,
}

_cache: dict[str, type] = {}


def parse_msg(text: str) -> list[tuple[str, str]]:
    """The fields `(type, name)` of a `.msg` text, in order (constants and comments skipped)."""
    fields = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"(\S+)\s+([A-Za-z_][A-Za-z0-9_]*)(\s*=.*)?(\s+\S.*)?", line)
        if m is None:
            raise ValueError(f"cannot parse .msg line {line!r}")
        if m.group(3):  # a constant
            continue
        fields.append((m.group(1), m.group(2)))
    return fields


def _field_type(ros_type: str, package: str):
    if ros_type.endswith("[]"):
        return t.sequence[_field_type(ros_type[:-2], package)]
    if m := re.fullmatch(r"(.+)\[(\d+)\]", ros_type):
        return t.array[_field_type(m.group(1), package), int(m.group(2))]
    if ros_type in PRIMITIVES:
        return PRIMITIVES[ros_type]
    if ros_type == "Header":
        ros_type = "std_msgs/Header"
    if "/" not in ros_type:
        ros_type = f"{package}/{ros_type}"
    return msg_type(ros_type)


def make_struct(name: str, typename: str, fields: list[tuple[str, object]]) -> type:
    """An IdlStruct dataclass `name` with DDS type name `typename` and `fields`."""

    def body(ns):
        ns["__annotations__"] = {n: ty for n, ty in fields}
        ns["__module__"] = __name__

    cls = pytypes.new_class(name, (IdlStruct,), {"typename": typename}, body)
    return dataclasses.dataclass(cls)


def msg_type(name: str) -> type:
    """The IdlStruct for `pkg/Type` or `pkg/msg/Type`, e.g. `radar_msgs/msg/Observation`."""
    package, _, rest = name.partition("/")
    type_name = rest.split("/")[-1]
    key = f"{package}/{type_name}"
    if key not in _cache:
        path = MSG_DIRS[package] / f"{type_name}.msg"
        fields = [(n, _field_type(ty, package)) for ty, n in parse_msg(path.read_text())]
        _cache[key] = make_struct(type_name, f"{package}::msg::dds_::{type_name}_", fields)
    return _cache[key]


Time = msg_type("builtin_interfaces/msg/Time")
Header = msg_type("std_msgs/msg/Header")
Observation = msg_type("radar_msgs/msg/Observation")
Command = msg_type("radar_msgs/msg/Command")
Perturbation = msg_type("radar_msgs/msg/Perturbation")
Clock = msg_type("rosgraph_msgs/msg/Clock")
PlantState = msg_type("radar_msgs/msg/PlantState")
DiagnosticArray = msg_type("diagnostic_msgs/msg/DiagnosticArray")
AckermannDriveStamped = msg_type("ackermann_msgs/msg/AckermannDriveStamped")

# rmw_dds_common (Jazzy): Gid is uint8[16].
Gid = make_struct("Gid", "rmw_dds_common::msg::dds_::Gid_", [("data", t.array[t.uint8, 16])])
NodeEntitiesInfo = make_struct(
    "NodeEntitiesInfo",
    "rmw_dds_common::msg::dds_::NodeEntitiesInfo_",
    [
        ("node_namespace", str),
        ("node_name", str),
        ("reader_gid_seq", t.sequence[Gid]),
        ("writer_gid_seq", t.sequence[Gid]),
    ],
)
ParticipantEntitiesInfo = make_struct(
    "ParticipantEntitiesInfo",
    "rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_",
    [("gid", Gid), ("node_entities_info_seq", t.sequence[NodeEntitiesInfo])],
)

# rcl_interfaces/msg/Log, as /rosout carries it.
Log = make_struct(
    "Log",
    "rcl_interfaces::msg::dds_::Log_",
    [
        ("stamp", Time),
        ("level", t.uint8),
        ("name", str),
        ("msg", str),
        ("file", str),
        ("function", str),
        ("line", t.uint32),
    ],
)
