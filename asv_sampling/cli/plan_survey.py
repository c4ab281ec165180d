"""plan_survey: plan a fleet's survey offline on a scoremap and write ground-station missions and GIS files.

    plan_survey SCOREMAP --out DIR [--boats K] [--horizon H] [--method darp] [--fence AREA] [--smooth] ...

The paths are planned as ``run_experiments`` plans them (the same methods through ``experiments.methods``),
optionally Savitzky-Golay smoothed (``core.baselines.smoothing.smooth_path``), then written per boat as a
QGroundControl ``.plan`` (MAV_CMD_NAV_WAYPOINT items + the fence as geofence) and MAVLink WPL 110
``.waypoints``; for GIS: ``paths.geojson``, ``paths.kml``, ``samples.geojson``/``samples.csv`` (the planned
sample cells with their prior score), ``plan.json`` (cells, waypoints, rewards, grid geometry) and
``paths.png`` (the waypoints on the raster, scale bar and north arrow).
No ROS needed; upload a ``.waypoints`` file with ``mavlink.mission.upload_mission`` or any ground station.

How many boats: ``--fleet-sizes 1-12`` first sweeps the fleet size on this field from the one start (the dock:
``--starts same`` or ``R,C``) for ``--horizon`` steps or ``--endurance-h`` hours at ``--cruise-speed``
(``experiments.suites.fleet_size``: team and per-boat reward with SE, the knee where one more boat adds less than
``--knee-share`` of the team reward), writes ``fleet_size/fleet_size.json`` and its figure, and plans the
missions for the knee's fleet (``--boats`` is then ignored).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

PROG = "plan_survey"
METHODS = ("darp", "lawnmower", "policy", "coordinated", "lookahead", "maxima", "shaping", "random")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Plan a fleet's informed-sampling survey offline and export per-boat missions (.plan, WPL) "
        "and GIS files (GeoJSON, KML, CSV).",
        epilog="The scoremap needs a geo_origin: a GeoTIFF has one; for .npy/.npz/images give --geo-origin.",
    )
    p.add_argument("scoremap", help="scoremap file (GeoTIFF, .npz, .npy, image, nav2 YAML)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the exported files")
    g = p.add_argument_group("scoremap")
    g.add_argument("--expression", help="band expression (images, GeoTIFF), e.g. '(g - r) / (g + r + 1e-6)'")
    g.add_argument("--cell-size", type=float, metavar="M", help="GeoTIFF: cell size in metres (default: pixel size)")
    g.add_argument("--projection", choices=("enu", "utm"), help="GeoTIFF: map frame (default enu, the bridge's)")
    g.add_argument("--geo-origin", type=float, nargs=2, metavar=("LAT", "LON"), help="lat/lon of map x = y = 0")
    g.add_argument("--resolution", type=float, metavar="M", help="cell size of a non-georeferenced scoremap")
    g.add_argument("--fence", metavar="AREA", help="survey area polygon: GeoJSON, KML or a QGC .plan geofence")
    g.add_argument("--keep-out", metavar="AREA", action="append", help="keep-out polygons (repeatable)")
    g.add_argument("--normalize", action="store_true", help="scale the scores to a maximum of 1")
    g = p.add_argument_group("plan")
    g.add_argument("--method", choices=METHODS, default="darp", help="planner (%(default)s)")
    g.add_argument("--boats", type=int, default=3, metavar="K", help="number of boats (%(default)s)")
    g.add_argument("--horizon", type=int, default=100, metavar="H", help="samples per boat after the start (%(default)s)")
    g.add_argument("--starts", default="corners", metavar="SPEC", help="same | random | corners | R,C[;R,C...] (%(default)s)")
    g.add_argument("--seed", type=int, default=0, help="seed of the plan (%(default)s)")
    g.add_argument("--theta", metavar="THETA.yaml", help="policy θ for policy/shaping (default: the shipped θ)")
    g.add_argument("--comm-range", type=float, default=1.0, help="online methods: range, fraction of D_max (%(default)s)")
    g.add_argument("--comm-period", type=int, default=10, help="online methods: broadcast period (%(default)s)")
    g.add_argument("--gamma", type=float, default=0.99, help="reward discount (%(default)s)")
    g = p.add_argument_group("how many boats (a fleet-size sweep before the plan)")
    from .run_experiments import add_fleet_size_options

    add_fleet_size_options(g, method=False)
    g.add_argument("--trials", type=int, default=10, help="--fleet-sizes: trials (seeds) per fleet size (%(default)s)")
    g.add_argument("--workers", type=int, default=None, help="--fleet-sizes: worker processes (os.cpu_count())")
    g.add_argument("--ray", default=None, metavar="ADDRESS", help="--fleet-sizes: run the trials on a Ray cluster")
    g = p.add_argument_group("waypoints")
    g.add_argument("--smooth", action="store_true", help="Savitzky-Golay smooth the paths (obstacle-checked)")
    g.add_argument("--smooth-window", type=int, default=7, help="smoothing window, odd >= 3 (%(default)s)")
    g.add_argument("--smooth-polyorder", type=int, default=2, help="smoothing polynomial order (%(default)s)")
    g.add_argument("--max-waypoints", type=int, help="decimate each smoothed path to at most N waypoints")
    g.add_argument("--cruise-speed", type=float, default=2.0, help="speed written to the .plan, m/s (%(default)s)")
    return p


def _load(args: argparse.Namespace) -> tuple[Any, Any]:
    from ..core.areas import load_area
    from ..core.scoremaps import load_scoremap

    options: dict[str, Any] = {}
    for name, value in (("expression", args.expression), ("cell_size", args.cell_size), ("projection", args.projection),
                        ("resolution", args.resolution), ("fence", args.fence), ("keep_out", args.keep_out)):
        if value is not None:
            options[name] = value
    if args.geo_origin is not None:
        options["geo_origin"] = list(args.geo_origin)
    if args.normalize:
        options["normalize"] = True
    grid = load_scoremap(args.scoremap, **options)
    area = load_area(args.fence, args.keep_out) if (args.fence or args.keep_out) else None
    return grid, area


def plan_paths(grid: Any, args: argparse.Namespace) -> list[np.ndarray]:
    """The fleet's cell paths, planned through ``experiments.methods.run_method`` (as run_experiments does)."""
    from ..experiments.methods import resolve, run_method
    from ..experiments.runner import Trial

    starts = resolve(grid, args.starts, args.boats, np.random.default_rng([args.seed, 1]))
    trial = Trial(
        group=(), grid_key=str(args.scoremap), method=args.method, n_boats=args.boats, horizon=args.horizon,
        start=args.starts, trial=0, seed=args.seed, start_seed=args.seed, comm_range=args.comm_range,
        comm_period=args.comm_period, gamma=args.gamma, theta=args.theta,
    )
    return run_method(grid, trial, starts)["paths"]


