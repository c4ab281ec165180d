"""Fuzzing the MAVLink messages the ground-station client reads (issue 18: the air is open to any radio).

Every message the client interprets (``mavlink.vehicle.Vehicle``'s handler table, plus MISSION_ITEM_REACHED that
the targets follow) is built by pymavlink with fuzzed field values over each field's whole wire range (NaN and
infinities for floats, any bytes for text), packed, mutated, parsed back by pymavlink's own parser, and handed to
the client's message handling. Nothing may raise, and what the client believes must stay physical: a position it
calls valid is on the Earth and finite, radii are positive and finite, home is on the Earth. One test runs a whole
fuzzed stream through a real TCP socket into a running :class:`MavlinkClient` and checks it still takes a good
vehicle afterwards.
"""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_fuzz_strategies import fuzz_settings, mutated_bytes

from asv_sampling.mavlink.client import ClientConfig, MavlinkClient
from asv_sampling.mavlink.protocol import mavlink
from asv_sampling.mavlink.vehicle import Vehicle

pytestmark = pytest.mark.timeout(300)

HANDLED = ["HEARTBEAT", "STATUSTEXT", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "EKF_STATUS_REPORT", "HOME_POSITION",
           "GPS_GLOBAL_ORIGIN", "COMMAND_ACK", "POSITION_TARGET_GLOBAL_INT", "NAV_CONTROLLER_OUTPUT", "PARAM_VALUE",
           "MISSION_ITEM_REACHED", "MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_CURRENT"]
_INT_RANGES = {"int8_t": (-2**7, 2**7 - 1), "uint8_t": (0, 2**8 - 1), "int16_t": (-2**15, 2**15 - 1),
               "uint16_t": (0, 2**16 - 1), "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
               "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1)}
_EDGE_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e38, -1e38, 3.0])


def _class_of(name: str) -> type:
    return getattr(mavlink, f"MAVLink_{name.lower()}_message")


def _field(ftype: str, length: int) -> st.SearchStrategy:
    if ftype == "char":
        return st.binary(max_size=length)
    if ftype in ("float", "double"):
        one = st.one_of(_EDGE_FLOATS, st.floats(width=32 if ftype == "float" else 64))
    else:
        lo, hi = _INT_RANGES[ftype]
        one = st.one_of(st.sampled_from([lo, hi, 0, 1]), st.integers(lo, hi))
    return st.lists(one, min_size=length, max_size=length) if length else one


@st.composite
def handled_messages(draw, src: st.SearchStrategy | None = None) -> bytes:
    """One packed message of a type the client reads, every field fuzzed over its wire range (from system 1,
    sometimes 2, unless ``src`` says)."""
    src = st.sampled_from([1, 1, 1, 2]) if src is None else src
    cls = _class_of(draw(st.sampled_from(HANDLED)))
    # fieldtypes follow the XML's field order, array_lengths the wire order: join them by name.
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    msg = cls(**{name: draw(_field(types[name], lengths[name])) for name in cls.fieldnames})
    enc = mavlink.MAVLink(None, srcSystem=draw(src), srcComponent=draw(st.sampled_from([1, 1, 190])))
    return msg.pack(enc)


def _parse(data: bytes) -> list:
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True  # as mavutil's connections parse: bad bytes become BAD_DATA, not exceptions
    out = []
    for i in range(0, len(data), 17):  # in pieces, as a radio delivers them
        out.extend(parser.parse_buffer(data[i:i + 17]) or [])
    return out


def _assert_physical(v: Vehicle) -> None:
    s = v.state
    if s.position_valid:
        assert s.lat is not None and s.lon is not None
        assert -90.0 <= s.lat <= 90.0 and -180.0 <= s.lon <= 180.0, (s.lat, s.lon)
        assert math.isfinite(s.alt)
        assert s.heading_deg is None or 0.0 <= s.heading_deg < 360.0, s.heading_deg
    if s.home is not None:
        assert -90.0 <= s.home[0] <= 90.0 and -180.0 <= s.home[1] <= 180.0, s.home
    for r in (s.wp_radius, s.loit_radius):
        assert r is None or (math.isfinite(r) and r > 0.0), r
    if s.target_echo is not None:
        assert -90.0 <= s.target_echo[0] <= 90.0 and -180.0 <= s.target_echo[1] <= 180.0, s.target_echo


