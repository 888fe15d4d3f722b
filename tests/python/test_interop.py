"""Interop of our node runtime (RustDDS via ros2-client) with an independent DDS: Cyclone DDS.

The echo node (nodes/core/runtime/examples/echo_node.rs) answers each Observation on
/radar/sensor/attacked with a Command on /radar/cmd/raw (values = gain x first value,
gain -1 by default) and a Perturbation on /radar/attack/actuator.
"""

from __future__ import annotations

import dataclasses

import pytest

import radar_idl as msg
from conftest import take_raw, wait_for

OBS_TOPIC = "rt/radar/sensor/attacked"
CMD_TOPIC = "rt/radar/cmd/raw"
PERT_TOPIC = "rt/radar/attack/actuator"


def observation(step: int = 3, first: float = 0.75) -> object:
    return msg.Observation(
        header=msg.Header(stamp=msg.Time(sec=1234, nanosec=567_890_123), frame_id="base"),
        episode=7,
        step=step,
        env="lane_keeping",
        names=["lateral_offset[m]", "heading_error[rad]"],
        values=[first, -2.5e-3],
        attacked=True,
    )


def exchange(writer, reader, sample, what: str) -> list[bytes]:
    """Writes `sample` every 100 ms until `reader` has data (a just-matched volatile reader
    may miss the first one); returns the raw samples taken."""
    got: list[bytes] = []

    def check():
        got.extend(take_raw(reader))
        return got

    wait_for(what, check, interval=0.1, tick=lambda: writer.write(sample))
    return got


def test_observation_in_command_out(start_node, peer):
    node = start_node()
    writer = peer.writer(OBS_TOPIC, msg.Observation)
    reader = peer.reader(CMD_TOPIC, msg.Command)
    node.wait_for_line("ready on domain")
    raw = exchange(writer, reader, observation(), "a Command on /radar/cmd/raw")[0]
    expected = msg.Command(
        header=msg.Header(stamp=msg.Time(sec=1234, nanosec=567_890_123), frame_id="base"),
        episode=7,
        step=3,
        names=["echo[1]"],
        values=[-0.75],
        attacked=False,
        fallback=False,
    )
    # The exact bytes: CDR_LE header, plain XCDR1 as Cyclone encodes the same message; at most
    # the RTPS alignment padding (zeros) may follow.
    ours = expected.serialize()
    assert raw[:4] == b"\x00\x01\x00\x00"
    assert raw[: len(ours)] == ours, (raw.hex(), ours.hex())
    assert len(raw) - len(ours) <= 3 and not any(raw[len(ours):])
    cmd = msg.Command.deserialize(raw)
    assert cmd.header.stamp.sec == 1234
    assert cmd.header.stamp.nanosec == 567_890_123
    assert cmd.header.frame_id == "base"
    assert cmd.episode == 7
    assert cmd.step == 3
    assert cmd.names == ["echo[1]"]
    assert cmd.values == [-0.75]
    assert cmd.attacked is False
    assert cmd.fallback is False


def test_perturbation_is_published(start_node, peer):
    node = start_node()
    writer = peer.writer(OBS_TOPIC, msg.Observation)
    reader = peer.reader(PERT_TOPIC, msg.Perturbation)
    node.wait_for_line("ready on domain")
    raw = exchange(writer, reader, observation(step=11), "a Perturbation on /radar/attack/actuator")
    p = msg.Perturbation.deserialize(raw[0])
    assert dataclasses.asdict(p) == {
        "header": {"stamp": {"sec": 1234, "nanosec": 567_890_123}, "frame_id": "base"},
        "episode": 7,
        "step": 11,
        "target": "actuator",
        "kind": "none",
        "epsilon": 0.0,
        "norm": "box",
        "corr_len": 1,
        "names": ["echo[1]"],
        "values": [0.0],
    }


def test_clock_is_read_as_rosgraph_msgs_clock(start_node, peer):
    # With use_sim_time the echo node stamps its Perturbation with the latest /clock.
    node = start_node("--ros-args", "-p", "use_sim_time:=true")
    node.wait_for_line("ready on domain")
    clock = peer.writer("rt/clock", msg.Clock, depth=1)
    writer = peer.writer(OBS_TOPIC, msg.Observation)
    reader = peer.reader(PERT_TOPIC, msg.Perturbation)

    def tick():
        clock.write(msg.Clock(clock=msg.Time(sec=500, nanosec=250)))
        writer.write(observation())

    def check():
        for raw in take_raw(reader):
            stamp = msg.Perturbation.deserialize(raw).header.stamp
            if (stamp.sec, stamp.nanosec) == (500, 250):
                return True
        return False

    wait_for("a Perturbation stamped with the simulated time 500.00000025", check, interval=0.1, tick=tick)


