"""SETUP_SIGNING installation (mavlink/signing_setup.py) over a real TCP socket with real pymavlink on both ends.

The project's boat simulator does not handle SETUP_SIGNING yet (mavlink/boat_sim.py: a key is given at start
only), so the autopilot end here is a small MAVLink 2 endpoint that does what ArduPilot's
GCS_MAVLINK::handle_setup_signing does: store the key and initial timestamp, then sign every message it sends.
"""

from __future__ import annotations

import socket
import threading
import time

import pytest

from asv_sampling.core.auth import key_fingerprint
from asv_sampling.mavlink.protocol import mavlink
from asv_sampling.mavlink.signing_setup import SigningSetupError, install_signing, signing_timestamp

NEW = bytes(range(100, 132))
OLD = bytes(range(1, 33))


class _SockFile:
    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock

    def write(self, data: bytes) -> None:
        self.sock.sendall(data)


class AutopilotEnd(threading.Thread):
    """Heartbeats at 10 Hz from system 7; takes the key of a SETUP_SIGNING when ``obeys`` (and, holding a key,
    only when the request itself is signed with it, as a port that refuses unsigned messages does)."""

    def __init__(self, obeys: bool = True, key: bytes | None = None) -> None:
        super().__init__(daemon=True)
        self.obeys = obeys
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.key = key
        self.requests: list[tuple[bytes, int, bool]] = []  # (key, timestamp, request was signed)
        self.stop = threading.Event()

    def run(self) -> None:
        self.server.settimeout(10.0)
        conn, _ = self.server.accept()
        conn.settimeout(0.05)
        mav = mavlink.MAVLink(_SockFile(conn), srcSystem=7, srcComponent=1)
        mav.robust_parsing = True
        if self.key is not None:
            self._sign_with(mav, self.key, 1)
        next_hb = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if now >= next_hb:
                mav.heartbeat_send(mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 4, 0)
                next_hb = now + 0.1
            try:
                data = conn.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                break
            if not data:
                break
            for msg in mav.parse_buffer(data) or []:
                if msg.get_type() == "SETUP_SIGNING" and msg.target_system == 7:
                    key = bytes(msg.secret_key)
                    self.requests.append((key, msg.initial_timestamp, msg.get_signed()))
                    if self.obeys and (self.key is None or msg.get_signed()):
                        self._sign_with(mav, key, msg.initial_timestamp)
        conn.close()
        self.server.close()

    def _sign_with(self, mav, key: bytes, stamp: int) -> None:
        self.key = key
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 0
        mav.signing.timestamp = stamp
        mav.signing.allow_unsigned_callback = lambda _mav, _msgid: True


@pytest.fixture
def autopilot(request):
    end = AutopilotEnd(**getattr(request, "param", {}))
    end.start()
    yield end
    end.stop.set()
    end.join(timeout=5)


@pytest.mark.timeout(60)
def test_key_is_installed_and_confirmed_by_a_signed_heartbeat(autopilot):
    before = signing_timestamp()
    got = install_signing(f"tcp:127.0.0.1:{autopilot.port}", NEW, timeout=20)
    assert got.target_system == 7 and got.fingerprint == key_fingerprint(NEW)
    assert autopilot.key == NEW and autopilot.requests[0][0] == NEW
    assert before <= autopilot.requests[0][1] <= signing_timestamp()  # 10 us units since 2015


@pytest.mark.timeout(60)
@pytest.mark.parametrize("autopilot", [{"key": OLD}], indirect=True)
def test_rotation_signs_the_request_with_the_current_key(autopilot):
    install_signing(f"tcp:127.0.0.1:{autopilot.port}", NEW, current_key=OLD, timeout=20)
    assert autopilot.key == NEW and autopilot.requests[0][2]  # the request was signed


@pytest.mark.timeout(60)
@pytest.mark.parametrize("autopilot", [{"key": OLD}], indirect=True)
def test_an_unsigned_request_to_a_keyed_port_is_reported_not_assumed(autopilot):
    with pytest.raises(SigningSetupError, match=f"no heartbeat signed with key {key_fingerprint(NEW)}") as err:
        install_signing(f"tcp:127.0.0.1:{autopilot.port}", NEW, timeout=2.5)
    assert NEW.hex() not in str(err.value) and autopilot.key == OLD


@pytest.mark.timeout(30)
def test_nothing_listening_and_bad_keys_are_clear_errors():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(SigningSetupError, match="cannot open"):
        install_signing(f"tcp:127.0.0.1:{port}", NEW, timeout=1)
    with pytest.raises(SigningSetupError, match="32 bytes"):
        install_signing("tcp:127.0.0.1:1", b"short")
