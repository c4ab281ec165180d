"""fleet_report: merge the boats' own records into one mission report (no ROS, no shore needed).

    fleet_report DIR0 DIR1 ... --out OUT [--config FLEET.yaml] [--clock-tolerance S]

Each DIR is one boat's folder (``fleet_mission --config FLEET.yaml --boat N --out DIR``) or a whole
``fleet_mission --out DIR`` (every boat's journal in one ``journal/``). OUT gets what fleet_mission writes:
report.json, paths.png, rewards.png and, on a georeferenced field, samples.geojson, samples.csv, paths.geojson,
paths.kml — built by the same code (``fleet/report.py``) — and, where the boats measured values, the fleet's
posterior map (posterior_mean/std .tif and .png, ``fleet/posterior_outputs.py``). docs/REPORTS.md says what is read from where and how
the reward is credited when the boats were not in lock-step.

Exit codes: 0 every roster boat's records present and finished; 1 a report was written but boats are missing or
did not finish; 2 the records cannot be merged (the error names file, field and value).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

PROG = "fleet_report"


def build_parser() -> argparse.ArgumentParser:
    from ..fleet.report import CLOCK_TOLERANCE

    p = argparse.ArgumentParser(
        prog=PROG,
        description="Merge the boats' own records (journal/, status.jsonl, report_boat.json) into one mission "
                    "report: report.json, paths.png, rewards.png, GIS exports and the posterior map of the measured values, as "
                    "fleet_mission writes them.",
        epilog="A boat of the roster without records is reported as missing (exit code 1), never dropped.",
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="a boat's folder (or a whole fleet_mission --out folder)")
    p.add_argument("--out", required=True, metavar="OUT", help="output folder (must not hold a report.json yet)")
    p.add_argument("--config", metavar="FLEET.yaml",
                   help="the fleet file the boats carried (default: the folders' fleet.json); its identity must "
                        "match the journals' fleet_id")
    p.add_argument("--clock-tolerance", type=float, default=CLOCK_TOLERANCE, metavar="S",
                   help="seconds of the boats' clocks (their offsets) within which two boats' samples of a cell "
                        "count as simultaneous: those go by the sample-index rule; a rehearsal sped up by "
                        "time_scale multiplies it into mission seconds (default %(default)g)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from ..core.metrics import MetricsError
    from ..fleet.merge import MergeError, check_one_fleet, fleet_description, merge_report, read_records
    from ..fleet.model import FleetConfigError
    from ..fleet.placement import load_field, load_truth
    from ..fleet.posterior_outputs import fleet_posterior
    from ..fleet.report import summary_line, write_outputs

    def warn(line: str) -> None:
        print(f"{PROG}: {line}", file=sys.stderr)

    out = Path(args.out)
    try:
        if not args.clock_tolerance >= 0:
            raise MergeError(f"command line: field '--clock-tolerance': must be >= 0 seconds, got {args.clock_tolerance}")
        if (out / "report.json").exists():
            raise MergeError(f"--out {out}: already holds a report.json; choose a new folder")
        records = read_records(args.dirs, log=warn)
        fleet, fleet_id = fleet_description(list(dict.fromkeys(r.folder for r in records)), args.config)
        grid = load_field(fleet)
        check_one_fleet(records, fleet, grid, fleet_id)
        report = merge_report(fleet, grid, records, clock_tolerance=args.clock_tolerance)
        by_index = {r.index: r for r in records}
        statuses = [by_index[i].status if i in by_index else None for i in range(len(fleet.boats))]
        fleet_map = fleet_posterior(report, fleet, grid, load_truth(fleet, grid), statuses, log=warn)
        out.mkdir(parents=True, exist_ok=True)
        write_outputs(report, grid, out, log=warn, fleet_map=fleet_map)
    except (MergeError, FleetConfigError, MetricsError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{PROG}: error: {exc.filename or out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(summary_line(report, prog=PROG))
    print(f"{PROG}: report {out / 'report.json'}")
    for name, why in report["failures"].items():
        print(f"{PROG}: {name}: {why}", file=sys.stderr)
    return 0 if report["complete"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
