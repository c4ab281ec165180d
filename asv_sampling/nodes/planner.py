"""planner: one boat's online informed-sampling planner (the paper's policy), as a ROS 2 node.

Why it is built this way:
- It makes exactly the calls the core simulation makes (``Policy.act`` once per decision with the boat's own
  ``default_rng([seed, boat_index])``, ``Belief.zero`` on every own or heard visit, a broadcast every k samples),
  so that with no communication a ROS mission reproduces ``simulate_team`` of the same seed step for step.
- A cell counts as sampled only when the boat's pose is really in it (arrival radius *and* inside the cell).
- Everything it sampled or heard is journaled (fsync per record) before it acts on it, so a planner killed with
  SIGKILL and restarted with the same ``journal_path`` resumes the same mission: same visited list, heard cells
  zeroed, decision count and RNG state restored, no cell sampled twice.
- Bad input (a malformed /scoremap, junk visit bytes, out-of-range cells) is refused with a log line; the node keeps
  its last good state and keeps planning.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.node import Node

from asv_sampling.core.grid import Cell, Grid
from asv_sampling.nodes.params import (
    ParamSpec,
    declare_specs,
    in_range,
    node_main,
    non_negative,
    non_negative_int,
    positive,
    positive_int,
)
from asv_sampling.nodes.topics import latched_qos, pose_qos, visits_qos

LATCHED = latched_qos()

PATH_PERIOD = 0.5  # s, wall time between Path messages (always sent at the end)
WAITING, RUNNING, DONE, FAILED = "waiting_scoremap", "running", "done", "failed"

SPECS = (
    ParamSpec("boat_index", 0, "this boat's index (RNG stream and tie-breaking)", non_negative_int, read_only=True),
    ParamSpec("theta_file", "", "policy parameters (θ YAML); '' = the shipped config/theta_default.yaml",
              read_only=True),
    ParamSpec("horizon", 100, "samples after the start cell (the path has horizon + 1 cells)", positive_int),
    ParamSpec("comm_period", 10, "broadcast own visits every k samples (0 = never)", non_negative_int),
    ParamSpec("arrival_radius", 1.0, "metres from the target cell centre that count as arrived", positive),
    ParamSpec("time_budget", 0.0, "mission time limit in seconds of ROS time (0 = none)", non_negative),
    ParamSpec("journal_path", "", "crash-safe journal file (JSON lines); '' = no journal (no resume)",
              read_only=True),
    ParamSpec("seed", 0, "mission seed: this boat's RNG is default_rng([seed, boat_index])", non_negative_int,
              read_only=True),
    ParamSpec("greedy", False, "take the most probable action instead of sampling the softmax", read_only=True),
    ParamSpec("gamma", 0.99, "discount for the status's discounted collected score", in_range(0.0, 1.0)),
    ParamSpec("initial_heading", 0, "heading 0..7 at the start (heading3 action set only)", in_range(0, 7),
              read_only=True),
    ParamSpec("n_boats", 0, "fleet size; visits from boat indices >= n_boats are ignored (0 = accept any)",
              non_negative_int),
)


def theta_hash(policy: Any) -> str:
    """Identity of a policy (layout, action set, parametrisation, exact θ) for the journal header."""
    h = hashlib.sha256()
    h.update(json.dumps(
        [policy.layout.to_dict(), policy.action_set, policy.parametrization], sort_keys=True
    ).encode())
    h.update(np.ascontiguousarray(policy.theta, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


def _warm_up(policy: Any) -> None:
    """Compile / load the numba kernels before the mission so the first decision is not seconds late."""
    from asv_sampling.core.features import Belief

    grid = Grid(np.ones((4, 4)))
    policy.act(Belief(grid, policy.layout), (1, 1), 0, np.random.default_rng(0))


class Planner(Node):
    """Per-boat planner; see the module docstring."""

    def __init__(self) -> None:
        super().__init__("planner")
        self.exit_code: int | None = None
        self.p = declare_specs(self, SPECS, on_change=self._on_param)
        from asv_sampling.core.policy import default_theta_path, load_theta

        theta_file = str(self.p["theta_file"]) or str(default_theta_path())
        self.policy = load_theta(theta_file)  # ThetaError -> node_main prints the reason, exit 2
        self.theta_hash = theta_hash(self.policy)
        _warm_up(self.policy)
        self.boat = int(self.p["boat_index"])
        self.name_ = self.get_namespace().strip("/") or f"boat{self.boat}"

        # mission state
        self.state = WAITING
        self.reason = ""
        self.grid: Grid | None = None
        self.map_version = -1
        self.belief: Any = None
        self.rng = np.random.default_rng([int(self.p["seed"]), self.boat])
        self.decisions = 0
        self.heading = int(self.p["initial_heading"])
        self.visited: list[Cell] = []
        self.stamps: list[float] = []  # absolute ROS time of each sample
        self.collected: list[float] = []
        self.heard: list[Cell] = []
        self._heard_set: set[Cell] = set()
        self._heard_msgs: set[tuple[int, int]] = set()
        self._pending_heard: list[Any] = []  # messages before the first map
        self._unjournaled: list[tuple[int, int, list[Cell]]] = []  # heard before the journal exists
        self.outbox: list[Cell] = []
        self.seq = 0
        self.target: Cell | None = None
        self.target_heading = self.heading
        self.t_start: float | None = None
        self.last_stamp: float | None = None
        self.journal: Any = None
        self._path: Any = None
        self._path_dirty, self._path_sent = False, -1e9
        self.latency_ms: list[float] = []
        self.refused = {"scoremap": 0, "visits": 0, "cells": 0, "poses": 0}

        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Path as PathMsg
        from std_msgs.msg import Float64MultiArray, String, UInt8MultiArray

        self.wp_pub = self.create_publisher(PoseStamped, "waypoint", LATCHED)
        self.path_pub = self.create_publisher(PathMsg, "path", LATCHED)
        self.status_pub = self.create_publisher(String, "planner/status", LATCHED)
        self.visits_pub = self.create_publisher(UInt8MultiArray, "visits_out", visits_qos())
        self.create_subscription(Float64MultiArray, "/scoremap", self._on_scoremap, LATCHED)
        self.create_subscription(PoseStamped, "pose", self._on_pose, pose_qos())
        self.create_subscription(UInt8MultiArray, "visits_in", self._on_visits, visits_qos())
        self._String = String
        self.create_timer(PATH_PERIOD, self._flush_path)
        self.get_logger().info(
            f"planner boat {self.boat} ({self.name_}): θ {theta_file} [{self.policy.action_set}, "
            f"{self.policy.parametrization}, hash {self.theta_hash}], horizon {self.p['horizon']}, "
            f"seed {self.p['seed']}; waiting for /scoremap"
        )
        self.publish_status()

    # --- parameters ------------------------------------------------------------------------------------------
    def _on_param(self, name: str, value: Any) -> None:
        self.p[name] = value
        if name in ("horizon", "time_budget") and self.state == RUNNING:
            self._check_end()
        self.publish_status()

    # --- scoremap ------------------------------------------------------------------------------------------------
    def _on_scoremap(self, msg: Any) -> None:
        from asv_sampling.core.features import Belief
        from asv_sampling.nodes.conversions import ScoremapMessageError, msg_to_grid, same_geometry

        try:
            grid, version = msg_to_grid(msg)
        except ScoremapMessageError as exc:
            self.refused["scoremap"] += 1
            kept = f"keeping scoremap v{self.map_version}" if self.grid is not None else "still waiting"
            self.get_logger().error(f"/scoremap message refused ({kept}): {exc}")
            self.publish_status()
            return
        started = bool(self.visited) or self.journal is not None
        if self.grid is not None and started and not same_geometry(self.grid, grid):
            self.refused["scoremap"] += 1
            self.get_logger().error(
                f"/scoremap v{version} refused mid-mission: geometry {grid.shape} @ {grid.resolution} m origin "
                f"{grid.origin} differs from the mission's {self.grid.shape} @ {self.grid.resolution} m origin "
                f"{self.grid.origin}; keeping v{self.map_version}"
            )
            self.publish_status()
            return
        first = self.grid is None
        self.grid, self.map_version = grid, version
        self.belief = Belief(grid, self.policy.layout)
        keep = [c for c in (*self.visited, *self.heard) if grid.in_bounds(c)]
        if keep:
            self.belief.zero_many(keep)  # a new prior never resurrects what was sampled or heard
        self.get_logger().info(f"scoremap v{version} {grid.shape[0]}x{grid.shape[1]} accepted")
        if first:
            for m in self._pending_heard:
                self._merge(m)
            self._pending_heard.clear()
            self._try_resume()
        elif self.state == RUNNING and self.target is not None and not grid.is_navigable(self.target):
            self.get_logger().warning(f"target {self.target} is not navigable in the new map: deciding again")
            self._decide()
        if self.state == WAITING and self.exit_code is None:
            self.state = RUNNING
        self.publish_status()

    # --- journal / resume ----------------------------------------------------------------------------------------
    def _journal_header(self) -> dict[str, Any]:
        assert self.grid is not None
        return {
            "boat": self.boat,
            "seed": int(self.p["seed"]),
            "grid_shape": list(self.grid.shape),
            "theta_hash": self.theta_hash,
            "greedy": bool(self.p["greedy"]),
            "name": self.name_,
        }

    def _fatal(self, text: str) -> None:
        self.state, self.reason = FAILED, text
        self.get_logger().error(text)
        print(f"planner: error: {text}", file=sys.stderr, flush=True)
        self.publish_status()
        self.exit_code = 2

    def _try_resume(self) -> None:
        from asv_sampling.core.journal import Journal, JournalError, read_journal

        path = str(self.p["journal_path"])
        if not path or not Path(path).exists():
            return
        try:
            state, _ = read_journal(path)
            if state is None or not state.samples:
                return  # nothing committed yet: start normally at the first pose
            self.journal, state = Journal.open(path, self._journal_header())
        except (JournalError, OSError) as exc:
            self._fatal(f"cannot resume journal: {exc}")
            return
        assert self.grid is not None
        for rec in state.samples:
            if not self.grid.is_navigable(rec.cell):
                self._fatal(f"{path}: journaled cell {rec.cell} is not navigable in this scoremap")
                return
        self.visited = [s.cell for s in state.samples]
        self.stamps = [s.t for s in state.samples]
        self.t_start = self.stamps[0]
        self.belief.zero_many(self.visited)
        # what each sample collected from the belief (heard cells paid 0); older journals lack it
        self.collected = [s.gained if s.gained is not None
                          else (float(self.grid.scores[s.cell]) if s.cell not in self.visited[:i] else 0.0)
                          for i, s in enumerate(state.samples)]
        self._restore_heard(state)
        last = state.samples[-1]
        self.decisions, self.heading = last.decisions, last.heading
        if last.rng is None:
            self._fatal(f"{path}: last sample record has no RNG state")
            return
        self.rng.bit_generator.state = last.rng
        # visits not yet published go out with the next broadcast (message seq covers samples seq*k+1 .. (seq+1)*k,
        # the first one from the start cell); receivers drop a (sender, seq) they already have
        k, sent = int(self.p["comm_period"]), state.broadcasts
        self.seq = sent
        self.outbox = list(self.visited[sent * k + 1 if sent > 0 and k > 0 else 0:])
        self.get_logger().info(
            f"resumed journal {path}: {len(self.visited)} samples, {len(self.heard)} heard cells, "
            f"{self.decisions} decisions"
        )
        self.state = RUNNING
        self._publish_path(now=True)
        if not self._check_end():
            self._decide()

    def _restore_heard(self, state: Any) -> None:
        """Take the journal's heard cells and message keys back (zeroed in the belief): never forget a teammate."""
        assert self.grid is not None
        for c in state.heard:
            if self.grid.in_bounds(c) and c not in self._heard_set:
                self._heard_set.add(c)
                self.heard.append(c)
        self.belief.zero_many(self.heard)
        self._heard_msgs |= state.heard_msgs

    def _journal(self, method: str, *args: Any) -> None:
        """Write one record; a journal that cannot be written ends the mission (resume would be unsafe)."""
        if self.journal is None or self.exit_code is not None:
            return
        try:
            getattr(self.journal, method)(*args)
        except OSError as exc:
            self._fatal(f"cannot write journal {self.journal.path}: {exc.strerror or exc}")

    def _open_new_journal(self) -> bool:
        from asv_sampling.core.journal import Journal, JournalError

        path = str(self.p["journal_path"])
        if not path:
            return True
        try:
            self.journal, state = Journal.open(path, self._journal_header())
        except (JournalError, OSError) as exc:
            self._fatal(f"cannot open journal: {exc}")
            return False
        self._restore_heard(state)  # heard cells journaled by a run killed before its first sample
        for sender, seq, cells in self._unjournaled:
            self._journal("record_heard", sender, seq, cells)
        self._unjournaled.clear()
        return True

    # --- poses -----------------------------------------------------------------------------------------------
    def _on_pose(self, msg: Any) -> None:
        from asv_sampling.nodes.conversions import pose_cell, pose_xy, stamp_to_sec

        if self.grid is None or self.state in (DONE, FAILED) or self.exit_code is not None:
            return
        if msg.header.frame_id not in ("map", ""):
            self.refused["poses"] += 1
            self.get_logger().warning(
                f"ignored pose in frame {msg.header.frame_id!r}: poses must be in 'map' (ENU metres)",
                throttle_duration_sec=5.0,
            )
            self.publish_status()
            return
        stamp = stamp_to_sec(msg.header.stamp)
        self.last_stamp = stamp
        cell = pose_cell(self.grid, msg)
        if not self.visited:
            if cell is None or not self.grid.is_navigable(cell):
                self.get_logger().warning(
                    f"first pose {pose_xy(msg)} is not in a navigable cell; waiting for one", throttle_duration_sec=5.0
                )
                return
            if not self._open_new_journal():
                return
            self.t_start = stamp
            self.state = RUNNING
            self._sample(cell, stamp)
            if not self._check_end():
                self._decide()
            return
        if self._check_end():
            return
        if self.target is None or cell != self.target:
            return
        tx, ty = self.grid.cell_center(self.target)
        x, y = pose_xy(msg)
        if math.hypot(x - tx, y - ty) > float(self.p["arrival_radius"]):
            return
        self.heading = self.target_heading
        self.target = None
        self._sample(cell, stamp)
        self._maybe_broadcast()
        if not self._check_end():
            self._decide()

    def _sample(self, cell: Cell, stamp: float) -> None:
        """Collect, zero, journal, record: the journal line is on disk before the next decision is made."""
        gained = self.belief.zero(cell)
        self.visited.append(cell)
        self.stamps.append(stamp)
        self.collected.append(gained)
        self.outbox.append(cell)
        self._journal(
            "record_sample", cell, stamp, stamp - (self.t_start or stamp), self.decisions, self.heading,
            self.rng.bit_generator.state, gained,
        )
        self._publish_path()

    def _maybe_broadcast(self) -> None:
        from asv_sampling.core.comms import encode_visits
        from asv_sampling.nodes.conversions import bytes_msg

        k, t = int(self.p["comm_period"]), len(self.visited) - 1
        # due every k samples; after a restart also when the crash fell between a sample and its broadcast
        if k <= 0 or t <= 0 or t // k <= self.seq or not self.outbox:
            return
        self.visits_pub.publish(bytes_msg(encode_visits(self.boat, self.seq, self.outbox)))
        self._journal("record_broadcast", self.seq)
        self.seq += 1
        self.outbox = []

    def _check_end(self) -> bool:
        """Horizon or time budget reached: status done, the last waypoint stays published."""
        if self.state != RUNNING:
            return self.state in (DONE, FAILED)
        if len(self.visited) >= int(self.p["horizon"]) + 1:
            return self._finish("horizon reached")
        budget = float(self.p["time_budget"])
        if budget > 0 and self.t_start is not None and self.last_stamp is not None:
            if self.last_stamp - self.t_start >= budget:
                return self._finish(f"time budget {budget:g} s reached")
        return False

    def _finish(self, reason: str) -> bool:
        self.state, self.reason, self.target = DONE, reason, None
        self.get_logger().info(f"mission done ({reason}): {len(self.visited)} samples")
        self._publish_path(now=True)
        self.publish_status()
        return True

    def _decide(self) -> None:
        from asv_sampling.nodes.conversions import cell_pose

        t0 = time.perf_counter()
        cell = self.visited[-1]
        action = self.policy.act(self.belief, cell, self.heading, self.rng, bool(self.p["greedy"]))
        self.decisions += 1
        if action is None:
            self._finish(f"no valid move from {cell}")
            return
        self.target, self.target_heading = self.policy.step(cell, self.heading, action)
        self.wp_pub.publish(cell_pose(self.grid, self.target, self.get_clock().now().to_msg(), cell))
        self.latency_ms.append(1000.0 * (time.perf_counter() - t0))
        self.publish_status()

    # --- visits from teammates ----------------------------------------------------------------------------------
    def _on_visits(self, msg: Any) -> None:
        from asv_sampling.core.comms import CommsError, decode_visits
        from asv_sampling.nodes.conversions import msg_bytes

        try:
            visit = decode_visits(msg_bytes(msg))
        except CommsError as exc:
            self.refused["visits"] += 1
            self.get_logger().warning(f"visits_in: junk message of {len(msg.data)} bytes refused: {exc}")
            return
        if self.grid is None:
            self._pending_heard.append(visit)
            return
        self._merge(visit)
        self.publish_status()

    def _merge(self, visit: Any) -> None:
        assert self.grid is not None
        log = self.get_logger()
        n = int(self.p["n_boats"])
        if visit.sender == self.boat:
            log.debug(f"visits_in: own message seq {visit.seq} ignored")
            return
        if n > 0 and visit.sender >= n:
            self.refused["visits"] += 1
            log.warning(f"visits_in: message from unknown boat {visit.sender} (fleet of {n}) ignored")
            return
        key = (visit.sender, visit.seq)
        if key in self._heard_msgs:
            log.info(f"visits_in: duplicate message boat {visit.sender} seq {visit.seq} ignored")
            return
        self._heard_msgs.add(key)
        fresh: list[Cell] = []
        bad: list[Cell] = []
        for cell in visit.cells:
            if not self.grid.is_navigable(cell):
                bad.append(cell)
            elif cell not in self._heard_set:
                self._heard_set.add(cell)
                self.heard.append(cell)
                fresh.append(cell)
        if bad:
            self.refused["cells"] += len(bad)
            log.warning(
                f"visits_in: boat {visit.sender} seq {visit.seq}: {len(bad)} cell(s) outside the map or not "
                f"navigable ignored, first {bad[0]}"
            )
        if not fresh:
            return
        self.belief.zero_many(fresh)
        if self.journal is not None:
            self._journal("record_heard", visit.sender, visit.seq, fresh)
        else:
            self._unjournaled.append((visit.sender, visit.seq, fresh))

    # --- outputs -----------------------------------------------------------------------------------------------
    def _publish_path(self, now: bool = False) -> None:
        """Publish the visited path, at most every PATH_PERIOD s unless ``now``.

        Why throttled: the Path grows with the mission and converting it to a message costs O(H), so publishing
        it on every sample would make a mission O(H^2); RViz and recorders do not need every step instantly
        (the status carries the full visited list on every sample).
        """
        from asv_sampling.nodes.conversions import cell_pose, path_msg, sec_to_stamp

        self._path_dirty = True
        wall = time.monotonic()
        if self.grid is None or (not now and wall - self._path_sent < PATH_PERIOD):
            return
        self._path_dirty, self._path_sent = False, wall
        if self._path is None or len(self._path.poses) > len(self.visited):
            self._path = path_msg(self.grid, self.visited, [sec_to_stamp(t) for t in self.stamps])
        while len(self._path.poses) < len(self.visited):
            i = len(self._path.poses)
            self._path.poses.append(
                cell_pose(self.grid, self.visited[i], sec_to_stamp(self.stamps[i]), self.visited[i - 1] if i else None)
            )
        if self.stamps:
            self._path.header.stamp = sec_to_stamp(self.stamps[-1])
        self.path_pub.publish(self._path)

    def _flush_path(self) -> None:
        """Timer (node clock, so possibly fast sim time): send a pending path, still at most every PATH_PERIOD."""
        if self._path_dirty:
            self._publish_path()

    def status(self) -> dict[str, Any]:
        t0 = self.t_start
        gamma = float(self.p["gamma"])
        lat = self.latency_ms
        return {
            "boat": self.boat,
            "name": self.name_,
            "state": self.state,
            "reason": self.reason,
            "samples": len(self.visited),
            "visited_count": len(set(self.visited)),
            "horizon": int(self.p["horizon"]),
            "waypoint": list(self.target) if self.target is not None else (
                list(self.visited[-1]) if self.visited else None),
            "mission_time": (self.last_stamp - t0) if (t0 is not None and self.last_stamp is not None) else 0.0,
            "visited": [list(c) for c in self.visited],
            "sampled_at": [s - t0 for s in self.stamps] if t0 is not None else [],
            "heard": len(self.heard),
            "decisions": self.decisions,
            "collected": float(sum(self.collected)),
            "discounted_collected": float(sum(v * gamma**i for i, v in enumerate(self.collected))),
            "map_version": self.map_version,
            "messages_sent": self.seq,
            "refused": dict(self.refused),
            "decision_ms": {
                "last": lat[-1] if lat else None,
                "mean": float(np.mean(lat)) if lat else None,
                "max": float(np.max(lat)) if lat else None,
            },
        }

    def publish_status(self) -> None:
        self.status_pub.publish(self._String(data=json.dumps(self.status())))

    def close(self) -> None:
        if self.journal is not None:
            self.journal.close()


def main(argv: list[str] | None = None) -> int:
    from asv_sampling.core.policy import ThetaError

    return node_main(argv, "planner", __doc__.strip().splitlines()[0], SPECS, Planner, (ThetaError,))


if __name__ == "__main__":
    raise SystemExit(main())
