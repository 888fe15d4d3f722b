"""A ROS 2 parameter client as `ros2 param` speaks it over rmw_cyclonedds, independent of our code.

The request and response types are the upstream rcl_interfaces definitions, parsed and
(de)serialized by rosbags; the transport is the Cyclone DDS Python binding. On the wire each
request is CDR_LE, then rmw_cyclonedds's header (the client's 64-bit id and an int64 sequence
number), then the request; the server echoes the header in its reply. Cyclone checks every
received sample against its topic's type, so each topic gets an IDL struct of the real shape
(built from rosbags' field definitions) whose bytes are rosbags' own.
"""

from __future__ import annotations

import itertools
import os
import struct
import time

import numpy as np
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.base import Nodetype

M = "rcl_interfaces/msg/"
# Upstream rcl_interfaces/srv/*.srv (request, response), message types fully qualified.
SRV = {
    "ListParameters": ("uint64 DEPTH_RECURSIVE=0\nstring[] prefixes\nuint64 depth", f"{M}ListParametersResult result"),
    "GetParameters": ("string[] names", f"{M}ParameterValue[] values"),
    "GetParameterTypes": ("string[] names", "uint8[] types"),
    "SetParameters": (f"{M}Parameter[] parameters", f"{M}SetParametersResult[] results"),
    "SetParametersAtomically": (f"{M}Parameter[] parameters", f"{M}SetParametersResult result"),
    "DescribeParameters": ("string[] names", f"{M}ParameterDescriptor[] descriptors"),
}
SERVICE = {
    "ListParameters": "list_parameters",
    "GetParameters": "get_parameters",
    "GetParameterTypes": "get_parameter_types",
    "SetParameters": "set_parameters",
    "SetParametersAtomically": "set_parameters_atomically",
    "DescribeParameters": "describe_parameters",
}
# rcl_interfaces/msg/ParameterType
BOOL, INTEGER, DOUBLE, STRING, DOUBLE_ARRAY = 1, 2, 3, 4, 8

TS = get_typestore(Stores.ROS2_JAZZY)
_added: dict = {}
for _s, (_rq, _rs) in SRV.items():
    # rosbags files `pkg/srv/X` under `pkg/srv/msg/X`; the key is only local.
    _added.update(get_types_from_msg(_rq, f"rcl_interfaces/srv/{_s}_Request"))
    _added.update(get_types_from_msg(_rs, f"rcl_interfaces/srv/{_s}_Response"))
TS.register(_added)
T = TS.types


def srv_type(srv: str, part: str) -> str:
    return f"rcl_interfaces/srv/msg/{srv}_{part}"


def _idl():
    from cyclonedds.idl import types as t

    base = {
        "bool": bool, "byte": t.uint8, "char": t.uint8, "int8": t.int8, "uint8": t.uint8,
        "int16": t.int16, "uint16": t.uint16, "int32": t.int32, "uint32": t.uint32,
        "int64": t.int64, "uint64": t.uint64, "float32": t.float32, "float64": t.float64,
        "string": str,
    }
    return t, base


_shapes: dict = {}


def _field_type(kind, spec):
    from cyclonedds.idl import make_idl_struct

    t, base = _idl()
    if kind == Nodetype.BASE:
        return base[spec[0]]
    if kind == Nodetype.NAME:
        if spec not in _shapes:
            fields = {n: _field_type(k, s) for n, (k, s) in TS.fielddefs[spec][1]}
            pkg, _, name = spec.rpartition("/")
            _shapes[spec] = make_idl_struct(name, pkg.replace("/", "::") + "::" + name + "_", fields)
        return _shapes[spec]
    sub, n = spec
    inner = _field_type(*sub)
    if kind == Nodetype.ARRAY:
        return t.array[inner, n]
    return t.sequence[inner, n] if n else t.sequence[inner]


def _raw(cls, data: bytes):
    obj = object.__new__(cls)
    obj.raw = bytes(data)
    return obj


