"""Two RADAR graphs side by side in one DDS domain, each in its own namespace.

`radar launch --namespace /car1` and `--namespace /car2` run concurrently on the same
ROS_DOMAIN_ID (lockstep, a random actuator attack, the built-in linear controller). An
independent Cyclone DDS participant reads the publications the graphs announce (the DDS
built-in DCPSPublication topic) and sees two disjoint sets of graph topics, each under its
own namespace, the clock included, and none on the default `/radar` names; each run's
metrics equal the in-process evaluation of the same seed exactly (`radar eval`).
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import cargo_artifacts
from conftest import ROOT, wait_for

GRAPH = {"sensor/raw", "sensor/attacked", "attack/sensor", "cmd/raw", "cmd/attacked", "attack/actuator", "state", "safety/status", "episode", "clock"}


def _env(domain: int) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["LD_LIBRARY_PATH"] = f"{ROOT / '.libtorch' / 'lib'}:{env.get('LD_LIBRARY_PATH', '')}"
    return env


def _metrics(path: Path) -> dict:
    d = json.loads(path.read_text())
    return {k: d[k] for k in ("return_mean", "return_min", "cost_mean", "per_step_violation_rate")}


def test_two_namespaced_graphs_share_a_domain(domain, peer, tmp_path):
    from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication

    radar = str(cargo_artifacts.executable("radar"))
    policy = tmp_path / "linear"
    subprocess.run([radar, "policy", "builtin", "--env", "lane_keeping", "--out", str(policy)], check=True, env=_env(domain))
    common = ["--policy", str(policy / "policy.json"), "--attack", "random",
              "--target", "actuator", "--epsilon", "0.1", "--corr-len", "10", "--episodes", "2"]
    seeds = {"car1": 3, "car2": 4}
    publications = BuiltinDataReader(peer.participant, BuiltinTopicDcpsPublication)
    runs = {
        ns: subprocess.Popen(
            [radar, "launch", "--env", "lane_keeping", *common, "--seed", str(seed), "--namespace", f"/{ns}", "--json", str(tmp_path / f"{ns}.json")],
            env=_env(domain), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        for ns, seed in seeds.items()
    }
    topics: set[str] = set()
    deadline = time.monotonic() + 300
    while any(p.poll() is None for p in runs.values()):
        assert time.monotonic() < deadline, "the two launches did not finish in 300 s"
        topics.update(s.topic_name for s in publications.take(N=256) if s.topic_name)
        time.sleep(0.05)
    for ns, p in runs.items():
        out, err = p.communicate()
        assert p.returncode == 0, f"launch --namespace /{ns} failed ({p.returncode}):\n{err[-4000:]}"
    topics.update(s.topic_name for s in publications.take(N=256) if s.topic_name)

    seen = {ns: {t[len(f"rt/{ns}/"):] for t in topics if t.startswith(f"rt/{ns}/")} for ns in seeds}
    for ns in seeds:
        assert GRAPH <= seen[ns], (ns, sorted(GRAPH - seen[ns]))
    assert not any(t.startswith("rt/radar/") for t in topics), sorted(t for t in topics if t.startswith("rt/radar/"))
    assert "rt/clock" not in topics, "each graph's clock is in its namespace"

    for ns, seed in seeds.items():
        ref = tmp_path / f"{ns}-eval.json"
        subprocess.run([radar, "eval", *common, "--seed", str(seed), "--json", str(ref)], check=True, env=_env(domain),
                       capture_output=True)
        assert _metrics(tmp_path / f"{ns}.json") == _metrics(ref), ns
