"""`ros2 param` against our nodes: the six rcl_interfaces parameter services and
/parameter_events, spoken by an independent client (upstream rcl_interfaces types through
rosbags, Cyclone DDS transport, rmw_cyclonedds's request header; see param_client.py).

The echo node (nodes/core/runtime/examples/echo_node.rs) declares its parameter struct
(`gain`, `max_messages`, `publish_clock`) and `use_sim_time`; `gain` may be set at run time
(finite, |gain| <= 1e6) and changes the Commands it answers with, everything else is read-only.
"""

from __future__ import annotations

import param_client as pc
import radar_idl as msg
from conftest import take_raw, wait_for
from test_interop import CMD_TOPIC, OBS_TOPIC, exchange, observation

NODE = "/radar/echo"


def clients(peer, *services):
    got = {s: pc.ServiceClient(peer.participant, NODE, s) for s in services}
    wait_for("the parameter services to match", lambda: all(c.ready() for c in got.values()))
    return got


def test_list_get_and_describe_show_the_whole_configuration(start_node, peer):
    node = start_node("--ros-args", "-p", "max_messages:=1000")
    node.wait_for_line("ready on domain")
    c = clients(peer, "ListParameters", "GetParameters", "GetParameterTypes", "DescribeParameters")
    names = c["ListParameters"].call(pc.request("ListParameters", prefixes=[], depth=0)).result.names
    assert sorted(names) == ["gain", "max_messages", "publish_clock", "use_sim_time"]
    got = c["GetParameters"].call(pc.request("GetParameters", names=["gain", "max_messages", "use_sim_time"]))
    assert [v.type for v in got.values] == [pc.DOUBLE, pc.INTEGER, pc.BOOL]
    assert got.values[0].double_value == -1.0  # the default
    assert got.values[1].integer_value == 1000  # from -p
    assert got.values[2].bool_value is False
    types = c["GetParameterTypes"].call(pc.request("GetParameterTypes", names=["publish_clock"]))
    assert list(types.types) == [pc.BOOL]
    # rclcpp answers nothing when a name is not declared.
    assert len(c["GetParameters"].call(pc.request("GetParameters", names=["gain", "nope"])).values) == 0
    described = c["DescribeParameters"].call(pc.request("DescribeParameters", names=["gain", "max_messages"]))
    gain, max_messages = described.descriptors
    assert (gain.name, gain.type, gain.read_only) == ("gain", pc.DOUBLE, False)
    assert (max_messages.name, max_messages.read_only) == ("max_messages", True)
    # The declarations were announced on /parameter_events (kept for late transient-local
    # readers).
    events = pc.events_reader(peer.participant, transient_local=True)
    seen = []
    wait_for(
        "new_parameters on /parameter_events",
        lambda: seen.extend(pc.events(events)) or {p.name for e in seen for p in e.new_parameters} >= {"gain", "max_messages"},
    )
    assert all(e.node == NODE for e in seen)


