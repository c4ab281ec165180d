"""upload_mission: send a boat's planned survey (a WPL ``.waypoints`` or QGC ``.plan`` file) to its autopilot.

    upload_mission boat0.waypoints --connection udp:0.0.0.0:14550 [--fence AREA] [--start] [--wait]

Over the MAVLink mission protocol (``mavlink.mission``), no ROS; a vehicle still initialising (a SITL just
started) is waited for, up to ``--boot-timeout`` s. ``--start`` then switches the boat to AUTO and
arms it (after waiting for GPS/EKF readiness); ``--fence`` first uploads the autopilot's geofence
(mission type FENCE) from a GeoJSON/KML/``.plan`` area, e.g. the ``.plan`` itself; ``--wait`` follows MISSION_ITEM_REACHED to the last waypoint.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

PROG = "upload_mission"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Upload a survey mission (.waypoints WPL 110 or QGC .plan) "
                                "to an ArduPilot boat over MAVLink, optionally start it in AUTO.")
    p.add_argument("mission", help="mission file: .waypoints (WPL 110) or .plan (QGroundControl)")
    p.add_argument("--connection", required=True, help="MAVLink connection string, e.g. udp:0.0.0.0:14550, tcp:host:5760")
    p.add_argument("--fence", metavar="AREA", help="also upload this survey area as the autopilot's geofence "
                   "(GeoJSON, KML or a .plan's geoFence)")
    p.add_argument("--start", action="store_true", help="after the upload: wait until ready, AUTO, arm")
    p.add_argument("--wait", action="store_true", help="with --start: block until the last waypoint is reached")
    p.add_argument("--timeout", type=float, default=3600.0, help="seconds to wait for the mission (%(default)s)")
    p.add_argument("--boot-timeout", type=float, default=60.0,  # mavlink.mission.BOOT_TIMEOUT_S
                   help="seconds to wait for a vehicle that is still initialising: ArduPilot refuses uploads "
                   "(MISSION_ACK NO_SPACE) until its mission storage is up at the end of its boot (%(default)s)")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key file")
    return p


def read_mission(path: str) -> tuple[tuple[float, float] | None, list[tuple[float, float]]]:
    """(home, waypoints) of a ``.waypoints`` or ``.plan`` file."""
    from ..core.missionfiles import MissionFileError, read_plan, read_wpl

    suffix = Path(path).suffix.lower()
    if suffix == ".plan":
        plan = read_plan(path)
        return plan.home, plan.waypoints
    if suffix in (".waypoints", ".txt", ".wpl"):
        return read_wpl(path)
    raise MissionFileError(f"{path}: mission file must be .waypoints (WPL 110) or .plan, got {suffix or 'no extension'!r}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from ..core.areas import AreaError, load_area
    from ..core.missionfiles import MissionFileError
    from ..mavlink.client import MavlinkClient, MavlinkError
    from ..mavlink.mission import MAV_MISSION_TYPE_FENCE, fence_items, upload_waypoints

    try:
        home, waypoints = read_mission(args.mission)
        fence = fence_items(load_area(args.fence)) if args.fence else None
        if not waypoints:
            raise MissionFileError(f"{args.mission}: holds no MAV_CMD_NAV_WAYPOINT item")
        overrides = {"signing_key_file": args.signing_key} if args.signing_key else {}
        client = MavlinkClient(args.connection, **overrides)
    except (AreaError, MissionFileError, ValueError, MavlinkError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    try:
        client.connect(30.0)
        if client.state().mode is None:
            print(f"{PROG}: the vehicle is still initialising: the upload waits up to {args.boot_timeout:g} s for it")
        link = upload_waypoints(client, waypoints, home, boot_timeout_s=args.boot_timeout)
        if fence is not None:
            link.upload(fence, mission_type=MAV_MISSION_TYPE_FENCE, boot_timeout_s=args.boot_timeout)
            print(f"{PROG}: uploaded the geofence ({len(fence)} items) from {args.fence}")
        print(f"{PROG}: uploaded {len(waypoints)} waypoints (+ home) to {args.connection}")
        if args.start:
            client.wait_ready(120.0)
            link.start()
            print(f"{PROG}: AUTO, armed")
            if args.wait:
                link.wait_reached(len(waypoints), args.timeout)
                print(f"{PROG}: reached waypoint {len(waypoints)} of {len(waypoints)}")
    except MavlinkError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        client.close(hold=not args.start)  # a started mission keeps flying in AUTO after we leave
    return 0


if __name__ == "__main__":
    sys.exit(main())
