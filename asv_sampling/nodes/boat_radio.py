"""boat_radio: a boat's link to the fleet: its one participant on the radio, between its planner and its teammates.

Why it is built this way (docs/DEPLOY.md):
- Two DDS domains. The boat's own nodes stay on its local domain (LOCALHOST, never on the radio); this node alone
  joins the fleet domain (``nodes/fleet_context.FleetParticipant``: its settings come from the environment the
  bring-up makes from the fleet file's ``network:`` section: the radio profile, unicast discovery by static peers
  or a discovery server), so discovery costs one participant per computer on the link.
- What it relays is ``core.fleet_link.FleetLink``'s: the planner's ``visits_out`` (cumulative broadcasts) go to
  ``/fleet/visits`` (BEST_EFFORT, one slot per computer), the newest repeated every ``digest_period`` seconds of the
  node clock and at once when a new reader matches (a boat that booted late, rebooted or came back from a partition;
  the shore); teammates' messages go to the planner's ``visits_in`` once each; the rehearsal's range gate
  (``range_gate``) drops those from farther than comm_range by the positions they carry.
- Shore commands (``/fleet/command``, RELIABLE + TRANSIENT_LOCAL) are verified here (``core.fleet_commands``:
  Ed25519-signed by the shore, for this boat and fleet, newest wins; counters kept in ``command_state``),
  acknowledged in the boat's status to the shore, and handed to the boat recorder on the local ``fleet_command``
  topic, which applies them to the boat's lifecycle nodes.
- Visits are authenticated (issue 18, docs/SECURITY.md): every message the radio sends is sealed in
  ``core.auth``'s HMAC envelope under the fleet key of the key store (``fleet_keys init``), with this boat's
  ``SenderCounter`` (``sender_counter`` file: never reused across a reboot), and every message heard is checked
  (``core.fleet_link.FleetLink`` with a ``core.auth.Receiver``) before the planner sees it; refusals are counted
  per reason on /diagnostics and in ``radio/stats``, and the receiver's last accepted counters are kept in
  ``auth_state`` so a rebooted boat refuses a replay of what it already took. Here, at the radio boundary, and not
  in the planner: the boat's local domain never carries envelopes, and the planner's wire format is unchanged.
- ``/fleet/status`` (BEST_EFFORT): a small summary of the planner's status every ``status_period`` wall seconds and
  at once after a command. ``radio/stats`` (latched): the counters, for the boat's records.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String, UInt8MultiArray

from ..core.comms import comm_range_cells
from ..core.fleet_commands import BoatCommands, load_state, save_state
from ..core.fleet_link import FleetLink, status_summary
from . import topics
from .conversions import ScoremapMessageError, bytes_msg, msg_bytes, msg_to_grid, pose_xy
from .diagnostics import Diagnostics, Health
from .fleet_context import FleetParticipant
from .params import (
    NodeStartError,
    ParamSpec,
    declare_specs,
    node_main,
    non_negative,
    non_negative_int,
    positive,
    positive_int,
    publish_safely,
)

NAME = "boat_radio"
SUMMARY = "A boat's link to the fleet: relays its planner's visits to the teammates and theirs back, shore commands."
SPIN_PERIOD = 0.02  # wall seconds between turns of the fleet side
CHECK_PERIOD = 0.25  # wall seconds between checks for repeats, new readers and counters

SPECS = (
    ParamSpec("boat_index", 0, "this boat's index in the fleet", non_negative_int, read_only=True),
    ParamSpec("n_boats", 1, "fleet size: messages from boat indices at or above it are dropped", positive_int,
              read_only=True),
    ParamSpec("digest_period", 30.0, "seconds (node clock) between repeats of the newest broadcast (0 = none)",
              non_negative, read_only=True),
    ParamSpec("status_period", 10.0, "wall seconds between status messages to the shore", positive, read_only=True),
    ParamSpec("range_gate", False, "rehearsals: drop messages from farther than comm_range", read_only=True),
    ParamSpec("comm_range", -1.0, "range as a fraction of D_max for the gate (-1: unset)", read_only=True),
    ParamSpec("comm_range_m", -1.0, "range in metres for the gate (wins; both -1: no gate)", read_only=True),
    ParamSpec("fleet_id", "", "the fleet file's identity: commands of another fleet are refused", read_only=True),
    ParamSpec("keys", "", "the fleet's key store (the shore's command public keys); '' or missing: no commands",
              read_only=True),
    ParamSpec("command_state", "", "file keeping the accepted command counters across restarts ('' = none)",
              read_only=True),
    ParamSpec("sender_counter", "", "file keeping this boat's last envelope counter ('' = memory only)",
              read_only=True),
    ParamSpec("auth_state", "", "file keeping the envelope counters accepted from each teammate ('' = none)",
              read_only=True),
)


class BoatRadio(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        self.fleet = FleetParticipant.from_env()  # first: the computer's fleet participant is participant 0
        super().__init__(NAME)
        p = self.p = declare_specs(self, SPECS)
        self.boat = self.get_namespace().strip("/") or f"boat{p['boat_index']}"
        n = int(p["n_boats"])
        self.link = FleetLink(int(p["boat_index"]), n, float(p["digest_period"]))
        self._auth_path = Path(p["auth_state"]) if p["auth_state"] else None
        self._authenticate(n)
        self.commands = BoatCommands(self.boat, str(p["fleet_id"]), self._public_keys(), p["command_state"] or None)
        self.grid: Any = None
        self.planner_status: dict = {}
        self.phase: dict = {}
        self._readers = 0
        self._stats_sent: dict | None = None
        latched = topics.latched_qos()
        self.visits_in = self.create_publisher(UInt8MultiArray, topics.VISITS_IN, topics.visits_qos())
        self.command_pub = self.create_publisher(String, topics.BOAT_COMMAND, latched_qos_depth(n))
        self.stats_pub = self.create_publisher(String, topics.RADIO_STATS, latched)
        self.create_subscription(UInt8MultiArray, topics.VISITS_OUT, self._on_own, topics.visits_qos())
        self.create_subscription(PoseStamped, topics.POSE, self._on_pose, topics.pose_qos())
        self.create_subscription(Float64MultiArray, topics.SCOREMAP, self._on_scoremap, latched)
        self.create_subscription(String, topics.STATUS, self._on_status, latched)
        self.create_subscription(String, topics.BOAT_STATE, self._on_phase, latched)
        f = self.fleet.node
        self.visits_pub = f.create_publisher(UInt8MultiArray, topics.FLEET_VISITS, topics.fleet_visits_qos(n + 1))
        self.status_pub = f.create_publisher(String, topics.FLEET_STATUS, topics.fleet_status_qos(n + 1))
        f.create_subscription(UInt8MultiArray, topics.FLEET_VISITS, self._on_fleet, topics.fleet_visits_qos(n + 1))
        f.create_subscription(UInt8MultiArray, topics.FLEET_COMMAND, self._on_command, topics.fleet_command_qos(n))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(SPIN_PERIOD, self.fleet.spin_some, clock=steady)
        self.create_timer(CHECK_PERIOD, self._check, clock=steady)
        self.create_timer(float(p["status_period"]), self._send_status, clock=steady)
        self.diagnostics = Diagnostics(self, self._health)
        self.get_logger().info(
            f"{self.boat}: {self.fleet.description}, repeats every {p['digest_period']:g} s, shore commands "
            + ("verified" if self.commands.verifiers else "REFUSED (no command key in the key store)")
            + f", visits sealed and checked with {self._fingerprint}")

    def _authenticate(self, n_boats: int) -> None:
        """The envelope's two sides from the key store's fleet keys (the highest id seals, every id is accepted
        during a rotation); the receiver's counters from the state file."""
        from ..core.auth import AuthError, KeyStore, Receiver, Sealer, SenderCounter, key_fingerprint

        path = str(self.p["keys"])
        try:
            store = KeyStore(path)
            kid, key = store.current_fleet_key()
            keys = store.fleet_keys()
            counter = SenderCounter(self.p["sender_counter"] or None)
        except (AuthError, OSError) as exc:
            raise NodeStartError(f"key store {path!r}: {exc}; the fleet's visits are authenticated: make the keys "
                                 "with `fleet_keys init FLEET.yaml` and copy the store to every boat") from None
        self.link.sealer = Sealer(key, kid, int(self.p["boat_index"]), counter)
        self.link.receiver = Receiver(keys, range(n_boats))
        self.link.restore_auth_state(load_state(self._auth_path))
        self._auth_saved = self.link.auth_state()
        self._fingerprint = f"fleet key {kid} {key_fingerprint(key)}"

    def _public_keys(self) -> dict[int, bytes]:
        from ..core.auth import KeyStore, KeyStoreError

        path = str(self.p["keys"])
        try:
            return KeyStore(path).command_public_keys() if path else {}
        except (KeyStoreError, OSError) as exc:
            self.get_logger().warning(f"key store {path}: {exc}: shore commands will be refused")
            return {}

    # --- local side ----------------------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_own(self, msg: UInt8MultiArray) -> None:
        publish_safely(self.fleet.node, self.visits_pub, bytes_msg(self.link.send(msg_bytes(msg), self._now())))

    def _on_pose(self, msg: PoseStamped) -> None:
        if self.grid is not None:
            self.link.own_cell = self.grid.cell_at(*pose_xy(msg))

    def _on_scoremap(self, msg: Float64MultiArray) -> None:
        try:
            self.grid, _ = msg_to_grid(msg)
        except ScoremapMessageError as exc:
            self.get_logger().warning(f"/scoremap refused: {exc}")
            return
        if self.p["range_gate"]:
            frac, metres = float(self.p["comm_range"]), float(self.p["comm_range_m"])
            if metres >= 0 or frac >= 0:
                self.link.range_cells = comm_range_cells(self.grid, None if metres >= 0 else frac,
                                                         metres if metres >= 0 else None)

    def _on_status(self, msg: String) -> None:
        try:
            status = json.loads(msg.data)
        except ValueError:
            return
        changed = status.get("state") != self.planner_status.get("state")
        self.planner_status = status
        if changed:
            self._send_status()

    def _on_phase(self, msg: String) -> None:
        try:
            self.phase = json.loads(msg.data)
        except ValueError:
            return
        self._send_status()

    # --- fleet side ----------------------------------------------------------------------------------------
    def _on_fleet(self, msg: UInt8MultiArray) -> None:
        verdict = self.link.hear(msg_bytes(msg))
        state = self.link.auth_state()
        if state != self._auth_saved and self._auth_path is not None:
            save_state(self._auth_path, state)  # before the planner acts on it: a reboot refuses its replay
        self._auth_saved = state
        if verdict.passed:
            publish_safely(self, self.visits_in, bytes_msg(verdict.payload))
        elif verdict.reason == "junk":
            self.get_logger().warning(f"/fleet/visits: junk message refused: {verdict.error}",
                                      throttle_duration_sec=10.0)
        elif verdict.reason.startswith("auth_"):
            self.get_logger().warning(f"/fleet/visits: message refused ({verdict.reason[5:]})",
                                      throttle_duration_sec=10.0)

    def _on_command(self, msg: UInt8MultiArray) -> None:
        got = self.commands.receive(msg_bytes(msg))
        if got.command is not None:
            self.get_logger().info(f"shore command {got.command.cmd} (id {got.command.counter}) accepted")
            publish_safely(self, self.command_pub, String(data=json.dumps(got.command.to_dict())))
        elif got.reason not in ("replay", "other_boat"):
            self.get_logger().warning(f"/fleet/command refused: {got.reason}", throttle_duration_sec=10.0)
        if got.ack is not None:
            self._send_status()

    def _send_status(self) -> None:
        summary = status_summary(self.planner_status, {
            "boat": int(self.p["boat_index"]), "name": self.boat, "phase": self.phase.get("phase", "starting"),
            "start_wall": self.phase.get("start_wall"), "acks": list(self.commands.acks),
            "refused_commands": {k: v for k, v in self.commands.refused.items() if v},
            "sent": self.link.counts["sent_messages"], "passed": self.link.counts["passed"], "wall": time.time()})
        publish_safely(self.fleet.node, self.status_pub, String(data=json.dumps(summary)))

    def _check(self) -> None:
        now = self._now()
        readers = self.visits_pub.get_subscription_count()
        data = self.link.new_reader(now) if readers > self._readers else self.link.repeat_due(now)
        self._readers = readers
        if data is not None:
            publish_safely(self.fleet.node, self.visits_pub, bytes_msg(data))
        stats = {**{k: v for k, v in self.link.stats(now).items() if k not in ("time", "sent_bytes_per_s")},
                 "readers": readers, "acks": list(self.commands.acks)}
        if stats != self._stats_sent:
            self._stats_sent = stats
            full = {**self.link.stats(now), "readers": readers, "wall": time.time(),
                    "refused_commands": dict(self.commands.refused), "acks": list(self.commands.acks)}
            publish_safely(self, self.stats_pub, String(data=json.dumps(full)))

    def _health(self) -> Health:
        c = self.link.counts
        values = {**c, "readers": self._readers, **{f"commands_refused_{k}": v for k, v in
                                                     self.commands.refused.items()}}
        if not self.commands.verifiers:
            return Health("warn", "no shore command key: commands refused (the boat starts at start_at)", values)
        if self.link.refused_auth:
            return Health("warn", f"{self.link.refused_auth} visits messages refused by the envelope check "
                          f"(forged, replayed or unsigned); passed {c['passed']}", values)
        return Health("ok", f"sent {c['sent_messages']}, heard {c['heard_messages']}, passed {c['passed']}", values)

    def close(self) -> None:
        self.fleet.close()


def latched_qos_depth(n_boats: int) -> Any:
    return topics.latched_qos(2 * max(1, n_boats) + 2)


def main(argv: list[str] | None = None) -> int:
    return node_main(argv, NAME, SUMMARY, SPECS, BoatRadio)


if __name__ == "__main__":
    raise SystemExit(main())