def test_set_changes_the_running_node_and_refusals_say_why(start_node, peer):
    node = start_node()
    node.wait_for_line("ready on domain")
    events = pc.events_reader(peer.participant)
    c = clients(peer, "SetParameters", "SetParametersAtomically", "GetParameters")
    ok = c["SetParameters"].call(pc.request("SetParameters", parameters=[pc.parameter("gain", pc.value(pc.DOUBLE, double_value=2.0))]))
    assert [(r.successful, r.reason) for r in ok.results] == [(True, "")]
    writer = peer.writer(OBS_TOPIC, msg.Observation)
    reader = peer.reader(CMD_TOPIC, msg.Command)
    raw = exchange(writer, reader, observation(first=0.75), "a Command after the set")
    assert msg.Command.deserialize(raw[-1]).values == [1.5]
    changed = []
    wait_for(
        "the change on /parameter_events",
        lambda: changed.extend(pc.events(events)) or any(p.name == "gain" and p.value.double_value == 2.0 for e in changed for p in e.changed_parameters),
    )

    refused = c["SetParameters"].call(pc.request("SetParameters", parameters=[
        pc.parameter("gain", pc.value(pc.STRING, string_value="fast")),
        pc.parameter("gain", pc.value(pc.DOUBLE, double_value=1e9)),
        pc.parameter("max_messages", pc.value(pc.INTEGER, integer_value=5)),
        pc.parameter("nope", pc.value(pc.INTEGER, integer_value=5)),
    ]))
    reasons = [r.reason for r in refused.results]
    assert not any(r.successful for r in refused.results)
    assert reasons[0] == "Wrong parameter type, parameter {gain} is of type {double}, setting it to {string} is not allowed."
    assert "1000000000" in reasons[1] and "|gain| <= 1e6" in reasons[1]
    assert reasons[2] == "parameter 'max_messages' cannot be set because it is read-only"
    assert reasons[3] == "parameter 'nope' cannot be set because it was not declared"
    # All or nothing: one bad entry leaves gain as it was.
    atomic = c["SetParametersAtomically"].call(pc.request("SetParametersAtomically", parameters=[
        pc.parameter("gain", pc.value(pc.DOUBLE, double_value=3.0)),
        pc.parameter("publish_clock", pc.value(pc.BOOL, bool_value=True)),
    ]))
    assert not atomic.result.successful and "read-only" in atomic.result.reason
    got = c["GetParameters"].call(pc.request("GetParameters", names=["gain"]))
    assert got.values[0].double_value == 2.0


def test_the_policy_node_takes_a_new_fallback_and_watchdog_at_run_time(domain, peer, tmp_path):
    """`ros2 param set /radar/policy fallback "[0.25]"`: checked against the action range like
    at start-up, then sent for an input the policy refuses; everything else is read-only."""
    import math

    import cargo_artifacts
    from conftest import NodeProcess
    from test_graph_echo import write_policy

    policy = write_policy(tmp_path / "policy")  # lane keeping, action range [-0.5, 0.5]
    node = NodeProcess(cargo_artifacts.executable("radar-policy"), domain,
                       ["--ros-args", "-p", f"policy:={policy}", "-p", "realtime:=true", "-p", "watchdog_timeout_s:=30.0"])
    try:
        reader = peer.reader(CMD_TOPIC, msg.Command)
        writer = peer.writer(OBS_TOPIC, msg.Observation)
        c = {s: pc.ServiceClient(peer.participant, "/radar/policy", s) for s in ("SetParameters", "DescribeParameters")}
        wait_for("the policy node's parameter services", lambda: all(x.ready() for x in c.values()))
        described = c["DescribeParameters"].call(pc.request("DescribeParameters", names=["fallback", "watchdog_timeout_s", "policy"]))
        assert [d.read_only for d in described.descriptors] == [False, False, True]

        def set_(name, v):
            return c["SetParameters"].call(pc.request("SetParameters", parameters=[pc.parameter(name, v)])).results[0]

        outside = set_("fallback", pc.value(pc.DOUBLE_ARRAY, double_array_value=pc.np.array([0.7])))
        assert not outside.successful and "fallback[0] = 0.7" in outside.reason and "[-0.5, 0.5]" in outside.reason
        short = set_("watchdog_timeout_s", pc.value(pc.DOUBLE, double_value=0.0))
        assert not short.successful and "watchdog_timeout_s" in short.reason
        ok = set_("fallback", pc.value(pc.DOUBLE_ARRAY, double_array_value=pc.np.array([0.25])))
        assert ok.successful, ok.reason
        # A NaN observation: the policy cannot act, the node sends the new fallback.
        bad = observation(first=math.nan)
        got = []

        def fallback_seen():
            for raw in take_raw(reader):
                m = msg.Command.deserialize(raw)
                got.append(m)
            return any(m.fallback and m.values == [0.25] for m in got)

        wait_for("the new fallback for a NaN observation", fallback_seen, interval=0.1, tick=lambda: writer.write(bad))
    finally:
        node.stop()
