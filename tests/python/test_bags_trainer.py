"""A bag recorded by `radar train --record` opens in independent readers.

Trains a tiny PPO-Lagrangian run for three updates with `--record --record-every 1`, then
decodes every message with rosbags' AnyReader (types from the MCAP schemas) and with
mcap_ros2, and checks one radar_msgs/msg/TrainingStats per update with the trainer's own
numbers (training.csv), and the recorded episodes (one per update, then the final
evaluation) on the live graph's topics, the safety monitor's /radar/safety/status included:
per-topic counts agree with the steps, every (episode, step) once, sim-time stamps, /clock
monotonic, the monitor's running cost sums the states' costs, and the evaluation episode's
return is summary.json's.

Self-contained apart from `cargo_artifacts`, which builds the `radar` binary with the workspace.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
from pathlib import Path

import pytest

import cargo_artifacts

ROOT = Path(__file__).resolve().parents[2]
HORIZON = 200  # lane keeping's episode length
UPDATES = 3
STEP_TOPICS = [
    "/radar/sensor/raw", "/radar/sensor/attacked", "/radar/attack/sensor", "/radar/cmd/raw",
    "/radar/cmd/attacked", "/radar/attack/actuator", "/radar/state", "/radar/safety/status",
    "/clock",
]
# Stamped after the step (the sim's state and the monitor's verdict on it).
AFTER_STEP = {"/radar/state", "/radar/safety/status"}


def _run(cmd: list[str]) -> str:
    # libtorch for a binary built outside the checkout's target/ (its rpath is relative).
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = f"{ROOT / '.libtorch' / 'lib'}:{env.get('LD_LIBRARY_PATH', '')}"
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1800, check=False, env=env)
    if done.returncode != 0:
        pytest.fail(f"`{' '.join(cmd)}` failed with status {done.returncode}:\n{done.stderr[-6000:]}")
    return done.stdout


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("train")
    out, bag = base / "run", base / "bag"
    _run([
        str(cargo_artifacts.executable("radar")), "train", "--env", "lane_keeping",
        "--method", "ppo_lag", "--steps", "6144", "--seed", "3", "-p", "hidden=[32, 32]",
        "-p", "epochs=1", "-p", "eval_episodes=1", "--quiet", "--out", str(out),
        "--record", str(bag), "--record-every", "1",
    ])
    return out, bag


def _expected(out: Path) -> list[dict[str, str]]:
    with open(out / "training.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_rosbags_anyreader_decodes_the_training_bag(trained: tuple[Path, Path]) -> None:
    from rosbags.highlevel import AnyReader

    out, bag = trained
    rows = _expected(out)
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/radar/training/stats"]
        assert conns and conns[0].msgtype == "radar_msgs/msg/TrainingStats"
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
    assert len(msgs) == len(rows) == 3
    for m, row in zip(msgs, rows):
        assert m.iteration == int(row["iteration"])
        assert m.steps == int(row["steps"])
        assert m.method == "ppo_lag"
        assert math.isclose(m.beta, float(row["beta"]), rel_tol=1e-12, abs_tol=1e-15)
        assert math.isclose(m.policy_loss, float(row["policy_loss"]), rel_tol=1e-12, abs_tol=1e-15)


def test_mcap_ros2_decodes_the_training_bag(trained: tuple[Path, Path]) -> None:
    from mcap_ros2.reader import read_ros2_messages

    _, bag = trained
    files = sorted(bag.glob("*.mcap"))
    assert files, f"no .mcap file in {bag}"
    seen = [m.ros_msg for f in files for m in read_ros2_messages(str(f), topics=["/radar/training/stats"])]
    assert [m.iteration for m in seen] == [1, 2, 3]
    assert [m.steps for m in seen] == [2048, 4096, 6144]


def test_training_bag_holds_the_episodes_on_the_graph_topics(trained: tuple[Path, Path]) -> None:
    from rosbags.highlevel import AnyReader

    out, bag = trained
    episodes = UPDATES + 1  # one per update (--record-every 1), then the final evaluation
    by_topic: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([bag]) as reader:
        for c, timestamp, raw in reader.messages():
            by_topic.setdefault(c.topic, []).append((timestamp, reader.deserialize(raw, c.msgtype)))
    counts = {t: len(v) for t, v in by_topic.items()}
    for topic in STEP_TOPICS:
        assert counts.get(topic) == episodes * HORIZON, (topic, counts)
    assert counts["/radar/episode"] == episodes, counts
    assert counts["/radar/training/stats"] == UPDATES, counts

    dt_ns = 50_000_000  # lane keeping's dt = 0.05 s
    for topic in STEP_TOPICS[:-1]:
        keys = [(m.episode, m.step) for _, m in by_topic[topic]]
        assert sorted(keys) == [(e, k) for e in range(episodes) for k in range(HORIZON)], topic
        for t, m in by_topic[topic]:
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            assert stamp == t, (topic, m.episode, m.step)
            # Sim time: the observation of step k of episode e before the step, the state after.
            n = m.episode * HORIZON + m.step + (1 if topic in AFTER_STEP else 0)
            assert abs(t - n * dt_ns) <= 1, (topic, m.episode, m.step, t)
    clocks = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, m in by_topic["/clock"]]
    assert clocks == sorted(clocks) and clocks[0] > 0 and len(set(clocks)) == len(clocks)

    states = {(m.episode, m.step): m for _, m in by_topic["/radar/state"]}
    summaries = sorted((m for _, m in by_topic["/radar/episode"]), key=lambda m: m.episode)
    for s in summaries:
        assert s.steps == HORIZON and s.attack == "none"
        ret = sum(states[(s.episode, k)].reward for k in range(HORIZON))
        assert math.isclose(s.return_value, ret, rel_tol=1e-12, abs_tol=1e-12)
        assert states[(s.episode, HORIZON - 1)].truncated
    summary = json.loads((out / "summary.json").read_text())
    assert summaries[-1].return_value == summary["nominal_return_mean"]
    assert summaries[-1].cost == summary["nominal_cost_mean"]
    cmds = {(m.episode, m.step): m for _, m in by_topic["/radar/cmd/raw"]}
    attacked = {(m.episode, m.step): m for _, m in by_topic["/radar/cmd/attacked"]}
    assert all(list(cmds[k].values) == list(attacked[k].values) for k in cmds), "nominal: no actuator attack"
    # The safety monitor's verdict on every state: its running cost is the states' sum.
    status = {(m.episode, m.step): m for _, m in by_topic["/radar/safety/status"]}
    for s in summaries:
        running = 0.0
        for k in range(HORIZON):
            running += states[(s.episode, k)].cost
            assert math.isclose(status[(s.episode, k)].cumulative_cost, running, rel_tol=1e-12, abs_tol=1e-12)
        last = status[(s.episode, HORIZON - 1)]
        assert last.cumulative_cost == s.cost and last.violated == s.violated