def wire_type(dds_type: str, msgtype: str, rmw_header: bool):
    """An IDL struct named `dds_type` of `msgtype`'s shape whose bytes are rosbags' CDR."""
    from cyclonedds.idl import make_idl_struct

    t, _ = _idl()
    fields = {"rmw_client_id": t.uint64, "rmw_sequence": t.int64} if rmw_header else {}
    fields.update({n: _field_type(k, s) for n, (k, s) in TS.fielddefs[msgtype][1]})
    cls = make_idl_struct("Wire", dds_type, fields, dataclassify=False)
    cls.serialize = lambda self, buffer=None, endianness=None, use_version_2=None: self.raw
    cls.deserialize = classmethod(lambda c, data, has_header=True, use_version_2=None: _raw(c, data))
    return cls


def _qos(depth: int, transient_local: bool = False):
    from cyclonedds.core import Policy, Qos
    from cyclonedds.util import duration

    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile,
        Policy.History.KeepLast(depth),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )


class ServiceClient:
    """One service of one node, e.g. `ServiceClient(dp, "/radar/echo", "GetParameters")`."""

    _ids = itertools.count(1)

    def __init__(self, participant, node: str, srv: str):
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        self.srv = srv
        base = node.strip("/") + "/" + SERVICE[srv]
        self.request_type = wire_type(f"rcl_interfaces::srv::dds_::{srv}_Request_", srv_type(srv, "Request"), True)
        reply_type = wire_type(f"rcl_interfaces::srv::dds_::{srv}_Response_", srv_type(srv, "Response"), True)
        qos = _qos(10)  # rmw_qos_profile_services_default
        self.writer = DataWriter(participant, Topic(participant, f"rq/{base}Request", self.request_type, qos=qos), qos=qos)
        self.reader = DataReader(participant, Topic(participant, f"rr/{base}Reply", reply_type, qos=qos), qos=qos)
        # rmw_cyclonedds sends its request writer's instance handle; the server only echoes it.
        self.client_id = (os.getpid() << 32) | next(self._ids)
        self.sequence = 0

    def ready(self) -> bool:
        """Both directions matched (what `wait_for_service` waits for)."""
        return bool(self.writer.get_matched_subscriptions()) and bool(self.reader.get_matched_publications())

    def call(self, request, timeout: float = 5.0):
        self.sequence += 1
        body = bytes(TS.serialize_cdr(request, srv_type(self.srv, "Request")))
        header = struct.pack("<Qq", self.client_id, self.sequence)
        self.writer.write(_raw(self.request_type, body[:4] + header + body[4:]))
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for sample in self.reader.take(N=16):
                if struct.unpack_from("<Qq", sample.raw, 4) == (self.client_id, self.sequence):
                    return TS.deserialize_cdr(sample.raw[:4] + sample.raw[20:], srv_type(self.srv, "Response"))
            time.sleep(0.01)
        raise TimeoutError(f"{self.srv}: no reply within {timeout} s")


def request(srv: str, **fields):
    return T[srv_type(srv, "Request")](**fields)


def value(ptype: int, **kw):
    """An rcl_interfaces/msg/ParameterValue with every field given."""
    v = dict(
        type=ptype, bool_value=False, integer_value=0, double_value=0.0, string_value="",
        byte_array_value=np.array([], np.uint8), bool_array_value=np.array([], bool),
        integer_array_value=np.array([], np.int64), double_array_value=np.array([], np.float64),
        string_array_value=[],
    )
    v.update(kw)
    return T[M + "ParameterValue"](**v)


def parameter(name: str, v):
    return T[M + "Parameter"](name=name, value=v)


def events_reader(participant, transient_local: bool = False):
    """A reader of /parameter_events with rclcpp's QoS (reliable, volatile, keep last 1000), or
    transient local to get the events published before it matched."""
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    qos = _qos(1000, transient_local)
    event = wire_type("rcl_interfaces::msg::dds_::ParameterEvent_", M + "ParameterEvent", False)
    return DataReader(participant, Topic(participant, "rt/parameter_events", event, qos=qos), qos=qos)


def events(reader) -> list:
    return [TS.deserialize_cdr(s.raw, M + "ParameterEvent") for s in reader.take(N=64)]
