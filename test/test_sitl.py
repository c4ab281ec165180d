"""fleet_mission against real ArduPilot Rover SITL (motorboat), when a build is there.

Runs when ``ARDUPILOT_SITL`` points at an ``ardurover`` binary; ``ARDUPILOT_DEFAULTS`` gives its parameter files
(comma-separated, default ``<ardupilot>/Tools/autotest/default_params/rover.parm,motorboat.parm`` next to the
binary's tree). Skipped, with that reason, otherwise: CI cannot build ArduPilot, and the always-run tests use the
project's boat simulator, which reproduces what these scenarios taught (arrival and loiter, the re-send effect,
the pre-EKF zero position, HOLD drift).

Each SITL instance I runs in its own scratch folder with ``--model motorboat --defaults ... -I I --home
LAT,LON,0,HDG --speedup S`` and serves MAVLink on tcp:127.0.0.1:5760 + 10 I; homes are the boats' start cells.
SITL's motorboat creeps astern ~6-8 m after boot (its model sees full reverse before the firmware drives the
servos), which takes a boat homed on a corner cell out of the field (the planner would first send it back to
the nearest navigable cell); so each home *faces away from the field centre* (HDG) and the creep carries the boat
inwards. The planner starts from the cell the boat is really in (the report's start cell).
The mission clock runs at the same rate as SITL (``mavlink.speedup`` = SITL ``--speedup``). Stock parameters
(rover.parm + motorboat.parm: WP_RADIUS 3, LOIT_RADIUS 2, SIM_WIND_SPD 3 and SIM_WAVE_ENABLE 1, which do not move
this hull, and a malformed SIM_TIDE line, so no current).

Start-up: SITL blocks until a client connects to its first port, and about one start in ten exits silently ~1 s
after that connection. The harness makes that first connection itself, watches the process and the heartbeat
bytes for ``STARTUP_CHECK_S`` wall seconds, closes it (SITL accepts the mission's connection later), and restarts
an instance that died, up to ``START_TRIES`` times. The autopilot clock starts at the harness's connection.

Options (environment): ``ARDUPILOT_SITL_SPEEDUP`` (default 4), ``ARDUPILOT_SITL_INSTANCE`` (first instance
number, default 0), ``ARDUPILOT_SITL_FAULT_AFTER`` (wall seconds after the mission clock started, i.e.
fleet_mission's ``clock started`` line, before the kill or stop, default 8: about a third into a 20-sample
mission at speedup 4), ``ARDUPILOT_SITL_STOP_S`` (how long the SIGSTOP lasts, default 10; above the fleet's
``lost_after``, 10 wall s, the boat is declared lost and must rejoin). Each test prints one ``SITL scenario`` line: exit code, wall time, steps, team reward.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

SITL = os.environ.get("ARDUPILOT_SITL", "")
if not (SITL and os.path.isfile(SITL) and os.access(SITL, os.X_OK)):
    pytest.skip("ARDUPILOT_SITL does not point at an executable ardurover binary "
                f"({SITL or 'unset'}): real-SITL scenarios skipped", allow_module_level=True)


def _defaults() -> str:
    given = os.environ.get("ARDUPILOT_DEFAULTS", "")
    if given:
        files = given.split(",")
    else:  # <ardupilot>/build/sitl/bin/ardurover -> <ardupilot>/Tools/autotest/default_params
        params = Path(SITL).resolve().parents[3] / "Tools" / "autotest" / "default_params"
        files = [str(params / "rover.parm"), str(params / "motorboat.parm")]
    missing = [f for f in files if not os.path.isfile(f)]
    if missing:
        pytest.skip(f"ARDUPILOT_DEFAULTS: parameter file(s) not found: {missing}", allow_module_level=True)
    return ",".join(files)


DEFAULTS = _defaults()
SPEEDUP = float(os.environ.get("ARDUPILOT_SITL_SPEEDUP", "4"))
I0 = int(os.environ.get("ARDUPILOT_SITL_INSTANCE", "0"))
FAULT_AFTER = float(os.environ.get("ARDUPILOT_SITL_FAULT_AFTER", "8"))
STOP_S = float(os.environ.get("ARDUPILOT_SITL_STOP_S", "10"))


def _port_free(port: int) -> bool:
    """Nothing listens on ``port``. SO_REUSEADDR as SITL binds it: a killed instance's connections linger in
    TIME_WAIT for a minute and must not fail the next scenario (they do not stop SITL binding)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


STARTUP_CHECK_S = 3.0
START_TRIES = 3


def fleet_yaml(tmp_path: Path, n_boats: int, horizon: int, time_limit: float) -> Path:
    cfg = tmp_path / "fleet.yaml"
    boats = ", ".join(f"{{name: boat{i}}}" for i in range(n_boats))
    cfg.write_text(
        "field: fields/demo_bay.npz\n"
        f"n_boats: {n_boats}\n"
        f"horizon: {horizon}\n"
        "seed: 0\n"
        "start: corners\n"
        f"time_limit: {time_limit}\n"
        "comms: {comm_range: 0.2}\n"
        f"mavlink: {{speedup: {SPEEDUP}}}\n"
        f"boats: [{boats}]\n"
    )
    return cfg


