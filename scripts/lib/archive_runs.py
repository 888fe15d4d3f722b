"""Carries the finished runs of a `radar reproduce` directory between machines or sessions that
do not share a disk, as small archives that can be committed (scripts/reproduce --archive
calls it).

    python3 scripts/lib/archive_runs.py pack OUT ARCHIVES NAME
    python3 scripts/lib/archive_runs.py unpack ARCHIVES OUT

pack: writes ARCHIVES/NAME.tar.gz with the records of every run of OUT that has finished
(done.json or failed.json) and is in no archive of ARCHIVES yet: its status record, eval.json,
summary.json, training.csv and trace.csv, and the frozen policy (policy.json and its weights)
of the training runs of the plain `ppo` and `radar` variants, which the standard profile's
best-seed copy needs, and of every training run with an evaluation still to run (a part
stopped half-way continues elsewhere). Checkpoints, saved adversaries and logs stay behind. Nothing is
written when there is nothing new; an existing NAME is never replaced.

unpack: copies every archived run into OUT that OUT has no status record of (a run finished or
failed here stays as it is), refusing members outside runs/. `radar reproduce` then treats
them as finished: a record whose command lines differ from the plan's is stale and redone, as
with runs finished here.
"""

import gzip
import io
import json
import sys
import tarfile
from pathlib import Path, PurePosixPath

RECORDS = ("done.json", "failed.json")
RESULTS = ("eval.json", "summary.json", "training.csv", "trace.csv")
POLICY_METHODS = ("ppo", "radar")
POLICY_FILES = ("policy.json", "policy.safetensors")


def archived_runs(archives: Path) -> set:
    """Run directories (runs/...) held by the archives in `archives`."""
    held = set()
    for a in sorted(archives.glob("*.tar.gz")):
        try:
            with tarfile.open(a, "r:gz") as t:
                for name in t.getnames():
                    p = PurePosixPath(name)
                    if p.name in RECORDS:
                        held.add(str(p.parent))
        except (OSError, tarfile.TarError) as e:
            raise SystemExit(f"{a}: not a readable run archive: {e}")
    return held


def finished_runs(out: Path) -> list:
    """(run directory relative to out, its record) of every finished or failed run of out."""
    runs = []
    for rec in sorted((out / "runs").rglob("*.json")):
        if rec.name not in RECORDS:
            continue
        try:
            record = json.loads(rec.read_text())
        except (OSError, ValueError) as e:
            raise SystemExit(f"{rec}: not a run record: {e}")
        runs.append((rec.parent.relative_to(out).as_posix(), record))
    return runs


def carries_policy(run_dir: str, awaited: set) -> bool:
    """Whether a run directory is a training run of a plain ppo or radar variant, or one that
    an unfinished run depends on (`awaited`)."""
    parts = PurePosixPath(run_dir).parts
    plain = len(parts) == 5 and parts[1] == "train" and parts[3] in POLICY_METHODS
    return plain or run_dir in awaited


def awaited_runs(out: Path, finished: set) -> set:
    """Run directories that a run of the plan which has not finished depends on."""
    plan_path = out / "plan.json"
    try:
        runs = json.loads(plan_path.read_text())["runs"]
        return {
            f"runs/{dep}"
            for r in runs
            if f"runs/{r['id']}" not in finished
            for dep in r.get("deps", [])
        }
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SystemExit(f"{plan_path}: not a radar reproduce plan: {e}")


def pack(out: Path, archives: Path, name: str) -> int:
    if not (out / "plan.json").is_file():
        print(f"{out}: no plan.json; not a radar reproduce directory", file=sys.stderr)
        return 1
    dest = archives / f"{name}.tar.gz"
    if dest.exists():
        print(f"{dest}: exists; archives are never replaced (pick another name)", file=sys.stderr)
        return 1
    held = archived_runs(archives) if archives.is_dir() else set()
    finished = finished_runs(out)
    awaited = awaited_runs(out, {d for d, _ in finished})
    new = [(d, r) for d, r in finished if d not in held]
    if not new:
        print(f"{out}: no finished run outside the archives of {archives}; nothing packed")
        return 0
    files = []
    for run_dir, _ in new:
        names = RECORDS + RESULTS + (POLICY_FILES if carries_policy(run_dir, awaited) else ())
        files += [f"{run_dir}/{n}" for n in names if (out / run_dir / n).is_file()]
    archives.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    # Fixed order and times, so the same runs give the same bytes.
    with gzip.GzipFile(fileobj=buf, mode="wb", compresslevel=9, mtime=0) as gz:
        with tarfile.open(fileobj=gz, mode="w", format=tarfile.PAX_FORMAT) as t:
            for f in files:
                data = (out / f).read_bytes()
                info = tarfile.TarInfo(f)
                info.size = len(data)
                info.mode = 0o644
                t.addfile(info, io.BytesIO(data))
    tmp = dest.with_suffix(".tmp")
    tmp.write_bytes(buf.getvalue())
    tmp.replace(dest)
    commits = sorted({r.get("commit", "?") for _, r in new})
    print(
        f"{dest}: {len(new)} runs ({len(files)} files, {len(buf.getvalue()) / 1e6:.2f} MB; "
        f"commit {', '.join(commits)})"
    )
    return 0


def unpack(archives: Path, out: Path) -> int:
    if not archives.is_dir():
        print(f"{archives}: no such directory; nothing to unpack")
        return 0
    restored = 0
    for a in sorted(archives.glob("*.tar.gz")):
        try:
            with tarfile.open(a, "r:gz") as t:
                members = t.getmembers()
                for m in members:
                    p = PurePosixPath(m.name)
                    if not m.isfile() or p.is_absolute() or ".." in p.parts or p.parts[0] != "runs":
                        print(f"{a}: member {m.name!r} is not a run file; refused", file=sys.stderr)
                        return 1
                runs = {}
                for m in members:
                    runs.setdefault(str(PurePosixPath(m.name).parent), []).append(m)
                for run_dir, ms in sorted(runs.items()):
                    local = out / run_dir
                    if any((local / r).exists() for r in RECORDS):
                        continue
                    local.mkdir(parents=True, exist_ok=True)
                    # Results first, the status record last: an interruption leaves the run
                    # pending, not finished with missing files.
                    for m in sorted(ms, key=lambda m: PurePosixPath(m.name).name in RECORDS):
                        data = t.extractfile(m).read()
                        target = out / m.name
                        tmp = target.with_name(target.name + ".tmp")
                        tmp.write_bytes(data)
                        tmp.replace(target)
                    restored += 1
        except (OSError, tarfile.TarError) as e:
            print(f"{a}: not a readable run archive: {e}", file=sys.stderr)
            return 1
    print(f"{out}: {restored} runs restored from {archives}")
    return 0


def main() -> int:
    args = sys.argv[1:]
    if len(args) == 4 and args[0] == "pack":
        return pack(Path(args[1]), Path(args[2]), args[3])
    if len(args) == 3 and args[0] == "unpack":
        return unpack(Path(args[1]), Path(args[2]))
    print("\n".join(__doc__.strip().splitlines()[4:6]), file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
