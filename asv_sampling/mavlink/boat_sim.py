"""A MAVLink boat that behaves like ArduPilot Rover (frame "motorboat") on the wire: the server and its parts.

Why: the bridge must work unchanged against ArduPilot SITL and a real boat, and CI has neither. This emulator
reproduces what a ground station sees from Rover (GCS_MAVLink_Rover.cpp, mode.cpp, failsafe.cpp, AP_Arming,
AP_Mission behaviour). One concept a module:

* ``sim_config``: the options (:class:`BoatSimConfig`, ArduPilot parameter names in comments) and Rover's numbers;
* ``sim_motion``: the hull (WGS-84 integration, ArduPilot's flat-earth Location math, steering, loiter law);
* ``sim_modes``: boot phases, modes and arming, GUIDED legs, arrival and loiter, RTL, AUTO, the GCS failsafe;
* ``sim_vehicle``: :class:`BoatSim`, the vehicle's state and clock and its MAVLink side (heartbeats, commands,
  streams, parameters);
* ``sim_mission``: ArduPilot's side of the mission protocol (mission and fence stores, AUTO's current item);
* here, :class:`BoatSimServer`: the vehicle served over TCP (as SITL's port 5760) and optionally UDP, one parser
  per connected ground station, plain-text junk on the port while initialising ("Init Gyro", "*", as SITL
  prints), and MAVLink 2 signing as ArduPilot's (``sim_signing``: a key at start or by SETUP_SIGNING; then
  outgoing messages signed, unsigned or wrongly signed or replayed input refused and counted).

All times are autopilot (simulated) time; ``speedup`` runs it faster than the wall clock, like SITL.
"""

from __future__ import annotations

import logging
import select
import socket
import threading
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .sim_config import (
    MODE_AUTO,
    MODE_GUIDED,
    MODE_HOLD,
    MODE_INITIALISING,
    MODE_MANUAL,
    MODE_RTL,
    BoatSimConfig,
    SimConfigError,
)
from .sim_signing import SETUP_SIGNING_ID, SimSigning
from .sim_vehicle import BoatSim

__all__ = ["MODE_AUTO", "MODE_GUIDED", "MODE_HOLD", "MODE_INITIALISING", "MODE_MANUAL", "MODE_RTL", "BoatSim",
           "BoatSimConfig", "BoatSimServer", "SimConfigError"]

LOG = logging.getLogger("asv_sampling.boat_sim")


class _Link:
    """One connected ground station: its socket and its own parser (the signing check is the vehicle's)."""

    def __init__(self, sock: socket.socket | None, addr, cfg: BoatSimConfig) -> None:
        self.sock = sock
        self.addr = addr
        self.parser = mavlink2.MAVLink(None, srcSystem=cfg.sysid, srcComponent=cfg.compid)
        self.parser.robust_parsing = True  # no key here: every message parses, SimSigning decides


