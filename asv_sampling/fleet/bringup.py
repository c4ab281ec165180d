"""Bring up one computer of a fleet on a real radio: a boat (``fleet_mission --boat N``) or the shore (``--shore``).

Why a runner apart from ``fleet/runner.py``: here nothing is central. The process list is
``processes.build_boat_processes`` / ``build_shore_processes`` (the same list ``boat.launch.py`` and
``shore.launch.py`` start), every process gets its computer's environment (``network.local_env``: its own DDS
domain, LOCALHOST; the fleet participant also the radio profile, ``network.fleet_process_env``), and the
computer's main node decides everything else: the ``boat_recorder`` (start, hold, end, records) or the
``shore_station``. This runner only spawns, waits for that node to exit (its exit code is ours), and stops the
rest: SIGINT first (clean rclpy shutdown, partial records), then harder.

A process other than the main one that exits early ends the bring-up (exit 1, its last error line logged): a boat
without its planner or radio is no boat. Run the same command again with the same ``--out`` to resume: the planner
continues its journal, the recorder appends to ``status.jsonl`` and starts ``bag/<k+1>``.
"""

from __future__ import annotations

import json
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..procs import ros_env, spawn_module, stop_process, stop_processes
from .model import FleetConfig
from .network import apply_env, local_env, write_profile
from .processes import ProcessSpec
from .runner import _error_line


@dataclass
class _Child:
    spec: ProcessSpec
    proc: subprocess.Popen
    log: Path


class ComputerRunner:
    """Spawn ``specs`` for ``computer`` (a boat's name or 'shore'), wait for ``main`` (the node whose exit ends it)."""

    def __init__(self, fleet: FleetConfig, computer: str, specs: list[ProcessSpec], out_dir: str | Path, main: str,
                 *, log: Callable[[str], None] = print, stop_event: threading.Event | None = None) -> None:
        self.fleet, self.computer, self.specs, self.main = fleet, computer, specs, main
        self.out = Path(out_dir)
        self.log = log
        self.stop_event = stop_event or threading.Event()
        self.children: list[_Child] = []

    def _spawn(self, spec: ProcessSpec, base: dict[str, str]) -> _Child:
        params_file = None
        if spec.ros:
            params_file = self.out / "params" / f"{spec.key}.yaml"
            params_file.write_text(spec.params_yaml())
        log_path = self.out / "logs" / f"{spec.key}.log"
        env = {**base, **spec.env}
        with open(log_path, "a") as fh:
            fh.write(f"--- {time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())} start\n")
            fh.flush()
            if spec.argv:
                proc = subprocess.Popen(list(spec.argv), env=env, stdout=fh, stderr=subprocess.STDOUT,
                                        start_new_session=True)
            else:
                proc = spawn_module(spec.module, spec.ros_args(params_file), env=env, stdout=fh,
                                    stderr=subprocess.STDOUT)
        child = _Child(spec, proc, log_path)
        self.children.append(child)
        return child

    def run(self) -> int:
        """Bring the computer up; the main node's exit code (130 after a stop request)."""
        for sub in ("params", "logs"):
            (self.out / sub).mkdir(parents=True, exist_ok=True)
        (self.out / "fleet.json").write_text(json.dumps(self.fleet.to_dict(), indent=1))
        write_profile(self.fleet, self.out / "params")
        base = apply_env(ros_env(log_dir=self.out / "logs" / "ros", localhost_only=False),
                         local_env(self.fleet, self.computer))
        main: _Child | None = None
        try:
            for spec in self.specs:
                child = self._spawn(spec, base)
                if spec.name == self.main:
                    main = child
            assert main is not None, f"no {self.main} among the processes"
            self.log(f"fleet_mission: {self.computer}: started {len(self.children)} processes "
                     f"(local domain {base['ROS_DOMAIN_ID']}, fleet domain {self.fleet.network.fleet_domain_id}); "
                     f"logs in {self.out / 'logs'}")
            return self._wait(main)
        finally:
            self._stop_all(main)

    def _wait(self, main: _Child) -> int:
        while True:
            if self.stop_event.is_set():
                stop_process(main.proc, timeout=20.0)  # SIGINT: it writes its records first
                return 130
            code = main.proc.poll()
            if code is not None:
                if code != 0:
                    self.log(f"fleet_mission: {self.computer}: {self.main} exited {code}: {_error_line(main.log)}")
                return code
            for c in self.children:
                if c is not main and c.proc.poll() is not None:
                    self.log(f"fleet_mission: {self.computer}: {c.spec.key} exited with code {c.proc.returncode}: "
                             f"{_error_line(c.log)} (log {c.log}); stopping this computer's bring-up")
                    stop_process(main.proc, timeout=20.0)
                    return 1
            time.sleep(0.2)

    def _stop_all(self, main: _Child | None) -> None:
        """SIGINT every process still running (the main one first), then wait; escalate if needed."""
        order = ([main] if main is not None else []) + [c for c in self.children if c is not main]
        stop_processes([c.proc for c in order], timeout=15.0)
