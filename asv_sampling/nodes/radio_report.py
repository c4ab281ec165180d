"""What the comms emulator shows of its radio: the ``/comms/stats`` content and the ``/fleet/markers`` picture.

Why apart from the node: both are pure functions of the radio model's state (``core.radio.RadioModel``: counters,
positions, liveness, range) and the boats' pose trails, so they are tested without a ROS graph; the node only
publishes them on its timers.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from ..core.radio import COUNTERS, RadioModel

TRAIL_STEP = 0.25  # metres a boat moves before its marker trail gets a new point
PALETTE = ((0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16), (0.58, 0.4, 0.74),
           (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5), (0.74, 0.74, 0.13), (0.09, 0.75, 0.81))
FORGOTTEN = (0.5, 0.5, 0.5)  # a boat not heard within the silence timeout


def radio_stats(radio: RadioModel, names: Iterable[str], t: float) -> dict:
    """The counters as published on /comms/stats: per boat, ``totals``, ``alive``, ``positions``, ``range_m``,
    ``time`` (``names``: the rostered boats, in roster order)."""
    boats = radio.counters
    positions = {n: list(xy) for n in names if (xy := radio.position(n)) is not None}
    return {
        "boats": boats,
        "totals": {k: int(sum(b[k] for b in boats.values())) for k in COUNTERS},
        "alive": radio.alive_boats(t),
        "positions": positions,
        "range_m": radio.settings.range,
        "time": t,
    }


def extend_trail(trail: list[tuple[float, float]], xy: tuple[float, float], length: int) -> None:
    """Add a pose to a boat's marker trail when it moved more than TRAIL_STEP; keep the last ``length`` points."""
    if not trail or math.hypot(trail[-1][0] - xy[0], trail[-1][1] - xy[1]) > TRAIL_STEP:
        trail.append(xy)
        del trail[: max(0, len(trail) - length)]


def fleet_markers(
    radio: RadioModel, trails: Mapping[str, list[tuple[float, float]]], t: float, stamp: Time, cell_size: float | None,
) -> MarkerArray:
    """A sphere per boat heard of (grey when forgotten), its pose trail (line strip) and, while it is alive and
    the range known and > 0, its communication disk (else a DELETE of the disk). ``trails``: per rostered boat,
    in roster order (the marker ids); ``cell_size``: the map's resolution (None before the first map)."""
    rng_m = radio.settings.range
    size = 2.0 if cell_size is None else max(0.5, 0.8 * cell_size)
    out = MarkerArray()
    for i, (name, trail) in enumerate(trails.items()):
        xy = radio.position(name)
        if xy is None:
            continue
        alive = radio.alive(name, t)
        hue = PALETTE[i % len(PALETTE)]
        boat = _marker("boats", i, Marker.SPHERE, stamp, xy)
        boat.scale.x = boat.scale.y = boat.scale.z = size
        boat.color.r, boat.color.g, boat.color.b = hue if alive else FORGOTTEN
        boat.color.a = 1.0
        boat.text = name
        line = _marker("paths", i, Marker.LINE_STRIP, stamp)
        line.scale.x = size * 0.2
        line.color.r, line.color.g, line.color.b = hue
        line.color.a = 0.9
        line.points = [Point(x=px, y=py, z=0.0) for px, py in trail]
        out.markers.extend([boat, line])
        if rng_m is not None and rng_m > 0 and alive:
            disk = _marker("comm", i, Marker.CYLINDER, stamp, xy)
            disk.scale.x = disk.scale.y = 2.0 * rng_m
            disk.scale.z = 0.05
            disk.color.r, disk.color.g, disk.color.b = hue
            disk.color.a = 0.12
            out.markers.append(disk)
        else:
            out.markers.append(Marker(ns="comm", id=i, action=Marker.DELETE))
    return out


def _marker(ns: str, i: int, kind: int, stamp: Time, xy: tuple[float, float] | None = None) -> Marker:
    m = Marker(ns=ns, id=i, type=kind, action=Marker.ADD)
    m.header.frame_id, m.header.stamp = "map", stamp
    if xy is not None:
        m.pose.position.x, m.pose.position.y = xy
    m.pose.orientation.w = 1.0
    return m