def _fresh_vehicle() -> Vehicle:
    return Vehicle(ClientConfig("tcp:127.0.0.1:9").validate(), lambda up: None)


def _good_vehicle_messages() -> list[bytes]:
    """What a healthy Rover sends first: two heartbeats (booted, HOLD), a 3D fix, EKF, home, a position."""
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 1,
                                           4, mavlink.MAV_STATE_STANDBY, 3)
    return [hb.pack(enc), hb.pack(enc),
            mavlink.MAVLink_gps_raw_int_message(0, 3, 0, 0, 0, 0, 0, 0, 0, 10).pack(enc),
            mavlink.MAVLink_ekf_status_report_message(0x1FF & ~(128 | 1024), 0, 0, 0, 0, 0).pack(enc),
            mavlink.MAVLink_home_position_message(int(45.0e7), int(-63.0e7), 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)
            .pack(enc),
            mavlink.MAVLink_global_position_int_message(1000, int(45.0001e7), int(-63.0001e7), 0, 0, 0, 0, 0,
                                                        9000).pack(enc)]


@fuzz_settings(150)
@given(stream=st.lists(handled_messages(), min_size=1, max_size=12), good_first=st.booleans())
def test_vehicle_takes_any_well_formed_message(stream, good_first):
    v = _fresh_vehicle()
    msgs = _parse(b"".join((_good_vehicle_messages() if good_first else []) + stream))
    now = 100.0
    for m in msgs:
        now += 0.1
        v.handle(m, now)
        _assert_physical(v)
    v.check_link(now + 10.0)


@fuzz_settings(150)
@given(data=st.data())
def test_vehicle_takes_mutated_bytes(data):
    seed = b"".join(_good_vehicle_messages()) + data.draw(handled_messages())
    v = _fresh_vehicle()
    for i, m in enumerate(_parse(data.draw(mutated_bytes(seed)))):
        v.handle(m, 100.0 + i)
        _assert_physical(v)


@fuzz_settings(4)
@given(blob=st.lists(handled_messages(st.just(1)), min_size=30, max_size=80))
def test_a_fuzzed_stream_over_tcp_leaves_the_client_working(blob):
    """A real MavlinkClient on a real socket: fuzzed messages and garbage, then a healthy vehicle: the client's
    I/O thread survives, it is ready, and the position it reports is the healthy one."""
    srv = socket.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]
    done = threading.Event()

    def vehicle() -> None:
        conn, _ = srv.accept()
        with conn:
            conn.sendall(b"".join(blob) + bytes(range(256)) * 4)
            deadline = time.monotonic() + 60
            while not done.is_set() and time.monotonic() < deadline:
                conn.sendall(b"".join(_good_vehicle_messages()))
                time.sleep(0.2)

    t = threading.Thread(target=vehicle, daemon=True)
    t.start()
    client = MavlinkClient(ClientConfig(f"tcp:127.0.0.1:{port}", target_system=1))
    try:
        client.connect(60.0)
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            s = client.state()
            if s.ready and s.position_valid and abs(s.lat - 45.0001) < 1e-6:
                break
            time.sleep(0.05)
        assert s.ready and s.position_valid, s.missing()
        assert abs(s.lat - 45.0001) < 1e-6 and abs(s.lon + 63.0001) < 1e-6 and s.heading_deg == 90.0, s
        assert s.junk_bytes > 0  # the garbage was seen and counted, not believed
    finally:
        done.set()
        client.close()
        srv.close()
        t.join(5)
