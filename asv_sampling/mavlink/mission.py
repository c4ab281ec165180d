"""Mission upload over the MAVLink mission protocol, and following an AUTO mission, without ROS.

Why: an offline plan (``plan_survey``) must reach a boat the way a ground station sends it, so the boat flies it
in AUTO even if the planning computer's link drops. The protocol (mavlink.io/en/services/mission.html):

    GCS  MISSION_COUNT(n)            -> vehicle
    GCS  <- MISSION_REQUEST_INT(seq) (legacy MISSION_REQUEST is answered too)
    GCS  MISSION_ITEM_INT(seq)       -> ...  for seq = 0 .. n-1, in the order the vehicle asks
    GCS  <- MISSION_ACK(type)        ACCEPTED ends it; any other type is an error naming the MAV_MISSION_RESULT

Retries: MISSION_COUNT is re-sent when no request comes within ``item_timeout_s``, the last item is re-sent
when the final ACK does not come; after ``retries`` silent periods in a row the upload fails with the stage it
stalled at.

A vehicle that is still booting cannot take a mission: ArduPilot's AP_Mission sizes its storage in
``AP_Mission::init()``, which Rover runs at the end of its boot (after the barometer and INS calibrations, just
before leaving INITIALISING); until then ``max_items()`` is 0 and every MISSION_COUNT is answered MISSION_ACK
NO_SPACE with "Only 0 items are supported" (GCS_MAVLink/MissionItemProtocol.cpp). Real SITL's first connection
starts its boot, so an ``upload_mission`` right after starting SITL met exactly that. So an upload waits, within
``boot_timeout_s`` of its start (default ``BOOT_TIMEOUT_S``), until the vehicle has booted (its mode is believed:
``vehicle``'s boot rule), and retries a NO_SPACE answer before any item every ``BOOT_RETRY_S`` while the vehicle
is still initialising or says it supports 0 items; when that time runs out the error names what the vehicle
said. A NO_SPACE from a booted vehicle (a mission longer than its storage) fails at once. Item 0 is home (ArduPilot overwrites it with its own); the survey waypoints are items 1..n.
The autopilot's geofence goes up the same way with ``mission_type`` FENCE (:func:`fence_items`: the survey
area's polygons as MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION, circles as _CIRCLE_*), so the boat
itself keeps to the area the grid was cut to even when the planner's link is down.
Progress in AUTO comes from MISSION_ITEM_REACHED and MISSION_CURRENT (:class:`MissionLink` records both).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from .errors import MavlinkError
from .protocol import mavlink

LOG = logging.getLogger("asv_sampling.mavlink")

MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_FENCE = 0, 1
BOOT_TIMEOUT_S = 60.0  # wall s an upload waits for a vehicle still initialising (SITL at speedup 1 needs a few)
BOOT_RETRY_S = 1.0  # wall s between MISSION_COUNTs answered NO_SPACE while the vehicle initialises
NO_STORAGE_YET = "Only 0 items are supported"  # ArduPilot's text with that NO_SPACE: AP_Mission not initialised


class MissionUploadError(MavlinkError):
    """The vehicle refused or never finished a mission upload; the message says which item and why."""


class _StillBooting(MissionUploadError):
    """MISSION_ACK NO_SPACE before any item from a vehicle that is still initialising: worth asking again."""


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT; ``lat``/``lon`` degrees (sent as degE7), ``alt`` metres in ``frame``."""

    command: int
    lat: float
    lon: float
    alt: float = 0.0
    frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    autocontinue: int = 1


def result_name(result: int) -> str:
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else str(result)


def waypoint_items(waypoints: Sequence[tuple[float, float]], home: tuple[float, float] | None = None) -> list[MissionItem]:
    """Item 0 = home (default: the first waypoint), then one MAV_CMD_NAV_WAYPOINT per (lat, lon)."""
    if not waypoints:
        raise MissionUploadError("a mission needs at least one waypoint")
    for i, (lat, lon) in enumerate(waypoints):
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise MissionUploadError(f"waypoint {i} = ({lat}, {lon}) is not (lat, lon) degrees")
    h = home if home is not None else waypoints[0]
    items = [MissionItem(mavlink.MAV_CMD_NAV_WAYPOINT, h[0], h[1], frame=mavlink.MAV_FRAME_GLOBAL)]
    items += [MissionItem(mavlink.MAV_CMD_NAV_WAYPOINT, lat, lon) for lat, lon in waypoints]
    return items


def fence_items(area: Any) -> list[MissionItem]:
    """A ``core.areas.SurveyArea`` as fence items: each polygon's vertices (param1 = vertex count), then circles."""
    items: list[MissionItem] = []
    frame = mavlink.MAV_FRAME_GLOBAL
    for rings, cmd in ((area.fence_rings(), mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION),
                       (area.keep_out_rings(), mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)):
        for ring in rings:
            items += [MissionItem(cmd, lat, lon, frame=frame, params=(float(len(ring)), 0.0, 0.0, 0.0)) for lat, lon in ring]
    for lat, lon, radius, inclusion in area.circles:
        cmd = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if inclusion else mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        items.append(MissionItem(cmd, lat, lon, frame=frame, params=(float(radius), 0.0, 0.0, 0.0)))
    if not items:
        raise MissionUploadError(f"{area.source}: the survey area has no fence or keep-out polygon to upload")
    return items


