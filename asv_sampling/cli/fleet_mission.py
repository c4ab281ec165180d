"""fleet_mission: run a whole multi-boat survey over ROS 2 and write its report.

Each node is its own process (``python -m asv_sampling.nodes.<name>``) in namespace ``/boatN``, exactly as the
launch file would start them; simulated time comes from ``sim_clock`` (/clock, every node ``use_sim_time:=true``),
so the built-in default (3 boats, config/fields/demo_bay.npz: 40x40 cells of 5 m, 20 % range, 80 samples,
2 m/s boats, x10 time) finishes in about a minute of wall time. Outputs in --out: report.json, paths.png,
rewards.png, bag/ (rosbag2, MCAP unless --storage sqlite3), fleet.json (the resolved description), params/, logs/, journal/;
with measured values (a truth rehearsal, or real sensors) also the fleet's posterior map: posterior_mean.tif,
posterior_std.tif (georeferenced fields) and posterior_mean.png, posterior_std.png (``fleet/posterior_outputs.py``).

A fleet on the water (docs/DEPLOY.md): ``--boat N`` starts only boat N's nodes on this computer (its map from the
fleet file, its planner, simulator or MAVLink bridge, its radio node and its recorder) and exits 0 when that boat's
mission is done; ``--shore`` starts the optional shore station. Every computer carries the same fleet file.
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from ..fleet.loading import load_fleet
from ..fleet.model import AUTOPILOTS, FleetConfig, FleetConfigError
from ..fleet.placement import load_field

# the planner's methods (nodes/planner_params.METHODS), listed here so that --help does not import numba
PLANNER_METHODS = ("policy", "coordinated", "lookahead", "maxima", "maxima_paper", "random", "shaping", "gp_ucb")

PROG = "fleet_mission"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Run a multi-boat informed-sampling mission over ROS 2 (one process per node) and report.",
        epilog="Defaults: config/fleet_default.yaml. Ctrl-C stops the mission and still writes a partial report.",
    )
    p.add_argument("--config", metavar="FLEET.yaml", help="fleet description (default: config/fleet_default.yaml)")
    p.add_argument("--scoremap", metavar="FILE", help="scoremap file overriding the fleet's field")
    p.add_argument("--boats", type=int, metavar="K", help="number of boats")
    p.add_argument("--comm-range", type=float, metavar="R", help="communication range, fraction of D_max (0..1)")
    p.add_argument("--comm-range-m", type=float, metavar="M", help="communication range in metres")
    p.add_argument("--comm-period", type=int, metavar="P", help="broadcast every P samples")
    p.add_argument("--horizon", type=int, metavar="H", help="samples after the start cell")
    p.add_argument("--seed", type=int, metavar="S", help="mission seed (per-boat RNG default_rng([S, i]))")
    p.add_argument("--start", metavar="SPEC", help="same | random | corners | dock | R,C[;R,C...]")
    p.add_argument("--dock", metavar="R,C", help="the launch cell of start: dock (alone: every boat from it)")
    p.add_argument("--autopilot", choices=AUTOPILOTS, help="sim (kinematic_sim), mavlink-sim, mavlink")
    p.add_argument("--method", choices=PLANNER_METHODS,
                   help="how the boats decide (planner parameter 'method'; default: the fleet file's planner.method, "
                        "else coordinated; policy is the paper's scheme)")
    p.add_argument("--adaptive", action="store_true",
                   help="the boats plan on the posterior: the prior corrected by their measurements (planner "
                        "'adaptive: true'; methods policy, coordinated, lookahead, maxima); with --truth a rehearsal "
                        "of a wrong prior")
    p.add_argument("--connections", metavar="C0;C1;...", help="per-boat MAVLink connection strings (boat order)")
    p.add_argument("--loss", type=float, metavar="P", help="comms message loss probability (0..1)")
    p.add_argument("--fail-at", action="append", default=[], metavar="BOAT=SECONDS",
                   help="inject a failure: the boat stops and goes silent at that mission time (repeatable)")
    p.add_argument("--time-scale", type=float, metavar="X", help="simulated seconds per wall second")
    p.add_argument("--time-limit", type=float, metavar="S", help="wall seconds before the mission is stopped")
    p.add_argument("--truth", metavar="SPEC",
                   help="rehearsal truth field measured by a sensor_sim per boat (the fleet's truth.field): a "
                        "scoremap file, prior, shifted:DX,DY, perturbed:S or a paper distribution; the report "
                        "gives prior-score and truth-score rewards")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="rosbag2 storage of bag/ (%(default)s: Jazzy's default, opened by Foxglove; or sqlite3)")
    p.add_argument("--no-bag", action="store_true", help="do not record a bag")
    p.add_argument("--out", metavar="DIR", help="output folder (default: fleet_mission_out/<date-time>); with "
                   "--boat the boat's records folder, the same one again to resume a restarted boat")
    one = p.add_argument_group("one computer of a fleet on a real radio (docs/DEPLOY.md)")
    where = one.add_mutually_exclusive_group()
    where.add_argument("--boat", metavar="N", help="start only boat N (name or index) on this computer")
    where.add_argument("--shore", action="store_true", help="start the shore station on this computer")
    one.add_argument("--clock-offset", type=float, default=0.0, metavar="S",
                     help="rehearsals: this computer's clock runs S seconds ahead (--boat)")
    one.add_argument("--monitor-only", action="store_true", help="--shore without a command key: watch only")
    one.add_argument("--no-start", action="store_true", help="--shore: do not send the start at once (the "
                     "boats start at start_at, or on `ros2 service call /fleet/start std_srvs/srv/Trigger`)")
    one.add_argument("--start-in", type=float, default=0.0, metavar="S",
                     help="--shore: the start it sends says: start S seconds from now (every boat by its own clock)")
    return p


MISSION_OVERRIDES = ("scoremap", "boats", "comm_range", "comm_range_m", "comm_period", "horizon", "seed", "start",
                     "dock", "autopilot", "method", "connections", "loss", "fail_at", "time_scale", "time_limit",
                     "truth")


def _one_computer(args: argparse.Namespace) -> int:
    """--boat N / --shore: this computer's part of the fleet (fleet/bringup.py)."""
    given = [f"--{k.replace('_', '-')}" for k in MISSION_OVERRIDES if getattr(args, k) not in (None, [], False)]
    try:
        if given:
            raise FleetConfigError(f"command line: {', '.join(given)} cannot be used with --boat / --shore: every "
                                   "computer must carry the same fleet file, so put them in it")
        fleet = load_fleet(args.config)
        from ..fleet.placement import load_field, with_starts
        from ..fleet.processes import (
            BOAT_RECORDER,
            SHORE_STATION,
            build_boat_processes,
            build_shore_processes,
            find_boat,
        )

        grid = load_field(fleet)
        fleet = with_starts(fleet, grid)
        if args.shore:
            computer = "shore"
            out = Path(args.out) if args.out else Path("fleet_mission_out") / f"shore-{time.strftime('%Y%m%d-%H%M%S')}"
            specs = build_shore_processes(fleet, out, monitor_only=args.monitor_only, send_start=not args.no_start,
                                          record=not args.no_bag, start_delay=max(0.0, args.start_in))
            main_node = SHORE_STATION
        else:
            computer = find_boat(fleet, args.boat).name
            out = Path(args.out) if args.out else Path("fleet_mission_out") / computer
            specs = build_boat_processes(fleet, computer, out, grid, clock_offset=args.clock_offset,
                                         record=not args.no_bag, storage=args.storage)
            main_node = BOAT_RECORDER
    except FleetConfigError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    if not args.shore:
        try:
            warm_planner_kernels(fleet, lambda line: print(line, flush=True))
        except KeyboardInterrupt:
            return 130
    from ..fleet.bringup import ComputerRunner

    stop = threading.Event()

    def _on_signal(signum: int, _frame: object) -> None:
        if stop.is_set():
            raise KeyboardInterrupt
        print(f"{PROG}: {signal.Signals(signum).name}: stopping {computer}, writing its records", file=sys.stderr,
              flush=True)
        stop.set()

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    code = ComputerRunner(fleet, computer, specs, out, main_node, log=lambda s: print(s, flush=True),
                          stop_event=stop).run()
    print(f"{PROG}: {computer}: records in {out}" + ("" if code == 0 else f" (exit {code})"), flush=True)
    return code