def test_clock_is_published_as_rosgraph_msgs_clock(start_node, peer):
    node = start_node("--ros-args", "-p", "publish_clock:=true")
    node.wait_for_line("ready on domain")
    writer = peer.writer(OBS_TOPIC, msg.Observation)
    reader = peer.reader("rt/clock", msg.Clock, depth=1)
    raw = exchange(writer, reader, observation(), "a rosgraph_msgs/Clock on /clock")
    c = msg.Clock.deserialize(raw[-1])
    assert (c.clock.sec, c.clock.nanosec) == (1234, 567_890_123)


def discovered_nodes(reader) -> set[tuple[str, str]]:
    out = set()
    for raw in take_raw(reader):
        info = msg.ParticipantEntitiesInfo.deserialize(raw)
        for n in info.node_entities_info_seq:
            out.add((n.node_namespace, n.node_name))
    return out


def test_ros_discovery_info_names_the_node(start_node, peer):
    node = start_node()
    node.wait_for_line("ready on domain")
    # A late joiner: ros_discovery_info is transient local, keep last 1.
    reader = peer.reader("ros_discovery_info", msg.ParticipantEntitiesInfo, transient_local=True, depth=1)
    seen: set = set()

    def check():
        seen.update(discovered_nodes(reader))
        return ("/radar", "echo") in seen

    wait_for("ros_discovery_info naming /radar/echo", check)


def test_ros_args_rename_remap_and_set_parameters(start_node, peer, tmp_path):
    params = tmp_path / "echo.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n    gain: 100.0\n"
        # Node-specific wins over the wildcard, whatever the order.
        "/t/echo2:\n  ros__parameters:\n    gain: 2.5\n"
    )
    node = start_node(
        "--ros-args",
        "-r", "__ns:=/t",
        "-r", "__node:=echo2",
        # The graph topics move with the namespace (/radar/sensor/attacked is read as
        # /t/sensor/attacked); a relative rule names the moved command topic.
        "-r", "cmd/raw:=/t/cmd",
        "--params-file", str(params),
    )
    node.wait_for_line("ready on domain")
    writer = peer.writer("rt/t/sensor/attacked", msg.Observation)
    reader = peer.reader("rt/t/cmd", msg.Command)
    raw = exchange(writer, reader, observation(first=2.0), "a Command on the remapped /t/cmd")
    assert msg.Command.deserialize(raw[0]).values == [5.0]
    info = peer.reader("ros_discovery_info", msg.ParticipantEntitiesInfo, transient_local=True, depth=1)
    seen: set = set()
    wait_for(
        "ros_discovery_info naming /t/echo2",
        lambda: (seen.update(discovered_nodes(info)) or ("/t", "echo2") in seen),
    )


def malformed_types():
    """Types named like Observation on DDS whose samples are not valid Observations."""
    from cyclonedds.idl import types as t

    truncated = msg.make_struct("Short", "radar_msgs::msg::dds_::Observation_", [("x", t.uint8)])
    # Same layout as Observation up to `attacked`, which holds 7 instead of 0 or 1.
    fields = [(f.name, f.type) for f in dataclasses.fields(msg.Observation)]
    fields[-1] = ("attacked", t.uint8)
    bad_bool = msg.make_struct("BadBool", "radar_msgs::msg::dds_::Observation_", fields)
    return truncated, bad_bool


def test_malformed_samples_are_logged_counted_and_skipped(start_node, peer):
    node = start_node()
    node.wait_for_line("ready on domain")
    truncated, bad_bool = malformed_types()
    # Each bogus type on its own participant (a participant holds one type per topic name).
    w1 = peer.writer(OBS_TOPIC, truncated, participant=peer.second_participant())
    w2 = peer.writer(OBS_TOPIC, bad_bool, participant=peer.second_participant())
    good = observation()
    bad = bad_bool(**{**dataclasses.asdict(good), "header": good.header, "attacked": 7})
    wait_for(
        "a logged malformed sample",
        lambda: "skipped malformed sample" in node.output(),
        interval=0.1,
        tick=lambda: (w1.write(truncated(x=1)), w2.write(bad)),
    )
    line = node.wait_for_line("skipped malformed sample #1")
    assert "/radar/sensor/attacked" in line, line
    assert "radar_msgs/msg/Observation" in line, line
    # Still alive and answering.
    writer = peer.writer(OBS_TOPIC, msg.Observation)
    reader = peer.reader(CMD_TOPIC, msg.Command)
    raw = exchange(writer, reader, good, "a Command after the malformed samples")
    assert msg.Command.deserialize(raw[0]).values == [-0.75]
    assert node.proc.poll() is None
    assert node.stop() == 0, node.output()
    summary = [l for l in node.lines if "stopping: answered" in l]
    assert summary, node.output()
    skipped = int(summary[-1].split("skipped ")[1].split()[0])
    assert skipped >= 2, summary[-1]
    # Both kinds were seen: the truncated sample and the bad bool.
    out = node.output()
    assert "end of input" in out and "Boolean" in out, out


