"""Copies the frozen PPO and RADAR policies of the best training seed per benchmark out of a
finished `radar reproduce` directory (scripts/reproduce standard calls it).

Best: the highest mean return under the strongest time-correlated attack evaluated on that
seed at the profile's bound (the minimum over its lstm-L*, es, bias, ou and random
evaluations: the per-seed version of Table 4's column); ties go to the higher nominal return.

    python3 scripts/lib/best_policies.py OUT DEST
"""

import json
import shutil
import sys
from pathlib import Path

METHODS = ("ppo", "radar")
TIME_CORRELATED = ("lstm", "es", "bias", "ou", "random")


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__.strip().splitlines()[-1].strip(), file=sys.stderr)
        return 2
    out, dest = Path(sys.argv[1]), Path(sys.argv[2])
    results_path = out / "results.json"
    try:
        results = json.loads(results_path.read_text())
        runs = results["runs"]
    except (OSError, ValueError, KeyError) as e:
        print(f"{results_path}: cannot read the runs: {e}", file=sys.stderr)
        return 1
    evals: dict = {}
    for r in runs:
        if r.get("stage") != "eval" or r.get("status") != "done":
            continue
        if r.get("method") not in METHODS or r.get("variant") != r.get("method"):
            continue
        e = r.get("eval") or {}
        if e.get("epsilon") is not None:
            continue
        key = (r["env"], r["method"], r["seed"])
        slot = evals.setdefault(key, {"train": e.get("train"), "nominal": None, "attacks": {}})
        ret = r.get("metrics", {}).get("return_mean")
        if ret is None:
            continue
        if e.get("attack") == "none":
            slot["nominal"] = ret
        elif e.get("attack") in TIME_CORRELATED and e.get("corr_len") is not None:
            slot["attacks"][f"{e['attack']}-L{e['corr_len']}"] = ret
    chosen = []
    for env in sorted({k[0] for k in evals}):
        for method in METHODS:
            seeds = []
            for (e, m, seed), s in evals.items():
                if (e, m) != (env, method) or not s["attacks"] or s["nominal"] is None:
                    continue
                attack, worst = min(s["attacks"].items(), key=lambda kv: kv[1])
                seeds.append((worst, s["nominal"], seed, attack, s["train"]))
            if not seeds:
                print(f"{out}: no finished evaluations of {method} on {env}", file=sys.stderr)
                return 1
            worst, nominal, seed, attack, train = max(seeds)
            src = out / "runs" / train
            target = dest / env / method
            target.mkdir(parents=True, exist_ok=True)
            for name in ("policy.json", "policy.safetensors"):
                if not (src / name).is_file():
                    print(f"{src / name}: missing (the training run of seed {seed})", file=sys.stderr)
                    return 1
                shutil.copyfile(src / name, target / name)
            commit = next((r.get("commit") for r in runs if r.get("id") == train), None)
            chosen.append({
                "env": env, "method": method, "seed": seed, "run": train, "commit": commit,
                "nominal_return": nominal, "strongest_attack": attack,
                "return_under_strongest_attack": worst,
                "seeds_compared": len(seeds),
            })
    (dest / "selection.json").write_text(json.dumps(chosen, indent=2) + "\n")
    lines = [
        "# Frozen policies of the standard profile's best seeds",
        "",
        "Copied by `scripts/reproduce standard` from the runs of `../results.json`. Per benchmark "
        "and method, the training seed with the highest mean return under the strongest "
        "time-correlated attack evaluated on it (the minimum over its `lstm` at every L, `es`, "
        "`bias`, `ou` and `random` evaluations at the default bound; ties: the higher nominal "
        "return). Each folder is a radar-policy-v1 controller: "
        "`radar-policy --ros-args -p policy:=DIR/policy.json -p env:=ENV` deploys it as a ROS 2 "
        "node (nodes/policy/README.md), `radar eval --policy DIR` evaluates it.",
        "",
        "| benchmark | method | seed | nominal return | strongest attack | return under it | run | commit |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in chosen:
        lines.append(
            f"| {c['env']} | {c['method']} | {c['seed']} | {c['nominal_return']:.1f} | "
            f"{c['strongest_attack']} | {c['return_under_strongest_attack']:.1f} | "
            f"`{c['run']}` | {c['commit']} |"
        )
    (dest / "README.md").write_text("\n".join(lines) + "\n")
    for c in chosen:
        print(f"{c['env']} {c['method']}: seed {c['seed']} (nominal {c['nominal_return']:.1f}, "
              f"{c['return_under_strongest_attack']:.1f} under {c['strongest_attack']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
