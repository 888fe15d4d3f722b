"""/diagnostics from a running node, read by an independent DDS and decoded by an independent
codec: the safety monitor (a Rust binary on loopback) is fed a state over its budget by a
Cyclone DDS writer; a Cyclone reader takes the raw `diagnostic_msgs/DiagnosticArray` samples,
which rosbags decodes with its own ROS 2 Jazzy definitions (not our .msg copies) and Cyclone
with the IDL types built from those copies; both must agree, and report the violation as
ERROR with its counts.
"""

from __future__ import annotations

import dataclasses

import pytest

import cargo_artifacts
import radar_idl as msg
from conftest import take_raw, wait_for

ERROR = 2


@pytest.fixture(scope="session")
def monitor_binary():
    try:
        return cargo_artifacts.executable("radar-safety-monitor")
    except RuntimeError as e:
        pytest.fail(str(e))


def plain(value):
    """A rosbags message as plain data: fields only (no `__msgtype__`, no constants), numpy
    scalars as Python ones."""
    if dataclasses.is_dataclass(value):
        fields = [
            f.name for f in dataclasses.fields(value)
            if not f.name.startswith("__") and not f.name.isupper()
        ]
        return {name: plain(getattr(value, name)) for name in fields}
    if isinstance(value, list):
        return [plain(v) for v in value]
    return value.item() if hasattr(value, "item") else value


def test_safety_monitor_diagnostics_decode_in_independent_readers(start_node, peer, monitor_binary):
    from rosbags.typesys import Stores, get_typestore

    jazzy = get_typestore(Stores.ROS2_JAZZY)
    node = start_node(
        "--ros-args", "-p", "threshold:=0.5", "-p", "diagnostic_updater.period:=0.2",
        binary=monitor_binary,
    )
    reader = peer.reader("rt/diagnostics", msg.DiagnosticArray)
    # /radar/state is transient local: a late-matching monitor still gets the state.
    writer = peer.writer("rt/radar/state", msg.PlantState, transient_local=True, depth=1000)
    writer.write(msg.PlantState(
        header=msg.Header(stamp=msg.Time(sec=7, nanosec=0), frame_id=""),
        episode=4, step=0, env="lane_keeping", names=["e_y[m]"], values=[0.1],
        reward=1.0, cost=1.0, collapsed=False, truncated=False,
    ))

    def violation():
        for raw in take_raw(reader):
            ours = msg.DiagnosticArray.deserialize(raw)
            theirs = jazzy.deserialize_cdr(raw, "diagnostic_msgs/msg/DiagnosticArray")
            assert plain(theirs)["status"] == [dataclasses.asdict(s) for s in ours.status]
            for status in theirs.status:
                if status.name == "radar/safety_monitor: safety" and status.level == ERROR:
                    return status, theirs
        return None

    status, array = wait_for("an ERROR safety status on /diagnostics", violation, interval=0.1)
    assert node.proc.poll() is None, node.output()
    values = {kv.key: kv.value for kv in status.values}
    assert values["violated"] == "true", values
    assert values["episode"] == "4" and values["threshold"] == "0.5", values
    assert values["worst_since_report"] == "VIOLATION", values
    assert status.hardware_id == "none"
    assert array.header.stamp.sec > 1_600_000_000  # the node's clock: wall time
    names = {s.name for s in array.status}
    assert names == {f"radar/safety_monitor: {t}" for t in ("safety", "liveness", "states")}
