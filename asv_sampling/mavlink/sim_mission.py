"""The boat simulator's mission: ArduPilot's side of the MAVLink mission protocol, and AUTO's current item.

Why a module of its own: it is the independent model of ArduPilot's GCS_MAVLink mission handling that the
ground-station uploader (``mavlink.mission``) is tested against, and it keeps ``boat_sim`` edits to a few
hook lines. Behaviour taken from ArduPilot's MissionItemProtocol / AP_Mission:

* upload: MISSION_COUNT -> MISSION_REQUEST_INT(0), MISSION_ITEM_INT(seq) -> the next request, the last item
  -> MISSION_ACK(ACCEPTED). A request is re-sent after ``request_timeout_s`` (autopilot time) without the item,
  and the upload is abandoned (MISSION_ACK OPERATION_CANCELLED) after ``upload_timeout_s``. An item out of
  sequence is answered by re-requesting the expected one (ArduPilot ignores it); a repeated item is re-acked.
  Errors end the upload with MISSION_ACK: NO_SPACE (count > ``max_items``, with ArduPilot's STATUSTEXT "Only N
  items are supported"; the vehicle keeps ``max_items`` at 0 until its storage is initialised, as AP_Mission's
  ``_commands_max`` is 0 before ``AP_Mission::init()`` at the end of Rover's boot; the fence store takes a count
  while booting but its MISSION_REQUEST, a deferred message, goes out only after the boot: ``requests_held``),
  UNSUPPORTED_FRAME,
  UNSUPPORTED (a command this model does not fly), INVALID_PARAM5_X / INVALID_PARAM6_Y (lat/lon out of range).
* item 0 is home (ArduPilot overwrites it), the mission proper starts at seq 1; download
  (MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT -> MISSION_ITEM_INT), MISSION_CLEAR_ALL and
  MISSION_SET_CURRENT are answered too.
* the geofence (mission_type FENCE) is a second store with the same protocol: polygon vertices and circles
  (MAV_CMD_NAV_FENCE_*), no home item; it is stored, not enforced.
* AUTO: the current item is the goal; on arrival MISSION_ITEM_REACHED(seq) and MISSION_CURRENT(next); after
  the last item "Mission Complete" and the boat stops (``complete``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_FENCE = 0, 1
FLYABLE = {mavlink2.MAV_CMD_NAV_WAYPOINT}
FENCE_COMMANDS = {mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                  mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}
FRAMES = {mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink2.MAV_FRAME_GLOBAL_INT,
          mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


@dataclass(frozen=True)
class StoredItem:
    seq: int
    frame: int
    command: int
    lat: float
    lon: float
    alt: float
    params: tuple[float, float, float, float]
    autocontinue: int


class SimMission:
    """Mission store and upload state machine; ``send`` writes one encoded message to the ground station.

    One instance per mission type: ``mission_type`` 0 (the mission, item 0 = home, ``commands`` = what AUTO
    flies) or 1 (the fence, ``commands`` = FENCE_COMMANDS, ``home_item=False``).
    """

    def __init__(self, mav: mavlink2.MAVLink, send: Callable[[object], None], statustext: Callable[[int, str], None],
                 *, max_items: int = 700, request_timeout_s: float = 1.0, upload_timeout_s: float = 8.0,
                 mission_type: int = MAV_MISSION_TYPE_MISSION, commands: set[int] = FLYABLE,
                 home_item: bool = True) -> None:
        self.mav = mav
        self.mission_type = mission_type
        self.commands = commands
        self.home_item = home_item
        self._send = send
        self._text = statustext
        self.max_items = max_items
        self.request_timeout_s = request_timeout_s
        self.upload_timeout_s = upload_timeout_s
        self.items: list[StoredItem] = []  # index = seq; items[0] = home
        self.current = 1
        self.complete = False
        self.reached: list[int] = []
        self._rx: list[StoredItem] | None = None
        self._rx_count = 0
        self._rx_peer = (0, 0)
        self._rx_requested_at = 0.0
        self._rx_started_at = 0.0
        self.uploads = 0
        self.requests_sent = 0
        self.refused_no_space = 0  # MISSION_COUNTs answered NO_SPACE
        self.requests_held = False  # True: MISSION_REQUESTs wait (ArduPilot defers them until its boot ends)

    # ----- protocol ----------------------------------------------------------------------------------
    def _ack(self, result: int, peer: tuple[int, int]) -> None:
        self._send(self.mav.mission_ack_encode(peer[0], peer[1], result, self.mission_type))

    def _request(self, seq: int, t: float) -> None:
        self._rx_requested_at = t
        if self.requests_held:
            return  # a deferred message while the vehicle initialises: asked again (``tick``) once it is up
        self.requests_sent += 1
        self._send(self.mav.mission_request_int_encode(self._rx_peer[0], self._rx_peer[1], seq, self.mission_type))

    def handle(self, msg: object, t: float) -> bool:
        """Take a MISSION_* message of this store's mission type (True if taken); ``t`` is autopilot time."""
        mtype = msg.get_type()  # type: ignore[attr-defined]
        if not mtype.startswith("MISSION_") or getattr(msg, "mission_type", 0) != self.mission_type:
            return False
        peer = (msg.get_srcSystem(), msg.get_srcComponent())  # type: ignore[attr-defined]
        if mtype == "MISSION_COUNT":
            if msg.count > self.max_items:  # type: ignore[attr-defined]
                self._ack(mavlink2.MAV_MISSION_NO_SPACE, peer)  # the ACK first, then the text, as ArduPilot
                self._text(mavlink2.MAV_SEVERITY_WARNING, f"Only {self.max_items} items are supported")
                self.refused_no_space += 1
                return True
            self._rx, self._rx_count, self._rx_peer, self._rx_started_at = [], int(msg.count), peer, t  # type: ignore[attr-defined]
            if self._rx_count == 0:
                self._finish_upload(peer)
            else:
                self._request(0, t)
        elif mtype == "MISSION_ITEM_INT":
            self._on_item(msg, peer, t)
        elif mtype == "MISSION_REQUEST_LIST":
            self._send(self.mav.mission_count_encode(peer[0], peer[1], len(self.items), self.mission_type))
        elif mtype in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(msg.seq)  # type: ignore[attr-defined]
            if 0 <= seq < len(self.items):
                it = self.items[seq]
                self._send(self.mav.mission_item_int_encode(
                    peer[0], peer[1], seq, it.frame, it.command, int(seq == self.current), it.autocontinue,
                    *it.params, int(round(it.lat * 1e7)), int(round(it.lon * 1e7)), it.alt, self.mission_type))
            else:
                self._ack(mavlink2.MAV_MISSION_INVALID_SEQUENCE, peer)
        elif mtype == "MISSION_CLEAR_ALL":
            self.items, self.current, self.complete, self.reached = [], 1, False, []
            self._ack(mavlink2.MAV_MISSION_ACCEPTED, peer)
        elif mtype == "MISSION_SET_CURRENT":
            seq = int(msg.seq)  # type: ignore[attr-defined]
            if 0 < seq < len(self.items):
                self.current, self.complete = seq, False
                self._send(self.mav.mission_current_encode(seq))
        return True

    def _on_item(self, msg: object, peer: tuple[int, int], t: float) -> None:
        seq = int(msg.seq)  # type: ignore[attr-defined]
        if self._rx is None:
            if 0 < len(self.items) == seq + 1:
                self._ack(mavlink2.MAV_MISSION_ACCEPTED, peer)  # the GCS missed our final ACK: repeat it
            return
        want = len(self._rx)
        if seq != want:
            self._request(want, t)  # out of order (a late duplicate): ask again for the one we need
            return
        lat, lon = msg.x / 1e7, msg.y / 1e7  # type: ignore[attr-defined]
        error = None
        if msg.frame not in FRAMES:  # type: ignore[attr-defined]
            error = mavlink2.MAV_MISSION_UNSUPPORTED_FRAME
        elif (seq > 0 or not self.home_item) and msg.command not in self.commands:  # type: ignore[attr-defined]
            error = mavlink2.MAV_MISSION_UNSUPPORTED
        elif not -90.0 <= lat <= 90.0:
            error = mavlink2.MAV_MISSION_INVALID_PARAM5_X
        elif not -180.0 <= lon <= 180.0:
            error = mavlink2.MAV_MISSION_INVALID_PARAM6_Y
        if error is not None:
            self._rx = None
            self._ack(error, peer)
            return
        self._rx.append(StoredItem(seq, msg.frame, msg.command, lat, lon, float(msg.z),  # type: ignore[attr-defined]
                                   (msg.param1, msg.param2, msg.param3, msg.param4), msg.autocontinue))  # type: ignore[attr-defined]
        if len(self._rx) == self._rx_count:
            self._finish_upload(peer)
        else:
            self._request(len(self._rx), t)

    def _finish_upload(self, peer: tuple[int, int]) -> None:
        self.items = self._rx or []
        self._rx = None
        self.current, self.complete, self.reached = 1, False, []
        self.uploads += 1
        self._ack(mavlink2.MAV_MISSION_ACCEPTED, peer)

    def tick(self, t: float) -> None:
        """Re-send a lost request; give up a stalled upload (autopilot time)."""
        if self._rx is None:
            return
        if t - self._rx_started_at > self.upload_timeout_s:
            self._rx = None
            self._ack(mavlink2.MAV_MISSION_OPERATION_CANCELLED, self._rx_peer)
        elif t - self._rx_requested_at > self.request_timeout_s:
            self._request(len(self._rx), t)

    # ----- AUTO ----------------------------------------------------------------------------------------
    @property
    def has_mission(self) -> bool:
        return len(self.items) > 1

    def goal(self) -> tuple[float, float] | None:
        """The current navigation item's (lat, lon), None when done or empty."""
        if self.complete or not 0 < self.current < len(self.items):
            return None
        it = self.items[self.current]
        return (it.lat, it.lon)

    def arrived(self) -> None:
        """The boat reached the current item: move on (or complete the mission), then report it.

        State first, messages after: a ground station that hears MISSION_ITEM_REACHED sees the new state.
        """
        seq = self.current
        self.reached.append(seq)
        if seq + 1 < len(self.items):
            self.current = seq + 1
        else:
            self.complete = True
        self._send(self.mav.mission_item_reached_encode(seq))
        if self.complete:
            self._text(mavlink2.MAV_SEVERITY_INFO, "Mission Complete")
        else:
            self._send(self.mav.mission_current_encode(self.current))