def _fail_at(items: list[str]) -> dict[str, float] | None:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise FleetConfigError(f"command line: field '--fail-at': expected BOAT=SECONDS, got {item!r}")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise FleetConfigError(f"command line: field '--fail-at': {value!r} is not a number of seconds") from None
    return out or None


def warm_planner_kernels(fleet: FleetConfig, log: Callable[[str], None] = print) -> None:
    """Compile the kernels of this fleet's planners (its method, each boat's θ) once, in one process, before
    the planners start.

    Why: with a cold cache (a fresh clone or install, or a change under asv_sampling/core) every planner
    compiled the same kernels at once before "graph ready", for half a minute or more on two cores, without a
    word. Here it happens once, saying so; an up-to-date cache costs a stamp read (``core/kernel_cache.py``).
    Only this fleet's method is compiled (``setup_venv.sh`` warms them all). The compile runs in a child
    process so that this one never holds numba's compiler; should it fail, the planners compile as before.
    """
    import subprocess

    from ..core import kernel_cache
    from ..fleet.processes import fleet_brain_method

    method = fleet_brain_method(fleet)
    thetas = sorted({b.theta or fleet.theta or "" for b in fleet.boats})
    jobs = [(method, t or None) for t in thetas]
    if kernel_cache.is_warm(jobs):
        return
    log(f"{PROG}: compiling the {method} planners' numba kernels into numba's on-disk cache before they start "
        "(once: ~20-60 s on 2 cores after a fresh clone or install, seconds after a change of asv_sampling/core)")
    t0 = time.monotonic()
    cmd = [sys.executable, "-m", "asv_sampling.cli.warm_cache", "--quiet", "--method", method]
    cmd += [arg for t in thetas for arg in ("--theta", t)]  # '' = the shipped θ
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        tail = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["no output"]
        log(f"{PROG}: warning: warm_cache exited {r.returncode} ({tail[0]}); the planners compile their own")
        return
    log(f"{PROG}: kernels cached in {time.monotonic() - t0:.0f} s")