class MissionLink:
    """The mission side of one :class:`~asv_sampling.mavlink.client.MavlinkClient` (``client.mission()``).

    It listens to the client's messages (its I/O thread) and sends through the client's link, so it needs no
    socket of its own. ``reached`` lists MISSION_ITEM_REACHED seqs in arrival order; ``current`` the last
    MISSION_CURRENT.
    """

    def __init__(self, client: Any) -> None:
        self.client = client
        self._cond = threading.Condition()
        self._requests: list[tuple[float, int]] = []  # (stamp, seq) of MISSION_REQUEST(_INT)
        self._ack: tuple[float, int] | None = None
        self._type = MAV_MISSION_TYPE_MISSION  # the mission type being uploaded
        self._texts: list[tuple[float, str]] = []  # (stamp, text) of the vehicle's last STATUSTEXTs
        self.reached: list[int] = []
        self.current: int | None = None
        client.add_listener(self._on_message)

    # ----- from the client's I/O thread ----------------------------------------------------------------
    def _on_message(self, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            with self._cond:
                self._texts.append((time.monotonic(), text))
                del self._texts[:-20]
                self._cond.notify_all()
            return
        if not mtype.startswith("MISSION_"):
            return
        with self._cond:
            if mtype in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                if getattr(msg, "mission_type", 0) == self._type:
                    self._requests.append((time.monotonic(), int(msg.seq)))
            elif mtype == "MISSION_ACK":
                if getattr(msg, "mission_type", 0) == self._type:
                    self._ack = (time.monotonic(), int(msg.type))
            elif mtype == "MISSION_ITEM_REACHED":
                self.reached.append(int(msg.seq))
            elif mtype == "MISSION_CURRENT":
                self.current = int(msg.seq)
            else:
                return
            self._cond.notify_all()

    # ----- sending -------------------------------------------------------------------------------------
    def _target(self) -> tuple[int, int]:
        return self.client.cfg.target_system, self.client.cfg.target_component

    def _send(self, fn_name: str, *args: Any) -> None:
        if not self.client.send_message(fn_name, *args):
            raise MissionUploadError(f"could not write to {self.client.cfg.connection}")

    def _send_item(self, seq: int, item: MissionItem) -> None:
        ts, tc = self._target()
        self._send("mission_item_int_send", ts, tc, seq, item.frame, item.command, 0, item.autocontinue,
                   *item.params, int(round(item.lat * 1e7)), int(round(item.lon * 1e7)), float(item.alt),
                   self._type)

    def upload(self, items: Sequence[MissionItem], *, item_timeout_s: float = 1.5, retries: int = 5,
               timeout_s: float = 120.0, mission_type: int = MAV_MISSION_TYPE_MISSION,
               boot_timeout_s: float = BOOT_TIMEOUT_S) -> None:
        """Upload ``items`` (seq = index); returns on MISSION_ACK ACCEPTED, raises MissionUploadError otherwise.

        ``mission_type`` FENCE uploads the autopilot's geofence (:func:`fence_items`) instead of the mission.
        A vehicle still initialising is waited for, and its NO_SPACE answers retried, for up to
        ``boot_timeout_s`` from the call (module docstring); ``timeout_s`` bounds each upload attempt.
        """
        if not items:
            raise MissionUploadError("nothing to upload (an empty mission)")
        if not (boot_timeout_s >= 0):
            raise ValueError(f"boot_timeout_s must be >= 0, got {boot_timeout_s!r}")
        t_call = time.monotonic()
        boot_deadline = t_call + boot_timeout_s
        self._wait_booted(boot_deadline, boot_timeout_s)
        refusals = 0
        while True:
            try:
                self._upload_once(items, item_timeout_s, retries, timeout_s, mission_type)
                if refusals:
                    LOG.info("mission upload accepted after %d NO_SPACE answers while the vehicle initialised "
                             "(%.1f s)", refusals, time.monotonic() - t_call)
                return
            except _StillBooting as exc:
                refusals += 1
                now = time.monotonic()
                if now + BOOT_RETRY_S > boot_deadline:
                    raise MissionUploadError(
                        f"vehicle refused the mission upload before any item: MISSION_ACK MAV_MISSION_NO_SPACE "
                        f"{refusals} times in {now - t_call:.1f} s while it was still initialising "
                        f"(boot_timeout_s {boot_timeout_s:g})", exc.statustexts) from None
                if refusals == 1:
                    LOG.info("vehicle %d cannot take a mission yet (MISSION_ACK NO_SPACE while initialising): "
                             "asking again every %g s for up to %g s", self.client.cfg.target_system, BOOT_RETRY_S,
                             boot_deadline - t_call)
                time.sleep(BOOT_RETRY_S)

    def _booting(self, since: float) -> bool:
        """After a NO_SPACE: the vehicle is still initialising (no believed mode yet), or it says it supports 0
        items (ArduPilot sends that text just after the ACK: it is waited for, briefly)."""
        if self.client.state().mode is None:
            return True
        deadline = time.monotonic() + 0.5
        with self._cond:
            while not any(NO_STORAGE_YET in t for stamp, t in self._texts if stamp >= since):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def _wait_booted(self, deadline: float, boot_timeout_s: float) -> None:
        """Block until the vehicle's link is up and its mode believed (booted), or raise at ``deadline``."""
        said = False
        while True:
            st = self.client.state()
            if st.link_up and st.mode is not None:
                return
            now = time.monotonic()
            if now >= deadline:
                why = "the link is down" if not st.link_up else "its heartbeat still says INITIALISING"
                raise MissionUploadError(f"no mission upload to {self.client.cfg.connection}: the vehicle has not "
                                         f"booted after {boot_timeout_s:g} s ({why})",
                                         self.client.statustexts()[-3:])
            if not said:
                said = True
                LOG.info("vehicle %d still initialising: the mission upload waits for its boot (up to %g s)",
                         self.client.cfg.target_system, boot_timeout_s)
            time.sleep(min(0.05, deadline - now))

    def _upload_once(self, items: Sequence[MissionItem], item_timeout_s: float, retries: int, timeout_s: float,
                     mission_type: int) -> None:
        """One MISSION_COUNT .. MISSION_ACK exchange (see :meth:`upload`)."""
        n = len(items)
        ts, tc = self._target()
        with self._cond:
            self._requests.clear()
            self._ack = None
            self._type = mission_type
            if mission_type == MAV_MISSION_TYPE_MISSION:
                self.reached.clear()
        t0 = time.monotonic()
        deadline = t0 + timeout_s
        self._send("mission_count_send", ts, tc, n, mission_type)
        last_sent: int | None = None  # seq of the last item sent (None: only MISSION_COUNT so far)
        silent = 0
        with self._cond:
            while True:
                if self._ack is not None and self._ack[0] >= t0:
                    result = self._ack[1]
                    if result == mavlink.MAV_MISSION_ACCEPTED and last_sent == n - 1:
                        return
                    if result != mavlink.MAV_MISSION_ACCEPTED:
                        at = "before any item" if last_sent is None else f"after item {last_sent} of {n}"
                        booting = (last_sent is None and result == mavlink.MAV_MISSION_NO_SPACE
                                   and self._booting(t0))
                        raise (_StillBooting if booting else MissionUploadError)(
                            f"vehicle refused the mission upload {at}: MISSION_ACK {result_name(result)}",
                            self.client.statustexts()[-3:],
                        )
                    self._ack = None  # an ACCEPTED for an earlier upload: ignore it
                if self._requests:
                    _, seq = self._requests.pop(0)
                    if not 0 <= seq < n:
                        raise MissionUploadError(f"vehicle asked for item {seq}, the mission has {n} (0..{n - 1})")
                    self._cond.release()
                    try:
                        self._send_item(seq, items[seq])
                    finally:
                        self._cond.acquire()
                    last_sent = seq
                    silent = 0
                    continue
                now = time.monotonic()
                if now >= deadline:
                    raise MissionUploadError(f"mission upload of {n} items not finished after {timeout_s:g} s")
                if not self._cond.wait(min(item_timeout_s, deadline - now)):
                    silent += 1
                    if silent > retries:
                        stage = ("no MISSION_REQUEST for item 0 after MISSION_COUNT" if last_sent is None
                                 else f"no reply after item {last_sent} of {n}")
                        raise MissionUploadError(
                            f"mission upload failed: {stage} ({retries} retries of {item_timeout_s:g} s)",
                            self.client.statustexts()[-3:],
                        )
                    self._cond.release()
                    try:
                        if last_sent is None:
                            self._send("mission_count_send", ts, tc, n, mission_type)
                        else:
                            self._send_item(last_sent, items[last_sent])
                    finally:
                        self._cond.acquire()

    def start(self, *, arm: bool = True, timeout_s: float = 5.0) -> None:
        """Fly the uploaded mission: from item 1, AUTO mode, armed."""
        ts, tc = self._target()
        self._send("mission_set_current_send", ts, tc, 1)
        self.client.set_mode("AUTO", timeout_s=timeout_s)
        if arm:
            self.client.arm(timeout_s=timeout_s)

    def wait_reached(self, seq: int, timeout_s: float) -> list[int]:
        """Block until MISSION_ITEM_REACHED(seq) has come; returns the reached list so far."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while seq not in self.reached:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise MissionUploadError(f"item {seq} not reached within {timeout_s:g} s (reached {self.reached})")
                self._cond.wait(min(left, 0.2))
            return list(self.reached)


def upload_waypoints(client: Any, waypoints: Sequence[tuple[float, float]], home: tuple[float, float] | None = None,
                     **kw: Any) -> MissionLink:
    """Upload a survey's (lat, lon) waypoints as a mission (item 0 = home) and return the client's MissionLink."""
    return client.upload_mission(waypoints, home, **kw)
