"""Loopback latency Cyclone DDS -> echo_node -> Cyclone DDS (Observation in, Command out).

Not a test (pytest does not collect it). Run from the repository root:

    .venv/bin/python tests/python/latency.py [--n 2000] [--rate 500] [--domain 47] [--release]

It builds the echo_node example (release with --release), starts it on loopback, and prints
p50/p90/p99/max of the round trip in microseconds.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import radar_idl as msg  # noqa: E402
import cargo_artifacts  # noqa: E402
from conftest import NodeProcess, Peer, take_raw  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--domain", type=int, default=47)
    ap.add_argument("--release", action="store_true")
    a = ap.parse_args()
    node = NodeProcess(cargo_artifacts.executable("echo_node", a.release), a.domain, ["--ros-args", "--log-level", "warn"])
    try:
        peer = Peer(a.domain)
        writer = peer.writer("rt/radar/sensor/attacked", msg.Observation)
        reader = peer.reader("rt/radar/cmd/raw", msg.Command)

        def obs(step: int):
            return msg.Observation(
                header=msg.Header(stamp=msg.Time(sec=0, nanosec=0), frame_id=""),
                episode=0, step=step, env="lane_keeping",
                names=[f"x{i}[1]" for i in range(8)], values=[float(i) for i in range(8)],
                attacked=False,
            )

        deadline = time.monotonic() + 20
        while not take_raw(reader):
            if time.monotonic() > deadline:
                raise SystemExit("echo_node never answered within 20 s")
            writer.write(obs(2**32 - 1))
            time.sleep(0.1)
        time.sleep(0.2)
        take_raw(reader)
        period = 1.0 / a.rate
        rtts, lost = [], 0
        nxt = time.monotonic()
        for i in range(a.n):
            sent = time.perf_counter()
            writer.write(obs(i))
            done = False
            while not done and time.perf_counter() - sent < 1.0:
                for raw in take_raw(reader):
                    if msg.Command.deserialize(raw).step == i:
                        rtts.append((time.perf_counter() - sent) * 1e6)
                        done = True
            lost += not done
            nxt += period
            time.sleep(max(0.0, nxt - time.monotonic()))
        rtts.sort()
        q = statistics.quantiles(rtts, n=100)
        print(f"round trips: {len(rtts)} at {a.rate} Hz, lost {lost} (Cyclone -> echo_node -> Cyclone)")
        print(f"round trip us: p50 {q[49]:.0f}  p90 {q[89]:.0f}  p99 {q[98]:.0f}  max {rtts[-1]:.0f}")
    finally:
        print(f"echo_node exit: {node.stop()}")


if __name__ == "__main__":
    main()