def posterior_line(report: dict) -> str:
    """The fleet posterior's line for the terminal ('' without measured values)."""
    post = report.get("posterior")
    if not post:
        return ""
    truth = report.get("truth") or {}
    rmse = (f", map RMSE {truth['map_rmse']:.4f} (posterior {truth['posterior_rmse']:.4f}, prior "
            f"{truth['prior_rmse']:.4f})" if "map_rmse" in truth else "")
    files = ", ".join(post.get("files", [])) or "none"
    return (f"{PROG}: fleet posterior of {post['measurements']} measurements ({post['observations']} distinct)"
            f"{rmse}; maps: {files}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.boat is not None or args.shore:
        return _one_computer(args)
    try:
        overrides = {
            "scoremap": args.scoremap,
            "boats": args.boats,
            "comm_range": args.comm_range,
            "comm_range_m": args.comm_range_m,
            "comm_period": args.comm_period,
            "horizon": args.horizon,
            "seed": args.seed,
            "start": args.start,
            "dock": args.dock,
            "autopilot": args.autopilot,
            "connections": args.connections,
            "loss": args.loss,
            "fail_at": _fail_at(args.fail_at),
            "time_scale": args.time_scale,
            "time_limit": args.time_limit,
            "truth": args.truth,
            "adaptive": args.adaptive or None,
        }
        if args.comm_range is not None and args.comm_range_m is not None:
            raise FleetConfigError("command line: give --comm-range or --comm-range-m, not both")
        fleet = load_fleet(args.config, overrides)
        if args.method:
            from ..fleet.loading import check_planner

            planner = check_planner({**fleet.planner, "method": args.method}, "command line")
            fleet = dataclasses.replace(fleet, planner=planner)
        grid = load_field(fleet)
        from ..fleet.model import clock_warning
        from ..fleet.placement import time_limit_warning, with_starts
        from ..fleet.processes import build_processes

        fleet = with_starts(fleet, grid)
        for warning in (clock_warning(fleet), time_limit_warning(fleet, grid)):
            if warning:
                print(f"{PROG}: warning: {warning}", file=sys.stderr)
        build_processes(fleet, grid)  # validates the MAVLink wiring (geodetic origin, ports) before anything runs
        out = Path(args.out) if args.out else Path("fleet_mission_out") / time.strftime("%Y%m%d-%H%M%S")
        if (out / "bag").exists() or (out / "report.json").exists():
            raise FleetConfigError(f"--out {out}: already holds a mission (report.json or bag/); choose a new folder")
    except FleetConfigError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2

    try:
        warm_planner_kernels(fleet, lambda line: print(line, flush=True))
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted before the mission started", file=sys.stderr)
        return 130
    from ..fleet.runner import MissionError, MissionRunner

    stop = threading.Event()

    def _on_signal(signum: int, _frame: object) -> None:
        if stop.is_set():
            raise KeyboardInterrupt
        print(f"{PROG}: {signal.Signals(signum).name}: stopping the mission, writing a partial report",
              file=sys.stderr, flush=True)
        stop.set()

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    runner = MissionRunner(fleet, grid, out, storage=args.storage, record=not args.no_bag,
                           log=lambda s: print(s, flush=True), stop_event=stop)
    try:
        report = runner.run()
    except MissionError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return exc.code
    from ..fleet.report import summary_line

    print(summary_line(report))
    line = posterior_line(report)
    if line:
        print(line)
    print(f"{PROG}: report {out / 'report.json'}")
    if not report["complete"] and not report["interrupted"]:
        print(f"{PROG}: mission not complete: {report['end_reason']}", file=sys.stderr)
    for name, why in report.get("failures", {}).items():
        print(f"{PROG}: {name} failed: {why}", file=sys.stderr)
    return 0 if report["complete"] else (130 if report["interrupted"] else 1)


if __name__ == "__main__":
    raise SystemExit(main())
