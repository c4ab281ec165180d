"""mavlink_boat_sim: ArduPilot-Rover-like MAVLink boats on TCP ports, for tests and fleet_mission.

One process serves one boat (``--port``) or several (``--boats N --base-port P``: boat i on P + 10 i, like
SITL instances). Prints one line per boat, ``mavlink_boat_sim: boatI sysid S listening on tcp:HOST:PORT``,
once it listens, then runs until SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from typing import TYPE_CHECKING

from asv_sampling.core.geodesy import GeodesyError, enu_to_geodetic

if TYPE_CHECKING:  # pymavlink is imported only past --help
    from asv_sampling.mavlink.boat_sim import BoatSimConfig


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mavlink_boat_sim",
        description="Simulated ArduPilot Rover boat(s) speaking MAVLink 2 over TCP (like SITL on 5760 + 10*I).",
    )
    p.add_argument("--port", type=int, default=5760, help="TCP port of boat 0 (default 5760; 0 picks a free port)")
    p.add_argument("--base-port", type=int, default=None, help="with --boats: boat i listens on BASE + 10*i")
    p.add_argument("--boats", type=int, default=1, help="number of boats in this process (default 1)")
    p.add_argument("--name", default=None,
                   help="boat name in messages (fleet_mission passes the boat's own); with --boats N: NAME0.. "
                        "(default boat0, boat1, ...)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--udp-out", default=None, metavar="HOST:PORT", help="also send to a GCS over UDP (like --out)")
    p.add_argument("--speedup", type=float, default=1.0, help="autopilot time / wall time (default 1)")
    p.add_argument("--lat", type=float, default=43.7, help="start latitude of boat 0, degrees")
    p.add_argument("--lon", type=float, default=7.42, help="start longitude of boat 0, degrees")
    p.add_argument("--heading", type=float, default=0.0, help="start heading, degrees from north")
    p.add_argument("--spacing", type=float, default=20.0, help="with --boats: metres east between boats")
    p.add_argument("--sysid", type=int, default=1, help="SYSID_THISMAV of boat 0 (default 1)")
    p.add_argument("--sysid-step", type=int, default=0, help="with --boats: sysid increment per boat (default 0)")
    p.add_argument("--cruise-speed", type=float, default=2.0, help="CRUISE_SPEED m/s (default 2)")
    p.add_argument("--turn-rate", type=float, default=90.0, help="max turn rate deg/s (default 90)")
    p.add_argument("--accel", type=float, default=1.0, help="max acceleration m/s^2 (default 1)")
    p.add_argument("--wp-radius", type=float, default=2.0, help="WP_RADIUS m (default 2, Rover's default)")
    p.add_argument("--loit-radius", type=float, default=2.0, help="LOIT_RADIUS m (default 2, Rover's default)")
    p.add_argument("--guid-options", type=int, default=0,
                   help="GUID_OPTIONS bitmask (default 0; 64: S-curves, adds the 'past the finish line' arrival)")
    p.add_argument("--drift-speed", type=float, default=0.0,
                   help="wind + current pushing the boat, m/s (default 0); felt most in HOLD, motors off")
    p.add_argument("--drift-dir", type=float, default=90.0, help="direction the drift pushes towards, deg (default 90)")
    p.add_argument("--ready-time", type=float, default=10.0, help="autopilot s until EKF/home ready (SITL ~40)")
    p.add_argument("--gps-fix-time", type=float, default=None, help="autopilot s until 3D fix (default 0.6*ready)")
    p.add_argument("--mode-change-time", type=float, default=None, help="mode changes refused before (default 3)")
    p.add_argument("--init-time", type=float, default=None, help="INITIALISING phase, autopilot s (default 2)")
    p.add_argument("--mission-init-time", type=float, default=None,
                   help="mission uploads refused (MISSION_ACK NO_SPACE, 'Only 0 items are supported') before this "
                   "autopilot s, as ArduPilot before AP_Mission::init() (default: the end of INITIALISING)")
    p.add_argument("--no-junk", action="store_true", help="no plain-text junk on the port while initialising")
    p.add_argument("--no-flicker", action="store_true", help="no spurious early heartbeat")
    p.add_argument("--fs-gcs-enable", type=int, default=1, choices=(0, 1, 2), help="FS_GCS_ENABLE (default 1)")
    p.add_argument("--fs-gcs-timeout", type=float, default=None,
                   help="FS_GCS_TIMEOUT, autopilot s (default 5 x max(1, speedup): 5 s of wall-clock silence, so a "
                        "briefly starved ground station on a loaded test machine does not trip it at high speedup)")
    p.add_argument("--fs-action", type=int, default=2, choices=(0, 1, 2), help="FS_ACTION 0 none, 1 RTL, 2 Hold")
    p.add_argument("--sysid-mygcs", type=int, default=255, help="SYSID_MYGCS (default 255)")
    p.add_argument("--stream-hz", type=float, default=0.0, help="telemetry rate before any request (default 0)")
    p.add_argument("--tick-hz", type=float, default=50.0, help="wall-clock loop rate (default 50)")
    p.add_argument("--signing-key", default=None, metavar="FILE", help="require MAVLink 2 signing with this key")
    p.add_argument("--log-level", default="WARNING", help="python log level (default WARNING)")
    return p


def _configs(args: argparse.Namespace) -> list[tuple[BoatSimConfig, int]]:
    """One validated simulator config and TCP port per boat (SimConfigError / ValueError naming the option)."""
    from asv_sampling.mavlink.boat_sim import BoatSimConfig

    key = None
    if args.signing_key:
        from asv_sampling.mavlink.client import load_signing_key

        key = load_signing_key(args.signing_key)
    ready = args.ready_time
    mode_change = min(3.0, ready) if args.mode_change_time is None else args.mode_change_time
    init = min(2.0, mode_change) if args.init_time is None else args.init_time
    gps = 0.6 * ready if args.gps_fix_time is None else args.gps_fix_time
    if args.boats < 1:
        raise ValueError(f"--boats must be >= 1, got {args.boats}")
    fs_gcs_timeout = 5.0 * max(1.0, args.speedup) if args.fs_gcs_timeout is None else args.fs_gcs_timeout
    out = []
    for i in range(args.boats):
        lat, lon = enu_to_geodetic(i * args.spacing, 0.0, args.lat, args.lon) if i else (args.lat, args.lon)
        base = args.base_port if args.base_port is not None else args.port
        port = base + 10 * i if base != 0 else 0
        cfg = BoatSimConfig(
            lat=lat, lon=lon, heading_deg=args.heading, sysid=args.sysid + i * args.sysid_step, speedup=args.speedup,
            cruise_speed=args.cruise_speed, turn_rate_dps=args.turn_rate, accel_max=args.accel,
            wp_radius=args.wp_radius, loit_radius=args.loit_radius, guid_options=args.guid_options,
            drift_speed=args.drift_speed, drift_dir_deg=args.drift_dir, init_s=init, mode_change_s=mode_change, gps_fix_s=gps, ready_s=ready,
            mission_init_s=args.mission_init_time,
            junk=not args.no_junk, flicker=not args.no_flicker, fs_gcs_enable=args.fs_gcs_enable,
            fs_gcs_timeout=fs_gcs_timeout, fs_action=args.fs_action, sysid_mygcs=args.sysid_mygcs,
            default_stream_hz=args.stream_hz, tick_hz=args.tick_hz, signing_key=key,
        ).validate()
        out.append((cfg, port))
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=getattr(logging, str(args.log_level).upper(), logging.WARNING),
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    from asv_sampling.mavlink.boat_sim import BoatSimServer, SimConfigError
    from asv_sampling.mavlink.client import MavlinkError

    udp = None
    servers = []
    try:
        if args.udp_out:
            host, _, port = args.udp_out.rpartition(":")
            if not host or not port.isdigit():
                raise ValueError(f"--udp-out must be HOST:PORT, got {args.udp_out!r}")
            udp = (host, int(port))
        for i, (cfg, port) in enumerate(_configs(args)):
            srv = BoatSimServer(cfg, tcp_port=port, host=args.host, udp_out=udp if i == 0 else None)
            servers.append(srv)
            name = f"boat{i}" if args.name is None else args.name if args.boats == 1 else f"{args.name}{i}"
            print(f"mavlink_boat_sim: {name} sysid {cfg.sysid} listening on tcp:{args.host}:{srv.port}", flush=True)
    except (SimConfigError, GeodesyError, MavlinkError, ValueError) as e:
        for s in servers:
            s.stop()
        print(f"mavlink_boat_sim: error: {e}", file=sys.stderr)
        return 2
    done = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: done.set())
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    for s in servers:
        s.start()
    from asv_sampling.procs import parent_gone

    while not done.wait(0.5):
        if parent_gone():  # fleet_mission died without stopping us: do not serve an orphaned boat for ever
            print("mavlink_boat_sim: the process that started it is gone: stopping", file=sys.stderr, flush=True)
            break
    for s in servers:
        s.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
