"""boat_recorder: one boat's bring-up and records, on its own computer (``fleet_mission --boat``, ``boat.launch.py``).

Why a node: on a boat nothing else decides when the mission starts and ends. It runs
:class:`~asv_sampling.fleet.boat_recorder.BoatSequence` on the boat's own UTC clock: configures the boat's lifecycle
nodes at once, starts them at the fleet file's ``start_at`` or at a shore start command (the radio node hands it
verified commands on ``fleet_command``), holds and releases them on pause and resume, stops them on abort, the end
of the mission or the time limit, and exits when the boat's radio has lingered (exit 0: the mission is done). It
records the boat's own topics in ``bag/<k>/``, every planner status in ``status.jsonl``, the radio node's counters in
``radio.json`` (at most every second: messages and bytes sent and heard, fleet readers matched) and
``report_boat.json`` at the end (docs/DEPLOY.md, "Boat records"); Ctrl-C still writes the report (``end_reason: interrupted``). It
runs on the wall clock (never ``use_sim_time``); ``clock_offset`` shifts it (rehearsals of clock errors).
"""

from __future__ import annotations

import json
import time
from typing import Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import String

from . import topics
from .diagnostics import Diagnostics, Health
from .params import ParamSpec, declare_specs, node_main, one_of, publish_safely

NAME = "boat_recorder"
SUMMARY = "Bring one boat up, start it at start_at or the shore's start, hold/abort on command, record it, exit."
STEP_PERIOD = 0.2  # wall seconds between looks at the sequence
_PRIMARY = {1: "unconfigured", 2: "inactive", 3: "active", 4: "finalized"}
_TRANSITION = {("unconfigured", "inactive"): Transition.TRANSITION_CONFIGURE,
               ("unconfigured", "active"): Transition.TRANSITION_CONFIGURE,
               ("inactive", "active"): Transition.TRANSITION_ACTIVATE,
               ("active", "inactive"): Transition.TRANSITION_DEACTIVATE}

SPECS = (
    ParamSpec("fleet_file", "", "the fleet YAML every boat carries", read_only=True),
    ParamSpec("boat", "boat0", "this boat's name (or index) in the fleet file", read_only=True),
    ParamSpec("out_dir", "", "the boat's records folder (docs/DEPLOY.md, 'Boat records')", read_only=True),
    ParamSpec("record", True, "write a bag of the boat's topics", read_only=True),
    ParamSpec("storage", "mcap", "bag storage: mcap | sqlite3", one_of("mcap", "sqlite3"), read_only=True),
    ParamSpec("clock_offset", 0.0, "seconds added to this computer's UTC clock (rehearsals of clock errors)",
              read_only=True),
)


class _Managed:
    """One lifecycle node of the boat as the recorder sees it: its services and the request in flight."""

    def __init__(self, node: Node, fqn: str) -> None:
        self.fqn = fqn
        self.change = node.create_client(ChangeState, f"{fqn}/change_state")
        self.get = node.create_client(GetState, f"{fqn}/get_state")
        self.busy = False


