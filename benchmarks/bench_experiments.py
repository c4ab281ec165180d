"""Wall time of run_experiments comm-sweep, and its scaling from 1 to N workers.

    .venv/bin/python benchmarks/bench_experiments.py            # quick sweep, 1 vs 2 workers (~1 min)
    .venv/bin/python benchmarks/bench_experiments.py --full     # the full comm-sweep (all cores)
    (add --theta FILE to use a θ other than the shipped config/theta_default.yaml)

Prints the wall times, trials per second and the speed-up ratio; results go under runs/bench_experiments/.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def sweep(out: Path, workers: int, extra: list[str]) -> tuple[float, dict]:
    cmd = [sys.executable, "-m", "asv_sampling.cli.run_experiments", "comm-sweep", "--out", str(out),
           "--workers", str(workers), "--no-progress", *extra]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    return wall, json.loads((out / "summary.json").read_text())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="time the full comm-sweep instead of the quick one")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", default=str(ROOT / "runs" / "bench_experiments"))
    ap.add_argument("--theta", default=None, help="θ file (default: the shipped config/theta_default.yaml)")
    args = ap.parse_args()
    base = Path(args.out)
    th = ["--theta", args.theta] if args.theta else []
    if args.full:
        wall, s = sweep(base / "full", args.workers, th)
        n = s["trials_run"]
        print(f"full comm-sweep: {n} trials, map {s['map_size']}, H={s['horizon']}, {args.workers} workers: "
              f"wall {wall:.1f} s ({n / wall:.1f} trials/s)")
        return 0
    extra = ["--quick", "--trials", "4", *th]
    w1, s1 = sweep(base / "w1", 1, extra)
    wn, sn = sweep(base / f"w{args.workers}", args.workers, extra)
    n = s1["trials_run"]
    same = json.dumps(s1["average"], sort_keys=True) == json.dumps(sn["average"], sort_keys=True)
    print(f"quick comm-sweep: {n} trials, map {s1['map_size']}, H={s1['horizon']}")
    print(f"  1 worker : wall {w1:.1f} s ({n / w1:.1f} trials/s)")
    print(f"  {args.workers} workers: wall {wn:.1f} s ({n / wn:.1f} trials/s)  speed-up {w1 / wn:.2f}x")
    print(f"  identical summaries across worker counts: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
