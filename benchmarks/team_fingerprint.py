"""Fingerprints of ``simulate_team`` for every method: proof that a refactor changed no behaviour.

Why: a structural change of the core (splitting modules, moving logic between the planner node and the core)
must leave every simulated mission bit-identical. This runs every method of ``core.brains.METHODS`` on a few
fields (fully navigable and with land), seeds, start kinds and radio settings (range, loss, gossip, a boat
failure) and hashes everything a run produces: the paths, every broadcast's bytes in the order sent, the
traffic counters, the lost cells, the metrics (exact float reprs) and the coordinated boats' corrections and
failure declarations. Record before the change, compare after::

    .venv/bin/python benchmarks/team_fingerprint.py --out before.json          # on the old code
    .venv/bin/python benchmarks/team_fingerprint.py --check before.json        # on the new code: exit 1 on any diff

``--quick`` runs a subset (one seed, two comm settings). The broadcast bytes are observed by wrapping
``BoatMission.broadcast`` in this process only (the wrapper returns what the method returned).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from collections.abc import Iterator
from typing import Any

import numpy as np

from asv_sampling.core import mission as mission_mod
from asv_sampling.core.brains import METHODS
from asv_sampling.core.fields import demo_bay, make_field
from asv_sampling.core.grid import Grid
from asv_sampling.core.policy import load_theta
from asv_sampling.core.team import simulate_team

HORIZON = 40
BOATS = 3
SEEDS = (0, 1, 7)
STARTS = ("same", "random")
# name -> simulate_team keyword arguments of the radio (range fraction, loss, gossip, a failed boat)
COMMS: dict[str, dict[str, Any]] = {
    "range0.3_loss0.3_fail": {"comm_range": 0.3, "loss": 0.3, "failures": {1: 15}},
    "unlimited": {"comm_range": None},
    "none": {"comm_range": 0.0},
    "range0.5_gossip_period5": {"comm_range": 0.5, "gossip": True, "comm_period": 5},
    "unlimited_fail0_period1": {"comm_range": None, "failures": {2: 0}, "comm_period": 1},
}
QUICK_COMMS = ("range0.3_loss0.3_fail", "unlimited")


def fields() -> dict[str, Grid]:
    return {
        "gauss_a_24": make_field("gauss_a", (24, 24), seed=3),
        "reef_20": make_field("reef", (20, 20), seed=1),
        "demo_bay": demo_bay(),
    }


class _Wire:
    """Every broadcast's bytes, in the order the boats produced them (the simulator's channel gets these)."""

    def __init__(self) -> None:
        self.hash = hashlib.sha256()
        self.count = 0
        self._orig = mission_mod.BoatMission.broadcast

    def __enter__(self) -> _Wire:
        wire, orig = self, self._orig

        def broadcast(mission: Any, t: int | None = None) -> bytes | None:
            data = orig(mission, t)
            if data is not None:
                wire.hash.update(len(data).to_bytes(4, "little") + data)
                wire.count += 1
            return data

        mission_mod.BoatMission.broadcast = broadcast  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc: object) -> None:
        mission_mod.BoatMission.broadcast = self._orig  # type: ignore[method-assign]


def _canon(o: Any) -> Any:
    """JSON-able with exact floats (repr) and arrays as nested lists."""
    if isinstance(o, dict):
        return {str(k): _canon(v) for k, v in sorted(o.items(), key=lambda kv: str(kv[0]))}
    if isinstance(o, (list, tuple)):
        return [_canon(v) for v in o]
    if isinstance(o, np.ndarray):
        return _canon(o.tolist())
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (int, np.integer)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return repr(float(o))
    return o


def _brain_state(brain: Any) -> dict[str, Any]:
    """What a model-based boat concluded from its radio (corrections, failures declared, budget cuts)."""
    out: dict[str, Any] = {}
    for name in ("corrections", "declared", "decisions_cut", "down"):
        if hasattr(brain, name):
            v = getattr(brain, name)
            out[name] = sorted(v) if isinstance(v, set) else v
    return out


def settings(quick: bool) -> Iterator[tuple[str, str, str, int, str, dict[str, Any]]]:
    comms = QUICK_COMMS if quick else tuple(COMMS)
    seeds = SEEDS[:1] if quick else SEEDS
    for field_name in fields():
        for method in METHODS:
            for start in STARTS:
                for seed in seeds:
                    for comm in comms:
                        key = f"{field_name}/{method}/{start}/seed{seed}/{comm}"
                        yield key, field_name, method, seed, start, COMMS[comm]


def fingerprint(quick: bool = False) -> dict[str, str]:
    grids = fields()
    policy = load_theta(None)
    out: dict[str, str] = {}
    for key, field_name, method, seed, start, comm in settings(quick):
        with _Wire() as wire:
            res = simulate_team(grids[field_name], method, BOATS, HORIZON, start, seed=seed, policy=policy,
                                keep_brains=True, **comm)
        record = {
            "paths": res.paths, "starts": res.starts, "messages": res.messages, "bytes": res.bytes,
            "received": res.messages_received, "lost": res.messages_lost, "metrics": res.metrics,
            "range_cells": res.range_cells, "failures": res.failures, "lost_cells": res.lost_cells,
            "wire": wire.hash.hexdigest(), "wire_count": wire.count,
            "brains": [_brain_state(b) for b in (res.brains or [])],
        }
        text = json.dumps(_canon(record), sort_keys=True, separators=(",", ":"))
        out[key] = hashlib.sha256(text.encode()).hexdigest()
    return out


def total(prints: dict[str, str]) -> str:
    return hashlib.sha256("".join(f"{k}={v};" for k, v in sorted(prints.items())).encode()).hexdigest()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the fingerprints (JSON) here")
    ap.add_argument("--check", help="compare with fingerprints written by --out; exit 1 on any difference")
    ap.add_argument("--quick", action="store_true", help="one seed, two comm settings")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    prints = fingerprint(args.quick)
    wall = time.perf_counter() - t0
    print(f"{len(prints)} settings ({len(METHODS)} methods), total {total(prints)}, {wall:.1f} s")
    if args.out:
        with open(args.out, "w") as fh:
            json.dump({"total": total(prints), "settings": prints}, fh, indent=1, sort_keys=True)
            fh.write("\n")
    if args.check:
        with open(args.check) as fh:
            want = json.load(fh)["settings"]
        keys = sorted(set(want) & set(prints)) if args.quick else sorted(set(want) | set(prints))
        diff = [k for k in keys if want.get(k) != prints.get(k)]
        for k in diff:
            print(f"DIFFERS: {k}")
        print(f"{len(keys) - len(diff)} of {len(keys)} settings identical to {args.check}")
        return 1 if diff else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