def waypoints_of(grid: Any, path: np.ndarray, args: argparse.Namespace) -> np.ndarray:
    """Map-frame waypoints of one cell path: cell centres (waits dropped) or the smoothed polyline."""
    from ..core.baselines.smoothing import smooth_path
    from ..core.exports import cell_centres

    if args.smooth:
        return smooth_path(grid, path, window=args.smooth_window, polyorder=args.smooth_polyorder,
                           max_waypoints=args.max_waypoints)
    cells = np.asarray(path).reshape(-1, 2)
    keep = np.ones(len(cells), bool)
    keep[1:] = np.any(cells[1:] != cells[:-1], axis=1)
    return cell_centres(grid, cells[keep])


def run(args: argparse.Namespace) -> list[Path]:
    from ..core.exports import to_lat_lon, write_exports, write_missions
    from ..core.metrics import evaluate_paths

    if args.boats < 1 or args.horizon < 0:
        raise ValueError(f"--boats must be >= 1 and --horizon >= 0, got {args.boats} and {args.horizon}")
    grid, area = _load(args)
    if grid.geo_origin is None:
        raise ValueError(f"{args.scoremap}: the scoremap has no geo_origin; give --geo-origin LAT LON")
    extra: list[Path] = []
    if args.fleet_sizes is not None:
        extra, args.boats = fleet_sizes(grid, args)
    paths = plan_paths(grid, args)
    names = [f"boat{i}" for i in range(len(paths))]
    waypoints = {n: waypoints_of(grid, p, args) for n, p in zip(names, paths, strict=True)}
    out = Path(args.out)
    files = write_missions(waypoints, grid, out, area=area, cruise_speed=args.cruise_speed)
    report = {"boats": [{"name": n, "index": i, "visited": p.tolist()} for i, (n, p) in enumerate(zip(names, paths, strict=True))]}
    files += write_exports(report, grid, out, paths=waypoints)
    m = evaluate_paths(grid, paths, args.gamma)
    summary = {
        "scoremap": str(args.scoremap), "method": args.method, "seed": args.seed, "horizon": args.horizon,
        "smoothed": bool(args.smooth), "grid": {"shape": list(grid.shape), "resolution": grid.resolution,
                                                 "origin": list(grid.origin), "geo_origin": list(grid.geo_origin)},
        "discounted_reward": m["discounted_reward"], "total_reward": m["total_reward"], "overlap": m["overlap"],
        "boats": [{"name": n, "cells": p.tolist(), "waypoints_xy": waypoints[n].tolist(),
                   "waypoints_latlon": to_lat_lon(grid, waypoints[n]).tolist()} for n, p in zip(names, paths, strict=True)],
    }
    (out / "plan.json").write_text(json.dumps(summary, indent=1) + "\n")
    from ..experiments.plots import map_figure, save_map

    lines = [(f"{n} ({len(waypoints[n])} waypoints)", waypoints[n]) for n in names]
    figure = save_map(map_figure(grid, lines, f"{args.method} plan: prior-score reward {m['discounted_reward']:.2f}"),
                      out / "paths.png")
    return extra + files + [out / "plan.json", figure]


