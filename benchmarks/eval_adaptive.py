"""Issue 19's targets from one or more ``run_experiments adaptive`` runs (their trials.csv merged).

Why merge: the suite is long on a shared 2-core machine, so it can run in parts (team sizes, noise levels,
methods) into separate folders; a trial's seeds depend on the run's ``--seed``, its scenario, team size and index
only, never on the method or the noise, so rows of parts with the same ``--seed`` pair up exactly, and parts with
another ``--seed`` add trials (other fields).

Run: ``python benchmarks/eval_adaptive.py DIR [DIR ...]``. Prints the truth reward table (mean ± SE per scenario,
noise, team size and method), the map RMSE, and the targets (gap recovered, loss on a correct prior,
adaptive:coordinated over gp_ucb).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path


def _rows(folders: list[str]) -> list[dict]:
    rows, seen = [], set()
    for folder in folders:
        run_seed = int(json.loads((Path(folder) / "summary.json").read_text())["seed"])
        with open(Path(folder) / "trials.csv", newline="") as fh:
            for r in csv.DictReader(fh):
                r["trial"] = str(int(r["trial"]) + 100_000 * run_seed)  # runs with other --seed: other trials
                key = (r["distribution"], r["scenario"], r["noise_std"], r["n_boats"], r["trial"], r["method"])
                if key in seen:
                    continue
                seen.add(key)
                rows.append({**r, "n_boats": int(r["n_boats"]), "trial": int(r["trial"]),
                             "noise_std": float(r["noise_std"]),
                             "truth_discounted_reward": float(r["truth_discounted_reward"]),
                             "discounted_reward": float(r["discounted_reward"]), "map_rmse": float(r["map_rmse"])})
    return rows


def main() -> None:
    from asv_sampling.experiments.runner import aggregate
    from asv_sampling.experiments.suites.adaptive import targets

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", help="run_experiments adaptive output folders")
    ap.add_argument("--json", default=None, help="also write the targets to this JSON file")
    args = ap.parse_args()
    rows = _rows(args.folders)
    # noise-free methods' rows serve every noise level present
    noises = sorted({r["noise_std"] for r in rows if r["method"].startswith("adaptive:") or r["method"] == "gp_ucb"})
    measuring = [r for r in rows if r["method"].startswith("adaptive:") or r["method"] == "gp_ucb"]
    fixed = {(r["distribution"], r["scenario"], r["n_boats"], r["trial"], r["method"]): r for r in rows
             if r not in measuring}
    rows = measuring + [{**r, "noise_std": nz} for r in fixed.values() for nz in noises]
    aggs = aggregate(rows, ["scenario", "noise_std", "n_boats", "method"],
                     metrics=("truth_discounted_reward", "map_rmse", "discounted_reward"))
    print("| scenario | noise | boats | method | truth reward | prior score | map RMSE | n |")
    print("|---|---|---|---|---|---|---|---|")
    for a in sorted(aggs, key=lambda a: (a["scenario"], a["noise_std"], a["n_boats"], a["method"])):
        print(f"| {a['scenario']} | {a['noise_std']:g} | {a['n_boats']} | {a['method']} | "
              f"{a['truth_discounted_reward_mean']:.2f} ± {a['truth_discounted_reward_sem']:.2f} | "
              f"{a['discounted_reward_mean']:.2f} | {a['map_rmse_mean']:.3f} | {a['n']} |")
    t = targets(rows)
    print(json.dumps(t, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(t, indent=1) + "\n")


if __name__ == "__main__":
    main()