def install_keys(cfg: Path, conns: list[str]) -> None:
    """fleet_keys init, then install-signing on each SITL over its SERIAL0 (ArduPilot's channel 0, the trusted
    USB-like port), as at the dock; the bridges then sign with the store's keys."""
    from asv_sampling.cli import fleet_keys

    assert fleet_keys.main(["init", str(cfg)]) == 0
    for i, conn in enumerate(conns):
        assert fleet_keys.main(["install-signing", str(cfg), "--boat", f"boat{i}", "--connection", conn]) == 0


def start_homes(cfg: Path) -> list[tuple[float, float, float]]:
    """Each boat's start cell centre as latitude/longitude, and a heading away from the field centre: SITL homes."""
    from asv_sampling.core.geodesy import enu_to_geodetic
    from asv_sampling.fleet.loading import load_fleet
    from asv_sampling.fleet.placement import load_field, with_starts

    fleet = load_fleet(cfg)
    grid = load_field(fleet)
    assert grid.geo_origin is not None, "the field needs a geodetic origin for SITL homes"
    fleet = with_starts(fleet, grid)
    h, w = grid.shape
    cx, cy = grid.origin[0] + w * grid.resolution / 2.0, grid.origin[1] + h * grid.resolution / 2.0
    out = []
    for b in fleet.boats:
        x, y = grid.cell_center(b.start)
        heading = math.degrees(math.atan2(x - cx, y - cy)) % 360.0  # from north, clockwise: away from the centre
        out.append((*enu_to_geodetic(x, y, grid.geo_origin[0], grid.geo_origin[1]), heading))
    return out


class Sitl:
    """ardurover instances, one scratch folder and process group each; stopped (SIGCONT first) at the end."""

    def __init__(self, tmp_path: Path) -> None:
        self.tmp = tmp_path
        self.procs: list[subprocess.Popen] = []

        self.restarts = 0  # starts that died right after the first connection and were retried

    def start(self, homes: list[tuple[float, float, float]]) -> list[str]:
        conns = []
        for k, home in enumerate(homes):
            inst = I0 + k
            port = 5760 + 10 * inst
            if not _port_free(port):
                pytest.fail(f"SITL instance {inst}: tcp port {port} is in use (set ARDUPILOT_SITL_INSTANCE)")
            for attempt in range(START_TRIES):
                proc = self._launch(inst, home, attempt)
                why = self._check_alive(proc, port)
                if why is None:
                    break
                self.restarts += 1
                print(f"SITL instance {inst}: start {attempt + 1} failed ({why}); retrying")
                proc.wait(5)
            else:
                pytest.fail(f"SITL instance {inst} did not start in {START_TRIES} tries: {why}")
            self.procs.append(proc)
            conns.append(f"tcp:127.0.0.1:{port}")
        return conns

    def _launch(self, inst: int, home: tuple[float, float, float], attempt: int) -> subprocess.Popen:
        run = self.tmp / f"sitl{inst}" / f"try{attempt}"  # fresh eeprom.bin each try
        run.mkdir(parents=True)
        log = open(run / "sitl.log", "w")  # noqa: SIM115 - the child owns it
        lat, lon, hdg = home
        return subprocess.Popen(
            [SITL, "--model", "motorboat", "--defaults", DEFAULTS, f"-I{inst}", "--home",
             f"{lat:.8f},{lon:.8f},0,{hdg:.0f}", "--speedup", repr(SPEEDUP)],
            cwd=run, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)

    @staticmethod
    def _check_alive(proc: subprocess.Popen, port: int) -> str | None:
        """Be the connection SITL waits for, for STARTUP_CHECK_S: None if it kept running and sending."""
        deadline = time.monotonic() + 20.0
        while True:  # the listener comes up after the binary loaded its defaults
            try:
                sock = socket.create_connection(("127.0.0.1", port), timeout=1.0)
                break
            except OSError:
                if proc.poll() is not None:
                    return f"exited with {proc.returncode} before listening"
                if time.monotonic() > deadline:
                    return f"no listener on tcp {port} after 20 s"
                time.sleep(0.2)
        got, t_end = 0, time.monotonic() + STARTUP_CHECK_S
        with sock:
            sock.settimeout(0.2)
            while time.monotonic() < t_end:
                try:
                    data = sock.recv(65536)
                except TimeoutError:
                    continue
                except OSError:
                    data = b""
                if not data:
                    break
                got += len(data)
        time.sleep(0.2)
        if proc.poll() is not None:
            return f"exited with {proc.returncode} {got} bytes after the first connection"
        return None if got else "connected but sent nothing"

    def stop(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGCONT)
                os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)