def fleet_sizes(grid: Any, args: argparse.Namespace) -> tuple[list[Path], int]:
    """The fleet-size sweep on the loaded field (``experiments.suites.fleet_size``): its files, and the knee,
    the fleet the plan is then made for."""
    import os

    from ..experiments.suites import Options, fleet_size_on

    opts = Options(
        out=Path(args.out) / "fleet_size", seed=args.seed, workers=args.workers or os.cpu_count(), trials=args.trials,
        horizon=args.horizon, comm_range=args.comm_range, comm_period=args.comm_period, gamma=args.gamma,
        theta=args.theta, starts=[args.starts], methods=[args.method], progress=False, ray=args.ray,
        fleet_sizes=args.fleet_sizes, knee_share=args.knee_share, knee_metric=args.knee_metric,
        endurance_h=args.endurance_h, cruise_speed=args.cruise_speed, argv={"argv": sys.argv[1:]},
    )
    summary = fleet_size_on(opts, {"scoremap": grid})
    block = summary["fields"]["scoremap"]
    if args.endurance_h is not None:
        args.horizon = block["horizon"]
    print(f"{PROG}: fleet sizes {summary['fleet_sizes'][0]}..{summary['fleet_sizes'][-1]}: knee K = {block['knee']} "
          f"({summary['knee_rule']}{'' if block['knee_reached'] else '; not reached: every boat added more'}); "
          f"planning for {block['knee']} boats", file=sys.stderr)
    return [opts.out / "fleet_size.json", Path(summary["figures"]["scoremap"])], int(block["knee"])


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from ..core.areas import AreaError
    from ..core.baselines import BaselineError
    from ..core.exports import ExportError
    from ..core.grid import GridError
    from ..core.missionfiles import MissionFileError
    from ..core.policy import ThetaError
    from ..core.team import TeamError
    from ..experiments.runner import ExperimentError

    try:
        files = run(args)
    except (GridError, AreaError, BaselineError, ExportError, MissionFileError, ThetaError, TeamError, ExperimentError,
            ValueError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{PROG}: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    for f in files:
        print(f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
