"""Authenticated visits (core/auth.py): bytes added per broadcast, the share of a telemetry radio, CPU per message.

Broadcast sizes are measured from simulate_team runs (the same BoatMission broadcasts the planner publishes), on
the built-in demo bay and on a seeded mixture-of-Gaussians field not used to tune anything. The envelope adds
version + key id + varint sender + varint counter (milliseconds since 2020: 6 bytes until 2027, then 7) + the
8-byte tag. The radio budget assumes a 20 kbit/s (2500 B/s) telemetry link shared by the whole fleet and one
sample per cell transit (cell size / 2 m/s), one broadcast every ``comm_period`` samples.

    .venv/bin/python benchmarks/bench_auth.py [--boats 3,6] [--horizon 200] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from asv_sampling.core.auth import Receiver, clock_counter, overhead, seal
from asv_sampling.core.fields import make_field, mixture_of_gaussians
from asv_sampling.core.grid import Grid
from asv_sampling.core.radio import RadioModel, RadioSettings
from asv_sampling.core.scoremaps import load_scoremap
from asv_sampling.core.team import simulate_team
from asv_sampling.paths import share_path

RADIO_BPS = 20_000 / 8  # bytes per second of a 20 kbit/s telemetry radio
SPEED = 2.0  # m/s


def fields(seed: int) -> list[tuple[str, Grid]]:
    rng = np.random.default_rng([seed, 18])
    mog = mixture_of_gaussians((64, 64), rng)
    bay = load_scoremap(share_path("config", "fields", "demo_bay.npz"))
    return [("demo_bay", bay), (f"mog64 (seed {seed})", Grid(mog, resolution=5.0)), ("reef 48", make_field("reef", (48, 48), seed=seed, resolution=5.0))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--boats", default="3,6")
    ap.add_argument("--horizon", type=int, default=200)
    ap.add_argument("--period", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    added = overhead(5, clock_counter())
    print(f"envelope overhead today: {added} bytes (sender < 128; counter {clock_counter()} ms since 2020)")
    print(f"{'field':<18} {'method':<12} {'K':>3} {'msgs':>6} {'mean B':>7} {'+auth B':>8} {'ratio':>6} "
          f"{'fleet B/s':>10} {'% of 20kbit/s':>14}")
    for name, grid in fields(args.seed):
        for method in ("policy", "coordinated"):
            for k in (int(x) for x in args.boats.split(",")):
                r = simulate_team(grid, method, k, args.horizon, "corners", seed=args.seed, comm_range=0.3,
                                  comm_period=args.period)
                msgs, size = r.total_messages, r.total_bytes / max(r.total_messages, 1)
                per_s = 1.0 / (args.period * grid.resolution / SPEED)  # broadcasts per second per boat
                plain, authed = k * per_s * size, k * per_s * (size + added)
                print(f"{name:<18} {method:<12} {k:>3} {msgs:>6} {size:>7.1f} {size + added:>8.1f} "
                      f"{(size + added) / size:>6.2f} {authed:>10.2f} {100 * plain / RADIO_BPS:>6.3f}->"
                      f"{100 * authed / RADIO_BPS:<6.3f}")
    # the same traffic through the radio model of the comms emulator: a bandwidth-limited sender (its share of the
    # radio) queues every message for its air time; the envelope lengthens each one by `added` bytes
    for share in (2500.0 / 6, 50.0):
        for size in (17, 22):
            delays = []
            for extra in (0, added):
                radio = RadioModel(range(2), RadioSettings(bandwidth=share))
                for b in range(2):
                    radio.update_position(b, (0.0, float(b)), 0.0)
                radio.submit(0, bytes(size + extra), 0.0)
                delays.append(max(d.due for d in radio.due(10.0)))
            print(f"air time of a {size}-byte broadcast at {share:.0f} B/s per sender: {1000 * delays[0]:.1f} ms -> "
                  f"{1000 * delays[1]:.1f} ms with the envelope")
    key = bytes(range(32))
    payload = bytes(40)
    rx = Receiver({0: key}, range(8))
    n = 20000
    t0 = time.process_time()
    sealed = [seal(payload, key=key, key_id=0, sender=1, counter=i) for i in range(n)]
    t1 = time.process_time()
    ok = sum(rx.accept(m).ok for m in sealed)
    t2 = time.process_time()
    print(f"CPU per message: seal {1e6 * (t1 - t0) / n:.1f} us, accept {1e6 * (t2 - t1) / n:.1f} us "
          f"({ok} of {n} accepted)")
    # forgery odds per try and at the whole radio's rate (the tag is the only defence against guessing)
    tries_per_s = RADIO_BPS / (40 + added)
    years = 2.0**63 / tries_per_s / 3.15576e7
    print(f"forgery: 2^-64 per try; guessing at the whole radio ({tries_per_s:.0f} msgs/s) expects a hit after "
          f"{years:.2e} years")


if __name__ == "__main__":
    main()
