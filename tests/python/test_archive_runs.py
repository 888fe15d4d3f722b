"""scripts/lib/archive_runs.py on a hand-made results directory: what a part stopped half-way
carries (the policy of a training run whose evaluations have not all run, records and results
of everything finished, never checkpoints, adversaries or logs), that nothing finished is
packed twice, that a local record wins over an archived one, and that a member outside runs/ is
refused. tests/reproduce.rs carries a whole part of the smoke profile between two directories.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import tarfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "lib" / "archive_runs.py"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=60
    )


def write(p: Path, text: str) -> None:
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)


def results_dir(root: Path) -> Path:
    """Two training runs (pgd_at with one of its two evaluations finished, rarl with all of
    its evaluations finished) and a failed one."""
    out = root / "out"
    plan = {
        "runs": [
            {"id": "train/lane_keeping/pgd_at/s2", "deps": []},
            {"id": "eval/lane_keeping/pgd_at/s2/none", "deps": ["train/lane_keeping/pgd_at/s2"]},
            {"id": "eval/lane_keeping/pgd_at/s2/pgd", "deps": ["train/lane_keeping/pgd_at/s2"]},
            {"id": "train/lane_keeping/rarl/s2", "deps": []},
            {"id": "eval/lane_keeping/rarl/s2/none", "deps": ["train/lane_keeping/rarl/s2"]},
            {"id": "train/lane_keeping/cpo/s2", "deps": []},
        ]
    }
    write(out / "plan.json", json.dumps(plan))
    done = json.dumps({"commit": "abc", "status": "done"})
    for train in ("pgd_at", "rarl"):
        rd = out / "runs" / "train" / "lane_keeping" / train / "s2"
        for name in ("done.json",):
            write(rd / name, done)
        for name in ("policy.json", "policy.safetensors", "training.csv", "summary.json", "log.txt"):
            write(rd / name, f"{train} {name}")
        write(rd / "checkpoint" / "checkpoint.json", "{}")
    write(out / "runs/train/lane_keeping/cpo/s2/failed.json", json.dumps({"commit": "abc"}))
    for ev in ("pgd_at/s2/none", "rarl/s2/none"):
        rd = out / "runs" / "eval" / "lane_keeping" / ev
        write(rd / "done.json", done)
        write(rd / "eval.json", "{}")
        write(rd / "adversary" / "adversary.json", "{}")
    # eval/lane_keeping/pgd_at/s2/pgd has not run: its policy must travel.
    return out


def names(archive: Path) -> set:
    with tarfile.open(archive, "r:gz") as t:
        return set(t.getnames())


def test_a_part_stopped_half_way_carries_what_its_rest_needs(tmp_path: Path) -> None:
    out = results_dir(tmp_path)
    archives = tmp_path / "parts"
    r = run("pack", str(out), str(archives), "part-1-of-2")
    assert r.returncode == 0, r.stderr
    assert "5 runs" in r.stdout, r.stdout
    got = names(archives / "part-1-of-2.tar.gz")
    pgd_at = "runs/train/lane_keeping/pgd_at/s2"
    rarl = "runs/train/lane_keeping/rarl/s2"
    assert f"{pgd_at}/policy.safetensors" in got, "awaited by its unfinished pgd evaluation"
    assert f"{rarl}/policy.json" not in got, "every evaluation of rarl has run"
    assert f"{rarl}/training.csv" in got and f"{rarl}/summary.json" in got
    assert "runs/train/lane_keeping/cpo/s2/failed.json" in got
    assert not any("checkpoint" in n or "adversary" in n or n.endswith("log.txt") for n in got)

    # Nothing new: no second archive; an existing name is never replaced.
    r = run("pack", str(out), str(archives), "again")
    assert r.returncode == 0 and "nothing packed" in r.stdout
    assert not (archives / "again.tar.gz").exists()
    write(out / "runs/eval/lane_keeping/pgd_at/s2/pgd/done.json", "{}")
    r = run("pack", str(out), str(archives), "part-1-of-2")
    assert r.returncode == 1 and "never replaced" in r.stderr

    # Unpack into a fresh directory, where one run already has a local record.
    other = tmp_path / "other"
    write(other / "runs/eval/lane_keeping/rarl/s2/none/failed.json", "local")
    r = run("unpack", str(archives), str(other))
    assert r.returncode == 0, r.stderr
    assert "4 runs restored" in r.stdout, r.stdout
    assert (other / f"{pgd_at}/policy.safetensors").read_text() == "pgd_at policy.safetensors"
    assert (other / "runs/eval/lane_keeping/rarl/s2/none/failed.json").read_text() == "local"
    assert not (other / "runs/eval/lane_keeping/rarl/s2/none/done.json").exists()


def test_members_outside_runs_are_refused(tmp_path: Path) -> None:
    archives = tmp_path / "parts"
    archives.mkdir()
    for name, bad in [("abs.tar.gz", "/etc/x"), ("up.tar.gz", "runs/../../x"), ("top.tar.gz", "x")]:
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w:gz") as t:
            info = tarfile.TarInfo(bad)
            info.size = 1
            t.addfile(info, io.BytesIO(b"x"))
        (archives / name).write_bytes(buf.getvalue())
        r = run("unpack", str(archives), str(tmp_path / "o"))
        assert r.returncode == 1 and "refused" in r.stderr, (bad, r.stderr)
        assert not (tmp_path / "o").exists() and not (tmp_path / "x").exists()
        (archives / name).unlink()


def test_bad_input_is_a_clear_error(tmp_path: Path) -> None:
    r = run("pack", str(tmp_path / "nowhere"), str(tmp_path / "parts"), "p")
    assert r.returncode == 1 and "no plan.json" in r.stderr
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "broken.tar.gz").write_bytes(b"not gzip")
    r = run("unpack", str(tmp_path / "parts"), str(tmp_path / "o"))
    assert r.returncode == 1 and "not a readable run archive" in r.stderr
    r = run("frobnicate")
    assert r.returncode == 2 and "pack OUT ARCHIVES NAME" in r.stderr
