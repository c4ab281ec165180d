"""One boat's planner-driven mission flown through its autopilot in GUIDED: the bridge's logic, without ROS.

Why here, in the MAVLink side: a planner's map-frame waypoints must reach an ArduPilot Rover as GUIDED targets
and its telemetry must come back as a map-frame pose and arrivals, whoever drives it: the ROS node
``mavlink_bridge`` (which only converts messages and parameters), a test over real sockets, or a boat's own
computer bringing itself up. So everything the bridge *decides* lives in :class:`GuidedMission`, one per boat,
free of ROS and of any fleet. In: map-frame waypoints (x, y), a :class:`Grid` for the fence, a geodetic origin,
whether the mission clock has started, active / inactive, the planner's end. Out (:class:`GuidedEvents`): each
position (fix and pose), the vehicle state and each declared arrival. docs/MAVLINK.md gives the why of each rule:

- **Watch, then drive.** ``open`` connects (supervisor thread) and watches: telemetry flows, the client's heartbeat
  keeps the GCS failsafe quiet, nothing is commanded. ``activate`` drives: with ``auto_arm`` ready -> GUIDED ->
  armed once per link session, never fighting an operator (targets go out only while GUIDED and armed).
  ``deactivate`` stops forwarding and puts the boat in HOLD once, unless end_action placed it; ``activate`` sends
  the held target again. ``close`` ends the link (HOLD per ``hold_on_exit``) and says what was really done.
- **Signed or nothing.** With ``require_signing`` (the default) a link without a signing key never arms the boat:
  it watches and says why (vehicle_state ``arming_refused``, an error on /diagnostics); over a signed link the
  client drops every unsigned or wrongly signed message, counted in ``signature_refused``.
- **Targets** go out once; the client re-sends them only when the autopilot lost them (``targets``). A waypoint
  waits (pending) while the fence is unknown, the mission clock has not started (an autopilot moves in its own
  time: a boat sent off before the fleet's start could finish first) or the boat is inactive, not GUIDED/armed.
- **The fence**: no target outside the grid bounds shrunk by ``fence_margin``, on a non-navigable cell or outside
  the optional polygon (``core.areas.WaypointFence``); a refusal is counted, the last good target kept. With
  ``upload_fence`` the polygon also goes up once as the autopilot's own geofence.
- **Arrival** is the autopilot's (MISSION_ITEM_REACHED, or NAV_CONTROLLER_OUTPUT within WP_RADIUS), reported once
  per target as the map target itself; the **drive-through** point moves a boat still outside the target's cell.
- **End of mission** (the planner done or failed): ``end_action`` loiter, rtl or hold. **Link supervision**: a
  lost link or a cleared GCS failsafe means engaging again.

Threads: the client's I/O thread calls the ``_on_*`` handlers, the supervisor engages and sends, the driver calls
the public methods from its own; shared state is guarded by one lock, sends by another.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from asv_sampling.core.geodesy import enu_to_geodetic, geodetic_to_enu
from asv_sampling.core.grid import Grid

from .client import MavlinkClient
from .errors import MavlinkError
from .guided_options import Fix, GuidedEvents, GuidedOptions
from .mission import MAV_MISSION_TYPE_FENCE, MissionUploadError, fence_items
from .protocol import MODE_GUIDED, MODE_HOLD
from .targets import same_point

if TYPE_CHECKING:
    from asv_sampling.core.areas import WaypointFence

LOG = logging.getLogger("asv_sampling.mavlink")

UNSIGNED_REFUSAL = ("refusing to arm: the autopilot link is not signed (no signing key); put the boat's key on it "
                    "with fleet_keys install-signing and give the bridge signing_key_file, or say signing: off "
                    "in the fleet file (require_signing false)")
MapPoint = tuple[float, float]


class GuidedMission:
    """One boat driven through ``client``; see the module docstring for the contract."""

    def __init__(self, client: MavlinkClient, options: GuidedOptions | None = None, *,
                 fence: WaypointFence | None = None, geo_origin: tuple[float, float] | None = None,
                 clock_started: Callable[[], bool] | None = None, events: GuidedEvents | None = None) -> None:
        self.client = client
        self.options = (options or GuidedOptions()).validate()
        self.events = events or GuidedEvents()
        self._fence = fence
        self._geo = None if geo_origin is None else (float(geo_origin[0]), float(geo_origin[1]))
        self._geo_fixed = geo_origin is not None  # given: a grid's origin does not replace it
        self._clock_started = clock_started or (lambda: True)
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()  # one _try_send at a time (the driver and the supervisor both call it)
        self._grid: Grid | None = None
        self._pending: MapPoint | None = None  # fence-checked map target awaiting the vehicle
        self._sent: MapPoint | None = None  # map target last handed to the client
        self._sent_geo: MapPoint | None = None  # ... and its latitude/longitude
        self._arrived_for: tuple[MapPoint, int] | None = None  # (map target, time_boot_ms) of an arrival
        self._through_for: MapPoint | None = None  # the waypoint last given drive-through points...
        self._through_tries = 0  # ... and how many
        self._mission_over: str | None = None  # the planner's 'done' or 'failed', once said
        self._end_done = False  # end_action carried out
        self._refused = 0
        self._engaged_session = False
        self._unsigned_said = False
        self._driving = False  # active: engage, forward waypoints, end_action
        self._held_logged: MapPoint | None = None  # the waypoint last logged as held for the clock
        self._hold_due = False  # deactivated: the supervisor puts the boat in HOLD
        self._stop = threading.Event()  # set: closed (the handlers stay silent)
        self._stop.set()
        self._thread: threading.Thread | None = None
        self._closed = False
        self._last_state: dict[str, Any] | None = None
        self._last_state_at = 0.0
        self._handlers: dict[str, Callable[[Any], None]] = {
            "GLOBAL_POSITION_INT": self._on_position,
            "HEARTBEAT": lambda _msg: self._publish_state(),
            "STATUSTEXT": self._on_statustext,
        }
        client.add_listener(self._on_mavlink)
        client.add_link_listener(self._on_link)
        client.add_arrival_listener(self._on_arrival)

    # ----- the driver's calls ---------------------------------------------------------------------------
    def open(self) -> None:
        """Connect (in the supervisor thread, retrying) and watch; nothing is commanded until ``activate``."""
        if self._thread is None:
            self._stop = threading.Event()
            self._thread = threading.Thread(target=self._supervise, args=(self._stop,), name="mavlink_supervisor",
                                            daemon=True)
            self._thread.start()

    def activate(self) -> None:
        """Drive: engage again (after a HOLD the boat needs GUIDED) and forward; a held target goes out again."""
        with self._lock:
            self._driving, self._hold_due, self._engaged_session = True, False, False
            if self._pending is None and self._sent is not None and self._mission_over is None:
                self._pending = self._sent  # HOLD dropped it from the autopilot
        LOG.info("active: engaging the vehicle and forwarding waypoints")
        self._publish_state(force=True)

    def deactivate(self) -> bool:
        """Stop forwarding; the supervisor puts the boat in HOLD unless end_action placed it (True: HOLD due)."""
        with self._lock:
            self._driving = False
            self._hold_due = hold = not self._end_done
        LOG.info("inactive: no waypoints forwarded; "
                 + ("HOLD requested" if hold else "end_action done: the boat is left as it is"))
        return hold

    def close(self) -> str:
        """Stop the supervisor and close the link: HOLD per ``hold_on_exit``, unless end_action placed the boat.

        Logs and returns what was really done (``link closed: ...``); a second call does nothing ('')."""
        self._driving = False
        self._stop.set()
        if self._thread is not None:
            self._thread.join(3.0)
            self._thread = None
        if self._closed:
            return ""
        self._closed = True
        with self._lock:
            over, end_done = self._mission_over, self._end_done
        st = self.client.state()
        if over is not None and end_done:
            # The mission is over and end_action decided where the boat stays: a HOLD now would set it adrift.
            self.client.close(hold=False, timeout_s=3.0)
            outcome = (f"mission {over}, end_action {self.options.end_action} done; boat left in {st.mode_name}"
                       + (" loitering at its last target (once our heartbeat stops, the vehicle's GCS failsafe, "
                          "if FS_GCS_ENABLE, applies FS_ACTION)" if st.mode == MODE_GUIDED else ""))
        else:
            outcome = self.client.close(hold=bool(self.options.hold_on_exit), timeout_s=3.0)
            if over is None:
                outcome += " (stopped before the mission was over)"
        LOG.info(f"link closed: {outcome}")
        return outcome

    def set_option(self, name: str, value: Any) -> None:
        """A changed option (a run-time parameter change); ``arrival_radius`` reaches the client as well."""
        getattr(self.options, name)  # an unknown name is an AttributeError, not a new option
        with self._lock:
            setattr(self.options, name, value)
        if name == "arrival_radius":
            self.client.cfg.arrival_radius = float(value)

    def set_grid(self, grid: Grid, source: str = "grid") -> None:
        """The survey grid (the fence) and, unless given at construction, the geodetic origin (``source`` names it
        in the log); a waypoint held for the fence is checked and sent now."""
        with self._lock:
            self._grid = grid
            if not self._geo_fixed and grid.geo_origin is not None:
                if self._geo is not None and tuple(self._geo) != tuple(grid.geo_origin):
                    LOG.warning(f"{source} moved the geodetic origin {self._geo} -> {grid.geo_origin}")
                self._geo = tuple(grid.geo_origin)
            pending, geo = self._pending, self._geo
        LOG.info(f"{source}: {grid.shape} cells, geo origin {geo}")
        if geo is None:
            LOG.error(f"no geodetic origin: neither given (geo_origin) nor in {source}; "
                      "waypoints cannot be placed on the Earth")
        if pending is not None:
            self._try_send()

    def waypoint(self, x: float, y: float) -> None:
        """The planner's next map-frame waypoint: fence-checked, then sent when the vehicle will act on it."""
        if not (math.isfinite(x) and math.isfinite(y)):
            self.refuse(f"non-finite waypoint ({x}, {y})")
            return
        with self._lock:
            grid = self._grid
            if grid is None:
                self._pending = (x, y)  # the fence is not known yet: checked when the grid arrives
        if grid is None:
            LOG.info(f"waypoint ({x:.2f}, {y:.2f}) held until the grid defines the fence")
            return
        why = self.fence_violation(grid, x, y)
        if why is not None:
            self.refuse(f"waypoint ({x:.2f}, {y:.2f}) outside the survey fence: {why}")
            return
        with self._lock:
            if self._sent == (x, y) and self._pending is None:
                return  # the autopilot has it: sending it again would move its loiter point to the boat
            self._pending = (x, y)
        self._try_send()

    def planner_state(self, state: str) -> None:
        """The planner's state; 'done' or 'failed' ends the mission (end_action runs), anything else is ignored."""
        if state not in ("done", "failed"):
            return
        with self._lock:
            first = self._mission_over is None
            if first:
                self._mission_over = state
        if first:
            LOG.info(f"the planner says the mission is {state}; end_action {self.options.end_action}")

    def refuse(self, why: str) -> None:
        """A waypoint not taken (``why`` names it): counted, logged, the last good target kept."""
        with self._lock:
            self._refused += 1
        LOG.warning(f"refused {why}; not forwarded, keeping the last target")
        self._publish_state(force=True)

    def fence_violation(self, grid: Grid, x: float, y: float) -> str | None:
        """Why (x, y) is outside the survey fence (None: inside): margin-shrunk bounds, navigable cells, polygon."""
        m = float(self.options.fence_margin)
        h, w = grid.shape
        x0, y0 = grid.origin
        x1, y1 = x0 + w * grid.resolution, y0 + h * grid.resolution
        if not (x0 + m <= x <= x1 - m and y0 + m <= y <= y1 - m):
            return f"bounds x [{x0 + m:.2f}, {x1 - m:.2f}], y [{y0 + m:.2f}, {y1 - m:.2f}] (margin {m:g} m)"
        cell = grid.cell_at(x, y)
        if cell is None or not grid.is_navigable(cell):
            return f"cell {cell} is not navigable"
        return None if self._fence is None else self._fence.violation(x, y, self._geo)

    def state_dict(self) -> dict[str, Any]:
        """The vehicle state as the planner side sees it (the bridge's ``vehicle_state``)."""
        st = self.client.state()
        ts = self.client.target_status()
        with self._lock:
            sent, pending, refused = self._sent, self._pending, self._refused
            over, end_done = self._mission_over, self._end_done
        d = self.client.distance_to_target()
        o = self.options
        return {
            "boat_index": o.boat_index, "mode": st.mode_name, "armed": st.armed, "link_up": st.link_up,
            "last_statustext": st.last_statustext, "ready": st.ready, "fix_type": st.fix_type,
            "ekf_ok": st.ekf_ok, "target": None if sent is None else [round(sent[0], 3), round(sent[1], 3)],
            "pending": pending is not None, "distance_to_target": None if d is None else round(d, 2),
            "at_target": d is not None and d <= float(o.arrival_radius),
            "waypoints_refused": refused, "reconnects": st.reconnects, "position_valid": st.position_valid,
            "reached": ts.reached, "reached_by": ts.reached_by, "stuck": ts.stuck, "target_resends": ts.resends,
            "last_resend": ts.last_resend, "wp_radius": st.wp_radius, "loit_radius": st.loit_radius,
            "mission": over, "end_action": o.end_action, "end_action_done": end_done,
            "active": self._driving, "signed": self.client.signed, "signature_refused": st.signature_refused,
            "bad_signatures": st.bad_signatures, "unsigned_refused": st.unsigned_refused,
            "arming_refused": self.options.require_signing and not self.client.signed,
        }

    def health(self, d: dict[str, Any] | None = None) -> tuple[str, str]:
        """(level 'ok' | 'warn' | 'error', message) for an operator, from ``state_dict`` (or ``d``)."""
        d = self.state_dict() if d is None else d
        if not d["link_up"]:
            return "error", f"link down: no heartbeat on {self.client.cfg.connection}"
        if d["arming_refused"]:
            return "error", UNSIGNED_REFUSAL
        if not d["position_valid"]:
            return "warn", f"no GPS position yet (fix type {d['fix_type']}, EKF ok {d['ekf_ok']})"
        if d["stuck"]:
            return "warn", "stuck: no progress towards the target"
        drive = f"{d['mode']}, {'armed' if d['armed'] else 'disarmed'}, GPS fix {d['fix_type']}"
        if self._driving and d["mission"] is None and not (d["mode"] == "GUIDED" and d["armed"]):
            return "warn", f"{drive}: waiting for GUIDED and armed"
        return "ok", drive if self._driving else f"{drive}; holding, not forwarding"

    # ----- to the vehicle ----------------------------------------------------------------------------------
    def _try_send(self) -> None:
        """Forward the pending target if the vehicle will act on it (GUIDED and armed)."""
        with self._send_lock:
            self._try_send_locked()

    def _try_send_locked(self) -> None:
        with self._lock:
            pending, geo, grid = self._pending, self._geo, self._grid
        if pending is None or geo is None or grid is None:
            return
        why = self.fence_violation(grid, *pending)
        if why is not None:  # a held waypoint is checked once the fence exists
            with self._lock:
                self._pending = None
            self.refuse(f"held waypoint ({pending[0]:.2f}, {pending[1]:.2f}) outside the survey fence: {why}")
            return
        if not self._clock_started():
            if self._held_logged != pending:
                self._held_logged = pending
                LOG.info(f"waypoint ({pending[0]:.2f}, {pending[1]:.2f}) held: {self.options.clock_wait_reason}")
            return  # kept pending until the mission clock runs
        st = self.client.state()
        if not (self._driving and st.link_up and st.mode == MODE_GUIDED and st.armed) or self._ended_away():
            return  # inactive, or the vehicle would not act on it: kept pending
        lat, lon = enu_to_geodetic(pending[0], pending[1], geo[0], geo[1])
        try:
            self.client.set_target(lat, lon)
        except MavlinkError as exc:
            LOG.warning(f"target not sent: {exc}")
            return
        with self._lock:
            if self._pending == pending:
                self._pending = None
            self._sent, self._sent_geo = pending, (lat, lon)
        LOG.info(f"target ({pending[0]:.2f}, {pending[1]:.2f}) m -> ({lat:.7f}, {lon:.7f})")

    def _ended_away(self) -> bool:
        """The mission is over and end_action took the boat out of GUIDED (rtl, hold): no more engaging."""
        with self._lock:
            return self._end_done and self.options.end_action != "loiter"

    def _supervise(self, stop: threading.Event) -> None:
        """Connect; while active engage (ready -> GUIDED -> arm) once per link session, push pending targets and
        run end_action; while inactive put the boat in HOLD once after a deactivate."""
        client, o = self.client, self.options
        while not stop.is_set():
            try:
                client.connect(o.connect_timeout)
                if self._fence is not None and o.upload_fence:
                    self._upload_fence()
                break
            except MavlinkError as exc:
                LOG.warning(f"{exc}; retrying")
                self._publish_state(force=True)
                client.close(hold=False)
                stop.wait(1.0)
        while not stop.is_set():
            st = client.state()
            with self._lock:
                engaged, driving, hold_due = self._engaged_session, self._driving, self._hold_due
            if not driving:
                if hold_due and st.link_up:
                    self._hold_now(st.mode)
            elif st.link_up and not engaged and self._ended_away():
                with self._lock:
                    self._engaged_session = True  # the mission is over and the boat was sent away: leave it
            elif st.link_up and not engaged and o.auto_arm and o.require_signing and not client.signed:
                if not self._unsigned_said:
                    self._unsigned_said = True
                    LOG.error(UNSIGNED_REFUSAL)
            elif st.link_up and not engaged and o.auto_arm:
                try:
                    client.engage(ready_timeout_s=o.ready_timeout, mode_timeout_s=o.command_timeout,
                                  retries=max(1, o.command_retries))
                    with self._lock:
                        self._engaged_session = True
                    LOG.info("vehicle ready, GUIDED and armed")
                except MavlinkError as exc:
                    LOG.error(f"could not engage the vehicle: {exc}")
                    stop.wait(1.0)
            elif st.link_up and not engaged:
                with self._lock:
                    self._engaged_session = True  # operator-driven: nothing to do but wait for GUIDED
            if driving:
                self._try_send()
                with self._lock:
                    end_due = self._mission_over is not None and not self._end_done
                if end_due and st.link_up:
                    self._apply_end_action()
            self._publish_state()
            stop.wait(0.05)

    def _hold_now(self, mode: int | None) -> None:
        """After a deactivate (supervisor thread): HOLD, and forget the target so that a GUIDED switched on by
        hand does not resume it; activate sends it again."""
        try:
            if mode is None:
                outcome = "the vehicle is still initialising: nothing to hold"
            elif mode == MODE_HOLD:
                self.client.clear_target()
                outcome = "the boat is already in HOLD"
            else:
                self.client.hold(timeout_s=self.options.command_timeout)
                outcome = "HOLD confirmed: motors off, the boat drifts with wind and current until activate"
        except MavlinkError as exc:
            LOG.error(f"inactive: HOLD failed: {exc}; retrying")
            self._stop.wait(1.0)
            return
        with self._lock:
            self._hold_due = False
        LOG.info(f"inactive: {outcome}")
        self._publish_state(force=True)

    def _upload_fence(self) -> None:
        """The fence polygon as the vehicle's geofence (FENCE mission type); a failure is logged, not fatal."""
        assert self._fence is not None
        try:
            items = fence_items(self._fence.area)
            self.client.mission().upload(items, mission_type=MAV_MISSION_TYPE_FENCE,
                                         boot_timeout_s=self.options.boot_timeout)
            LOG.info(f"geofence uploaded: {len(items)} items from {self._fence.area.source}")
        except MissionUploadError as exc:
            LOG.error(f"geofence not uploaded: {exc}")

    def _apply_end_action(self) -> None:
        """From the supervisor: the mission is over; loiter at the last target, RTL or HOLD (retried if refused)."""
        action = self.options.end_action
        with self._lock:
            over, sent = self._mission_over, self._sent
        try:
            if action == "loiter":
                where = "no target was ever sent" if sent is None else f"last target ({sent[0]:.2f}, {sent[1]:.2f})"
                LOG.info(f"mission {over}: end_action loiter: the boat stays in GUIDED, {where}; Rover loiters "
                         "within LOIT_RADIUS of where it stopped")
            else:
                self.client.clear_target()
                self.client.set_mode("RTL" if action == "rtl" else MODE_HOLD, timeout_s=self.options.command_timeout,
                                     retries=max(1, self.options.command_retries))
                LOG.info(f"mission {over}: end_action {action}: " + (
                    "RTL confirmed, the boat returns home and loiters there" if action == "rtl"
                    else "HOLD confirmed: motors off, the boat drifts with wind and current"))
        except MavlinkError as exc:
            LOG.error(f"mission {over}: end_action {action} failed: {exc}; retrying")
            self._stop.wait(1.0)
            return
        with self._lock:
            self._end_done = True
        self._publish_state(force=True)

    # ----- from the vehicle (the client's I/O thread) ----------------------------------------------------
    def _on_mavlink(self, msg: Any) -> None:
        if self._stop.is_set():
            return  # closed (or not open yet): nothing to tell
        handler = self._handlers.get(msg.get_type())
        if handler is not None:
            try:
                handler(msg)
            except Exception:
                if self._stop.is_set():
                    return  # closing meanwhile: the driver may already be gone
                raise

    def _on_link(self, up: bool) -> None:
        if not up:
            self._new_session()  # re-engage and re-send after the link (or the vehicle) comes back
        self._publish_state(force=True)

    def _on_arrival(self, target: tuple[float, float, float], how: str) -> None:
        """The autopilot declared arrival; tell the driver at which map target."""
        with self._lock:
            sent, sent_geo = self._sent, self._sent_geo
        if sent is None or not same_point(sent_geo, target) or self._stop.is_set():
            return
        LOG.info(f"autopilot declared arrival at target ({sent[0]:.2f}, {sent[1]:.2f}) ({how})")
        self.events.reached(sent[0], sent[1])
        self._publish_state(force=True)
        with self._lock:
            self._arrived_for = (sent, self.client.state().time_boot_ms or 0)

    def _on_position(self, msg: Any) -> None:
        """GLOBAL_POSITION_INT -> the fix, and the map-frame pose once the geodetic origin is known."""
        with self._lock:
            geo = self._geo
        st = self.client.state()
        if not st.position_valid:
            return  # the lat = lon = 0 ArduPilot sends before its EKF has a position, or no home/EKF yet
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        fix = Fix(lat, lon, msg.alt * 1e-3, st.fix_type)
        if geo is None:
            self.events.position(fix, None)
            return
        x, y = geodetic_to_enu(lat, lon, geo[0], geo[1])
        yaw = 0.0 if msg.hdg == 65535 else math.pi / 2.0 - math.radians(msg.hdg / 100.0)
        self.events.position(fix, (x, y, yaw))
        self._drive_through(x, y, int(msg.time_boot_ms))

    def _drive_through(self, bx: float, by: float, t_ms: int) -> None:
        """The boat sits outside the target's cell 3 autopilot s after the declared arrival: drive through it.

        Why: Rover counts a target it is already within WP_RADIUS of as reached at once and then loiters where it
        is (real SITL: a boat 2.6 m from the next cell's centre, in its own cell, was "reached" and sat there for
        196 mission s); the planner samples only inside the cell, and re-sending the target changes nothing. A
        point WP_RADIUS + 0.5 m beyond the target makes a real leg that crosses the cell; the planner samples
        on the way and its next waypoint replaces this one. Waiting 3 s first leaves a boat that is still
        driving in alone (the bridge's own arrival rule fires as soon as it is within WP_RADIUS). At most 3
        times per waypoint (each from where the boat then is); never outside the fence.
        """
        with self._lock:
            geo, grid, sent, arrived = self._geo, self._grid, self._sent, self._arrived_for
            tries = self._through_tries if self._through_for == sent else 0
            over = self._mission_over is not None
        if (geo is None or grid is None or sent is None or arrived is None or arrived[0] != sent
                or t_ms - arrived[1] < 3000 or tries >= 3 or over):
            return
        d = math.hypot(sent[0] - bx, sent[1] - by)
        if grid.cell_at(bx, by) == grid.cell_at(*sent) or d < 1e-3:
            with self._lock:
                self._arrived_for = None  # in its cell after the arrival: the planner has its sample
            return
        st = self.client.state()
        reach = (st.wp_radius or 2.0) + 0.5
        ax, ay = sent[0] + (sent[0] - bx) / d * reach, sent[1] + (sent[1] - by) / d * reach
        why = self.fence_violation(grid, ax, ay)
        if why is not None:
            with self._lock:
                self._through_for, self._through_tries = sent, 3  # said once
            LOG.warning(f"arrival declared {d:.1f} m from target ({sent[0]:.2f}, {sent[1]:.2f}), outside its cell; "
                        f"no drive-through point inside the fence ({why})")
            return
        with self._lock:
            self._through_for, self._through_tries = sent, tries + 1
            self._arrived_for = (sent, t_ms + 10_000)  # look again 13 autopilot s from now
        try:
            self.client.set_target(*enu_to_geodetic(ax, ay, geo[0], geo[1]))
        except MavlinkError as exc:
            LOG.warning(f"drive-through target not sent: {exc}")
            return
        LOG.info(f"arrival declared {d:.1f} m from target ({sent[0]:.2f}, {sent[1]:.2f}), outside its cell: "
                 f"driving through it to ({ax:.2f}, {ay:.2f})")

    def _on_statustext(self, msg: Any) -> None:
        o = self.options
        if "GCS Failsafe Cleared" in str(msg.text) and o.auto_arm and o.resume_after_failsafe:
            # The vehicle went to HOLD because it missed our heartbeat, not because an operator asked: once it
            # hears us again, resume the survey.
            LOG.warning("GCS failsafe cleared: re-engaging (resume_after_failsafe)")
            self._new_session()
        self._publish_state()

    def _new_session(self) -> None:
        """The vehicle must be engaged again (link lost, failsafe): forget the engagement.

        The last target is not queued again: the client re-sends it only if the autopilot lost it (a GUIDED
        re-entry, a differing echo); a re-send to a boat loitering at it would move its loiter point to the boat.
        """
        with self._lock:
            self._engaged_session = False

    def _publish_state(self, force: bool = False) -> None:
        """Tell the driver the vehicle state when it changed, when ``force``d, and at least once a second."""
        try:
            state = self.state_dict()
        except Exception:  # noqa: BLE001 - while closing the client may be gone
            return
        now = time.monotonic()
        with self._lock:
            changed = state != self._last_state
            due = now - self._last_state_at >= 1.0
            if not (force or changed or due):
                return
            self._last_state, self._last_state_at = state, now
        self.events.state(state)
