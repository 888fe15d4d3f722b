"""The workspace's executables, built the way `scripts/test` builds them.

Every test that needs a `radar` binary, a node or an example asks this module instead of
running its own `cargo build -p ...`: a narrower package selection resolves other features and
rebuilds most of the dependency graph (minutes on 2 cores), while
`cargo build --workspace --all-targets` is what the Rust test step already built, so here it only
checks freshness.
"""

from __future__ import annotations

import functools
import json
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


@functools.cache
def executables(release: bool = False) -> dict[str, Path]:
    """Target name → executable of every binary and example of the workspace."""
    cmd = ["cargo", "build", "--workspace", "--all-targets", "--message-format=json-render-diagnostics"]
    if release:
        cmd.append("--release")
    proc = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=3600)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-4000:]}")
    found: dict[str, Path] = {}
    for line in proc.stdout.splitlines():
        try:
            m = json.loads(line)
        except json.JSONDecodeError:
            continue
        if m.get("reason") != "compiler-artifact" or not m.get("executable"):
            continue
        if m.get("profile", {}).get("test") or not set(m["target"]["kind"]) & {"bin", "example"}:
            continue
        found[m["target"]["name"]] = Path(m["executable"])
    return found


def executable(name: str, release: bool = False) -> Path:
    """The executable of binary or example `name`."""
    found = executables(release)
    if name not in found:
        raise RuntimeError(f"cargo built no `{name}` (have: {', '.join(sorted(found))})")
    return found[name]