def test_rosout_carries_the_node_log(start_node, peer):
    # /rosout is transient local (keep last 1): read as a late joiner, with debug records of
    # each answered observation to look for.
    node = start_node("--ros-args", "--log-level", "debug")
    node.wait_for_line("ready on domain")
    writer = peer.writer(OBS_TOPIC, msg.Observation)
    reader = peer.reader("rt/rosout", msg.Log, transient_local=True, depth=10)
    logs = []

    def check():
        logs.extend(msg.Log.deserialize(raw) for raw in take_raw(reader))
        return [l for l in logs if "answered episode 7 step 3" in l.msg]

    found = wait_for(
        "a /rosout record of the echo node", check, interval=0.1, tick=lambda: writer.write(observation())
    )[0]
    assert found.name == "radar.echo"
    assert found.level == 10  # DEBUG
    assert found.file.endswith("echo_node.rs")
    assert found.line > 0
    assert found.stamp.sec > 1_600_000_000


def test_incompatible_qos_is_reported_with_the_topic(start_node, peer):
    # A transient-local reader cannot match our volatile /radar/cmd/raw writer.
    node = start_node()
    node.wait_for_line("ready on domain")
    peer.reader(CMD_TOPIC, msg.Command, transient_local=True)
    line = node.wait_for_line("requests QoS our writer does not offer")
    assert "/radar/cmd/raw" in line, line


def test_sigterm_is_a_clean_exit(start_node):
    node = start_node()
    node.wait_for_line("ready on domain")
    assert node.stop() == 0, node.output()
    assert "shutdown requested by signal" in node.output()


@pytest.mark.parametrize(
    "args, env, needle",
    [
        (["--ros-args", "-p", "gain:=abc"], {}, "gain"),
        (["--ros-args", "-p", "gain:=1e9"], {}, "gain"),
        (["--ros-args", "--params-file", "/nonexistent/p.yaml"], {}, "/nonexistent/p.yaml"),
        (["--ros-args", "-r", "__ns:=relative"], {}, "__ns"),
        (["--ros-args", "--frobnicate"], {}, "--frobnicate"),
        ([], {"ROS_DOMAIN_ID": "233"}, "ROS_DOMAIN_ID"),
        ([], {"ROS_AUTOMATIC_DISCOVERY_RANGE": "NEARBY"}, "ROS_AUTOMATIC_DISCOVERY_RANGE"),
    ],
)
def test_usage_errors_exit_2_and_name_the_culprit(start_node, args, env, needle):
    node = start_node(*args, extra_env=env)
    try:
        rc = node.proc.wait(timeout=20)
    finally:
        node.stop()
    assert rc == 2, node.output()
    assert needle in node.output()


def _best_effort_writer(peer, topic, data_type):
    from cyclonedds.core import Policy, Qos
    from cyclonedds.pub import DataWriter
    from cyclonedds.topic import Topic

    qos = Qos(
        Policy.Reliability.BestEffort,
        Policy.Durability.Volatile,
        Policy.History.KeepLast(5),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )
    tp = Topic(peer.participant, topic, data_type)
    w = DataWriter(peer.participant, tp, qos)
    peer._keep.append((tp, w))
    return w


@pytest.mark.parametrize("override", [True, False])
def test_qos_overrides_let_a_reliable_reader_take_a_best_effort_sensor(start_node, peer, override):
    """rclcpp's `qos_overrides./topic.subscription.reliability` is honoured: a REP 2003
    (best-effort) sensor writer is only matched once the node's reader is best effort too."""
    args = ["--ros-args", "-p", "qos_overrides./radar/sensor/attacked.subscription.reliability:=best_effort"]
    node = start_node(*(args if override else []))
    node.wait_for_line("ready on domain")
    writer = _best_effort_writer(peer, OBS_TOPIC, msg.Observation)
    reader = peer.reader(CMD_TOPIC, msg.Command)
    if override:
        raw = exchange(writer, reader, observation(first=0.5), "a Command for a best-effort Observation")
        assert msg.Command.deserialize(raw[0]).values == [-0.5]
        assert "overridden" in node.output()
    else:
        import time

        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            writer.write(observation(first=0.5))
            time.sleep(0.1)
        assert take_raw(reader) == [], "a reliable reader must not match a best-effort writer"


def test_a_misspelled_qos_override_is_a_usage_error(start_node):
    node = start_node("--ros-args", "-p", "qos_overrides./radar/cmd/raw.publisher.reliability:=sometimes")
    assert node.proc.wait(timeout=20) == 2
    node.stop()  # joins the readers of its output
    out = node.output()
    assert "qos_overrides./radar/cmd/raw.publisher.reliability" in out and "sometimes" in out, out
