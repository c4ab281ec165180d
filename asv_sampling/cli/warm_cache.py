"""warm_cache: compile the planners' numba kernels into numba's on-disk cache, once (``core/kernel_cache.py``).

``scripts/setup_venv.sh`` runs it after installing the package and ``fleet_mission`` before starting planners,
so no mission waits for a compiler; it returns at once when the cache is up to date. On a colcon install run
``ros2 run asv_sampling warm_cache`` once after each build (``ros2 launch`` does not run it).
"""

from __future__ import annotations

import argparse

PROG = "warm_cache"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description="Compile the planners' numba kernels into the on-disk "
                                "cache unless it is up to date.")
    p.add_argument("--method", action="append", default=[], metavar="M",
                   help="only this planner method (repeatable; default: every online method with both shipped θ)")
    p.add_argument("--theta", action="append", default=[], metavar="FILE",
                   help="with --method: this θ file, '' for the shipped one (repeatable; default: the shipped θ)")
    p.add_argument("--force", action="store_true", help="compile even when the cache is up to date")
    p.add_argument("--quiet", action="store_true", help="say nothing when the cache is up to date")
    p.add_argument("--check", action="store_true", help="only answer: exit 0 when up to date, 1 when not")
    args = p.parse_args(argv)
    if args.theta and not args.method:
        p.error("--theta needs --method")
    from ..core import kernel_cache

    jobs = [(m, t or None) for m in args.method for t in (args.theta or [None])] or None
    if args.check:
        return 0 if kernel_cache.is_warm(jobs) else 1
    if kernel_cache.is_warm(jobs) and not args.force:
        if not args.quiet:
            print(f"{PROG}: the planners' numba kernels are cached and up to date ({kernel_cache.stamp_path()})")
        return 0
    print(f"{PROG}: filling numba's on-disk cache with the planners' kernels (compiles what is not cached yet: "
          "~30-90 s on 2 cores after a fresh clone or install, seconds after a change of asv_sampling/core)",
          flush=True)
    seconds = kernel_cache.warm(jobs)
    print(f"{PROG}: the planners' kernels are cached ({seconds:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