class BoatRecorder(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        super().__init__(NAME)
        from ..fleet.bag import BagWriter
        from ..fleet.boat_recorder import BoatRecords, BoatSequence
        from ..fleet.loading import load_fleet
        from ..fleet.processes import boat_uses_sim_time, find_boat
        from ..fleet.recorder import BOAT_TOPICS, BRIDGE_TOPICS, msg_class

        p = self.p = declare_specs(self, SPECS)
        self.offset = float(p["clock_offset"])
        self.fleet = fleet = load_fleet(p["fleet_file"] or None)
        self.boat = b = find_boat(fleet, p["boat"])
        ns = f"/{b.name}"
        moving = (f"{ns}/mavlink_bridge",) if b.autopilot != "sim" else ()
        clock = ("/sim_clock",) if boat_uses_sim_time(fleet) else ()
        self.seq = BoatSequence((*moving, f"{ns}/planner", *clock), (*moving, f"{ns}/planner"), fleet.start_at,
                                float(fleet.time_limit), float(fleet.network.linger))
        self.records = BoatRecords(p["out_dir"] or f"boat_out/{b.name}", self.now)
        saved = self.records.load_phase()
        self.seq.restore(saved)
        self.applied: set[int] = set(saved.get("applied", []))
        self.radio: dict = {}
        self._radio_saved = 0.0
        self.managed = [_Managed(self, n) for n in self.seq.lifecycle]
        rel = {**BOAT_TOPICS, **(BRIDGE_TOPICS if b.autopilot != "sim" else {}),
               topics.RADIO_STATS: ("std_msgs/msg/String", True), topics.BOAT_STATE: ("std_msgs/msg/String", True),
               topics.BOAT_COMMAND: ("std_msgs/msg/String", True)}
        bag_topics = {f"{ns}/{k}": v for k, v in rel.items()}
        bag_topics["/scoremap"] = ("std_msgs/msg/Float64MultiArray", True)
        if clock:
            bag_topics["/clock"] = ("rosgraph_msgs/msg/Clock", False)
        self.bag = BagWriter(self.records.bag_path(), p["storage"]).open() if p["record"] else None
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        for topic, (msgtype, latched) in bag_topics.items():
            if self.bag is not None:
                self.bag.add_topic(topic, msgtype)
            qos = topics.latched_qos(100) if latched else QoSProfile(depth=100,
                                                                     reliability=ReliabilityPolicy.BEST_EFFORT)
            self.create_subscription(msg_class(msgtype), topic, lambda d, t=topic: self._on_raw(t, d), qos, raw=True)
        self.create_subscription(String, f"{ns}/{topics.STATUS}", self._on_status, topics.latched_qos(100))
        self.create_subscription(String, f"{ns}/{topics.BOAT_COMMAND}", self._on_command, topics.latched_qos(20))
        self.create_subscription(String, f"{ns}/{topics.RADIO_STATS}", self._on_radio, topics.latched_qos())
        self.state_pub = self.create_publisher(String, f"{ns}/{topics.BOAT_STATE}", topics.latched_qos())
        self.exit_code: int | None = None
        self._waiting_log = 0.0
        self.create_timer(STEP_PERIOD, self._step, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.diagnostics = Diagnostics(self, self._health)
        when = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(fleet.start_at)) if fleet.start_at else "none"
        self.get_logger().info(f"{b.name}: bringing up {', '.join(self.seq.lifecycle)}; start_at {when}; "
                               f"records in {self.records.out}")
        self._publish_state()

    def now(self) -> float:
        """This boat's UTC clock."""
        return time.time() + self.offset

    # --- inputs ------------------------------------------------------------------------------------------
    def _on_raw(self, topic: str, data: bytes) -> None:
        if self.bag is not None:
            self.bag.write(topic, time.time_ns(), data)

    def _on_status(self, msg: String) -> None:
        try:
            status = json.loads(msg.data)
        except ValueError:
            return
        self.seq.planner = status
        self.records.status(status)

    def _on_radio(self, msg: String) -> None:
        try:
            self.radio = json.loads(msg.data)
        except ValueError:
            return
        if time.monotonic() - self._radio_saved >= 1.0:  # radio.json: the radio node's counters now
            self._radio_saved = time.monotonic()
            self.records.radio(self.radio)

    def _on_command(self, msg: String) -> None:
        try:
            c = json.loads(msg.data)
            cmd, cid = str(c["cmd"]), int(c["id"])
        except (ValueError, KeyError, TypeError):
            return
        if cid in self.applied:  # a restarted recorder hears the latched commands again
            return
        self.applied.add(cid)
        self.seq.command(cmd, c.get("at"), self.now())
        self.get_logger().info(f"shore command {cmd} (id {cid}) applied")
        self._save()
        self._step()

    # --- the sequence ------------------------------------------------------------------------------------
    def _step(self) -> None:
        seq = self.seq
        changed = seq.step(self.now())
        if changed:
            self.get_logger().info(f"{self.boat.name}: {changed}" + (f" ({seq.end_reason})" if seq.end_reason else ""))
            self._publish_state()
            self._save()
        elif seq.phase in ("bringup", "waiting") and time.monotonic() - self._waiting_log > 15.0:
            self._waiting_log = time.monotonic()
            t = seq.start_time()
            what = ", ".join(seq.missing()) if seq.phase == "bringup" else (
                f"the start in {t - self.now():.0f} s" if t is not None else "a start (no start_at, no shore)")
            self.get_logger().info(f"{self.boat.name}: waiting for {what}")
        wanted = seq.wanted()
        for m in self.managed:
            self._reconcile(m, wanted[m.fqn])
        if seq.phase == "over" and self.exit_code is None:
            self._finish()

    def _reconcile(self, m: _Managed, want: str) -> None:
        have = self.seq.state.get(m.fqn)
        if m.busy or have == want or have == "finalized":
            return
        if have is None:
            if m.get.service_is_ready():
                m.busy = True
                m.get.call_async(GetState.Request()).add_done_callback(lambda f, m=m: self._got(m, f))
            return
        transition = _TRANSITION.get((have, want))
        if transition is None or not m.change.service_is_ready():
            return
        m.busy = True
        req = ChangeState.Request()
        req.transition.id = transition
        m.change.call_async(req).add_done_callback(lambda f, m=m, h=have, t=transition: self._changed(m, f, h, t))

    def _got(self, m: _Managed, future: Any) -> None:
        m.busy = False
        res = future.result()
        if res is not None:
            self.seq.state[m.fqn] = _PRIMARY.get(res.current_state.id, res.current_state.label)

    def _changed(self, m: _Managed, future: Any, had: str, transition: int) -> None:
        m.busy = False
        res = future.result()
        if res is not None and res.success:
            self.seq.state[m.fqn] = "inactive" if transition in (Transition.TRANSITION_CONFIGURE,
                                                                  Transition.TRANSITION_DEACTIVATE) else "active"
        else:
            self.seq.state.pop(m.fqn, None)  # ask again what it is
            self.get_logger().warning(f"{m.fqn}: transition {transition} from {had} refused",
                                      throttle_duration_sec=10.0)

    def _publish_state(self) -> None:
        publish_safely(self, self.state_pub, String(data=json.dumps(self.seq.to_dict())))

    def _save(self) -> None:
        self.records.save_phase({**self.seq.to_dict(), "applied": sorted(self.applied)})

    def _finish(self) -> None:
        self.exit_code = self.seq.exit_code
        self._write_report()

    def _write_report(self) -> None:
        from ..fleet.boat_recorder import boat_report

        extra = {"bag": str(self.bag.path) if self.bag is not None else None,
                 "bag_messages": dict(self.bag.counts) if self.bag is not None else {}, "clock_offset": self.offset}
        path = self.records.report(boat_report(self.fleet, self.boat, self.seq, self.radio, extra))
        self.get_logger().info(f"{self.boat.name}: {self.seq.end_reason or 'interrupted'}; report {path}")

    def _health(self) -> Health:
        seq = self.seq
        values = {"phase": seq.phase, "paused": seq.paused, "aborted": seq.aborted,
                  "samples": seq.planner.get("samples", 0)}
        if seq.phase == "bringup":
            return Health("warn", "bringing up: " + ", ".join(seq.missing()), values)
        return Health("ok", seq.phase, values)

    def close(self) -> None:
        """SIGINT / exit: the report (partial when interrupted), the bag and the status file closed."""
        if self.exit_code is None:
            self._write_report()
        if self.bag is not None:
            self.bag.close()
        self.records.close()


def main(argv: list[str] | None = None) -> int:
    from ..fleet.bag import BagError
    from ..fleet.model import FleetConfigError

    return node_main(argv, NAME, SUMMARY, SPECS, BoatRecorder, (FleetConfigError, BagError))


if __name__ == "__main__":
    raise SystemExit(main())