@pytest.fixture
def sitl(tmp_path):
    s = Sitl(tmp_path)
    yield s
    s.stop()


def run_mission(tmp_path: Path, env: dict, sitl: Sitl, n_boats: int, horizon: int, time_limit: float = 900.0,
                fault: tuple[int, str] | None = None) -> tuple[int, dict, float, str]:
    """SITL for each boat, then fleet_mission --autopilot mavlink; ``fault`` = (boat, 'kill' | 'stop')."""
    cfg = fleet_yaml(tmp_path, n_boats, horizon, time_limit)
    conns = sitl.start(start_homes(cfg))
    install_keys(cfg, conns)  # a signed fleet, as every real one (autopilot: mavlink) is by default
    out = tmp_path / "out"
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "asv_sampling.cli.fleet_mission", "--config", str(cfg), "--autopilot", "mavlink",
         "--connections", ";".join(conns), "--no-bag", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    lines: list[str] = []
    clock_started = threading.Event()
    done = threading.Event()

    def read() -> None:
        for line in proc.stdout:
            lines.append(line)
            if "clock started" in line:
                clock_started.set()

    def inject(boat: int, what: str) -> None:
        """The fault, FAULT_AFTER wall s into the mission (never before its clock started)."""
        if not clock_started.wait(time_limit) or done.wait(FAULT_AFTER):
            return
        pg = sitl.procs[boat].pid
        os.killpg(pg, signal.SIGKILL if what == "kill" else signal.SIGSTOP)
        print(f"fault: boat{boat} autopilot {what} at {time.monotonic() - t0:.1f} s wall")
        if what == "stop":
            done.wait(STOP_S)
            os.killpg(pg, signal.SIGCONT)
            print(f"fault: boat{boat} autopilot continued at {time.monotonic() - t0:.1f} s wall")

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    faulter = threading.Thread(target=inject, args=fault, daemon=True) if fault is not None else None
    if faulter is not None:
        faulter.start()
    try:
        proc.wait(timeout=time_limit + 300)
    finally:
        done.set()
        if proc.poll() is None:
            proc.kill()
        reader.join(10)
        if faulter is not None:
            faulter.join(15)
    text = "".join(lines)
    wall = time.monotonic() - t0
    (tmp_path / "fleet_mission.out").write_text(text)
    report = json.loads((out / "report.json").read_text()) if (out / "report.json").exists() else {}
    steps = [len(b["visited"]) - 1 for b in report.get("boats", [])]
    states = [(b["name"], b["state"], b["failed"], b["reason"]) for b in report.get("boats", [])]
    print(f"SITL scenario {n_boats} boat(s), horizon {horizon}, fault {fault}: exit {proc.returncode}, "
          f"wall {wall:.0f} s, steps {steps}, team reward {report.get('team', {}).get('discounted_reward')}, "
          f"SITL restarts {sitl.restarts}, boats {states}")
    return proc.returncode, report, wall, text


@pytest.mark.timeout(1200)
def test_one_boat(tmp_path, ros_env, sitl) -> None:
    rc, report, _, text = run_mission(tmp_path, ros_env, sitl, 1, 8)
    assert rc == 0, text[-3000:]
    assert report["complete"] and len(report["boats"][0]["visited"]) == 9


@pytest.mark.timeout(1500)
def test_three_boats_stock_parameters_twenty_samples(tmp_path, ros_env, sitl) -> None:
    rc, report, _, text = run_mission(tmp_path, ros_env, sitl, 3, 20)
    assert rc == 0, text[-3000:]
    assert [len(b["visited"]) - 1 for b in report["boats"]] == [20, 20, 20]


@pytest.mark.timeout(1500)
def test_killed_autopilot_others_complete_report_says_why(tmp_path, ros_env, sitl) -> None:
    rc, report, _, text = run_mission(tmp_path, ros_env, sitl, 3, 20, fault=(1, "kill"))
    boats = report["boats"]
    assert len(boats[0]["visited"]) - 1 == 20 and len(boats[2]["visited"]) - 1 == 20, text[-3000:]
    b1 = boats[1]
    assert b1["failed"] or b1["state"] not in ("done", None), b1
    assert "no pose" in b1["reason"] and "mission time" in b1["reason"], b1  # which boat, why, since when
    assert "boat1" in report["failures"] and "boat1 lost" in text


@pytest.mark.timeout(1500)
def test_stopped_autopilot_rejoins_and_completes(tmp_path, ros_env, sitl) -> None:
    rc, report, _, text = run_mission(tmp_path, ros_env, sitl, 3, 20, fault=(1, "stop"))
    assert rc == 0, text[-3000:]
    assert [len(b["visited"]) - 1 for b in report["boats"]] == [20, 20, 20]
    assert not any(b["failed"] for b in report["boats"])