class BoatSimServer:
    """Serves one BoatSim over TCP (as SITL's port 5760) and optionally UDP; runs in its own thread."""

    def __init__(self, cfg: BoatSimConfig, tcp_port: int | None = 5760, host: str = "127.0.0.1",
                 udp_out: tuple[str, int] | None = None,
                 on_receive: Callable[[float, object], None] | None = None) -> None:
        self.cfg = cfg.validate()
        self.on_receive = on_receive
        self._links: list[_Link] = []
        self._lock = threading.Lock()
        self.encoder = mavlink2.MAVLink(None, srcSystem=cfg.sysid, srcComponent=cfg.compid)
        self.signing = SimSigning.with_key(cfg.signing_key)
        self._gps_time_given = False
        self.sim = BoatSim(cfg, self._broadcast)
        self._listen: socket.socket | None = None
        if tcp_port is not None:
            self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                self._listen.bind((host, tcp_port))
            except OSError as e:
                self._listen.close()
                raise SimConfigError(f"boat sim: cannot listen on tcp {host}:{tcp_port}: {e.strerror}") from None
            self._listen.listen(4)
            self._listen.setblocking(False)
        self.port = self._listen.getsockname()[1] if self._listen is not None else None
        self._udp: socket.socket | None = None
        if udp_out is not None:
            self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._udp.bind((host, 0))
            self._udp.setblocking(False)
            self._links.append(_Link(None, udp_out, cfg))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0_wall: float | None = None
        self.bytes_sent = 0

    @property
    def connection_string(self) -> str:
        return f"tcp:127.0.0.1:{self.port}"

    def sim_time(self) -> float:
        return 0.0 if self._t0_wall is None else (time.monotonic() - self._t0_wall) * self.cfg.speedup

    def _broadcast(self, msg) -> None:
        sg, enc = self.signing, self.encoder.signing
        enc.secret_key, enc.sign_outgoing, enc.link_id = sg.key, sg.enabled, 1  # the link id is the channel
        if sg.enabled:
            enc.timestamp = max(enc.timestamp, sg.timestamp)
        data = msg.pack(self.encoder)
        if sg.enabled:
            sg.timestamp = max(sg.timestamp, enc.timestamp)
        with self._lock:
            links = list(self._links)
        for link in links:
            self._write(link, data)

    def _write(self, link: _Link, data: bytes) -> None:
        try:
            if link.sock is not None:
                link.sock.sendall(data)
            elif self._udp is not None:
                self._udp.sendto(data, link.addr)
            self.bytes_sent += len(data)
        except OSError:
            self._drop(link)

    def _drop(self, link: _Link) -> None:
        with self._lock:
            if link in self._links and link.sock is not None:
                self._links.remove(link)
                try:
                    link.sock.close()
                except OSError:
                    pass

    def _junk(self) -> None:
        """SITL prints calibration progress as plain text on its MAVLink port."""
        if self.cfg.junk and self.sim.mode == MODE_INITIALISING:
            with self._lock:
                links = [lk for lk in self._links if lk.sock is not None]
            for link in links:
                self._write(link, b"*")

    def start(self) -> BoatSimServer:
        self._t0_wall = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=f"boat_sim_{self.cfg.sysid}_{self.port}", daemon=True)
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        self._t0_wall = time.monotonic()
        self._run()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        with self._lock:
            links, self._links = self._links, []
        for link in links:
            if link.sock is not None:
                try:
                    link.sock.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                link.sock.close()
        for s in (self._listen, self._udp):
            if s is not None:
                s.close()

    def _run(self) -> None:
        period = 1.0 / self.cfg.tick_hz
        next_junk = 0.0
        while not self._stop.is_set():
            with self._lock:
                socks = [lk.sock for lk in self._links if lk.sock is not None]
            rlist = socks + [s for s in (self._listen, self._udp) if s is not None]
            try:
                ready, _, _ = select.select(rlist, [], [], period)
            except (OSError, ValueError):
                ready = []
            now = time.monotonic()
            for s in ready:
                if s is self._listen:
                    try:
                        conn, addr = s.accept()
                    except OSError:
                        continue
                    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                    link = _Link(conn, addr, self.cfg)
                    with self._lock:
                        self._links.append(link)
                    if self.cfg.junk and self.sim.mode == MODE_INITIALISING:
                        self._write(link, b"Init Gyro")
                    LOG.info("boat %d: GCS connected from %s", self.cfg.sysid, addr)
                elif s is self._udp:
                    try:
                        data, _addr = s.recvfrom(65536)
                    except OSError:
                        continue
                    udp_links = [lk for lk in self._links if lk.sock is None]
                    if udp_links:
                        self._feed(udp_links[0], data, now)
                else:
                    link = next((lk for lk in self._links if lk.sock is s), None)
                    if link is None:
                        continue
                    try:
                        data = s.recv(65536)
                    except OSError:
                        data = b""
                    if not data:
                        LOG.info("boat %d: GCS %s disconnected", self.cfg.sysid, link.addr)
                        self._drop(link)
                        continue
                    self._feed(link, data, now)
            t = self.sim_time()
            self.sim.advance(t)
            if not self._gps_time_given and self.sim.boot_t >= self.cfg.gps_fix_s:
                self._gps_time_given = True
                self.signing.gps_time()
            if t >= next_junk:
                next_junk = t + 0.25
                self._junk()

    def _feed(self, link: _Link, data: bytes, wall: float) -> None:
        msgs = link.parser.parse_buffer(data) or []
        for msg in msgs:
            if msg.get_type() == "BAD_DATA" or not self.signing.accept(msg.get_msgbuf(), msg.get_msgId()):
                continue
            if self.on_receive is not None:
                self.on_receive(wall, msg)
            if msg.get_msgId() == SETUP_SIGNING_ID:
                self._setup_signing(msg)
            else:
                self.sim.handle(msg, wall)

    def _setup_signing(self, msg) -> None:
        """GCS_MAVLINK::handle_setup_signing: store the key, on every link at once (refused while armed)."""
        if msg.target_system not in (0, self.cfg.sysid):
            return
        err = self.signing.setup(bytes(msg.secret_key), int(msg.initial_timestamp), self.sim.armed)
        if err is not None:
            self.sim.statustext(mavlink2.MAV_SEVERITY_WARNING, err)
        LOG.info("boat %d: SETUP_SIGNING %s", self.cfg.sysid, err or ("key set" if self.signing.enabled else "off"))

