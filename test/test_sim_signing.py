"""The boat simulator checks MAVLink 2 signatures as ArduPilot does (mavlink/sim_signing.py; GCS_Signing.cpp and
mavlink_signature_check): SETUP_SIGNING sets the key, then unsigned (but RADIO_STATUS), wrongly signed and
replayed traffic is refused, over real sockets with real pymavlink on both ends."""

from __future__ import annotations

import socket
import time

import pytest

from asv_sampling.mavlink.boat_sim import MODE_GUIDED, MODE_HOLD, MODE_MANUAL, BoatSimConfig, BoatSimServer
from asv_sampling.mavlink.client import ConnectionFailed, MavlinkClient, ModeChangeRefused
from asv_sampling.mavlink.protocol import mavlink
from asv_sampling.mavlink.signing_setup import SigningSetupError, install_signing
from asv_sampling.mavlink.sim_signing import NEW_STREAM_WINDOW, SimSigning, signing_timestamp_now

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))
GUIDED = 15


def cfg(**kw) -> BoatSimConfig:
    base = dict(lat=43.7, lon=7.42, speedup=10.0, init_s=1.0, mode_change_s=2.0, gps_fix_s=4.0, ready_s=6.0,
                fs_gcs_enable=0)
    base.update(kw)
    return BoatSimConfig(**base)


def wait_until(pred, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.02)


def packer(key: bytes | None, link_id: int = 3, sysid: int = 250, stamp: int | None = None) -> mavlink.MAVLink:
    """A ground station's encoder (pymavlink), signing with ``key`` from ``stamp`` (default: now)."""
    enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
    if key is not None:
        enc.signing.secret_key, enc.signing.sign_outgoing, enc.signing.link_id = key, True, link_id
        enc.signing.timestamp = signing_timestamp_now() if stamp is None else stamp
    return enc


def set_mode_bytes(enc: mavlink.MAVLink, mode: int) -> bytes:
    return enc.command_long_encode(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, mode, 0, 0, 0, 0, 0).pack(enc)


def test_the_rules_without_sockets() -> None:
    s = SimSigning()
    assert s.accept(set_mode_bytes(packer(None), GUIDED), 76)  # no key: everything goes
    assert s.setup(KEY, signing_timestamp_now(), armed=True) == "ERROR: Won't setup signing when armed"
    assert not s.enabled
    assert s.setup(KEY, signing_timestamp_now(), armed=False) is None and s.enabled
    good = packer(KEY)
    first = set_mode_bytes(good, GUIDED)
    assert s.accept(first, 76)
    assert not s.accept(first, 76) and s.counts.old_timestamp == 1  # a replay of the same bytes
    assert not s.accept(set_mode_bytes(packer(None), GUIDED), 76) and s.counts.unsigned == 1
    radio = packer(None)
    assert s.accept(radio.radio_status_encode(200, 190, 100, 90, 0, 0, 0).pack(radio), 109)  # radios inject it
    # wrongly signed, with a far-future timestamp: refused *before* its timestamp counts, so the real ground
    # station's stream is not locked out (pymavlink's own receiver would record that timestamp first)
    forged = packer(OTHER, stamp=signing_timestamp_now() + 10**12)
    assert not s.accept(set_mode_bytes(forged, GUIDED), 76) and s.counts.bad_signature == 1
    assert s.accept(set_mode_bytes(good, GUIDED), 76)
    # a new stream more than 60 s behind the vehicle's timestamp is refused; 59 s behind is taken
    old = packer(KEY, link_id=9, stamp=s.timestamp - NEW_STREAM_WINDOW - 100)
    assert not s.accept(set_mode_bytes(old, GUIDED), 76) and s.counts.old_timestamp == 2
    recent = packer(KEY, link_id=10, stamp=s.timestamp - NEW_STREAM_WINDOW + 100_000)
    assert s.accept(set_mode_bytes(recent, GUIDED), 76)
    assert s.setup(bytes(32), 0, armed=False) is None and not s.enabled  # all zero: signing off
    assert s.accept(set_mode_bytes(packer(None), GUIDED), 76)


@pytest.mark.timeout(60)
def test_setup_signing_then_only_the_key_holder_commands_the_boat(tmp_path) -> None:
    """install_signing (fleet_keys install-signing's code) over the link; then a ground station without the key
    can neither change the mode nor send a target, one with it can, and every outgoing message is signed."""
    srv = BoatSimServer(cfg(), tcp_port=0).start()
    try:
        got = install_signing(srv.connection_string, KEY, timeout=20.0)
        assert got.target_system == 1 and srv.signing.enabled
        key_file = tmp_path / "boat0.key"
        key_file.write_bytes(KEY)
        signed = MavlinkClient(srv.connection_string, signing_key_file=str(key_file))
        stranger = MavlinkClient(srv.connection_string)
        try:
            signed.connect(10.0)
            signed.wait_ready(30.0)
            stranger.connect(10.0)  # it hears the boat: signing authenticates, it does not hide
            with pytest.raises(ModeChangeRefused):
                stranger.set_mode("GUIDED", timeout_s=0.5, retries=1)
            assert srv.sim.mode == MODE_MANUAL and srv.signing.counts.unsigned > 0
            signed.set_mode("GUIDED")
            signed.arm()
            sent = len(srv.sim.received)
            stranger.send_message("set_position_target_global_int_send", 0, 1, 1, 6, 0xFFF8, 437000000,
                                  74200000, 0.0, 0, 0, 0, 0, 0, 0, 0, 0)
            n = srv.signing.counts.unsigned
            wait_until(lambda: srv.signing.counts.unsigned > n, 5.0, "the stranger's target refused")
            assert len(srv.sim.received) == sent and srv.sim.mode == MODE_GUIDED
            assert signed.state().bad_signatures == 0
        finally:
            stranger.close(hold=False)
            signed.close(hold=False)
        # SETUP_SIGNING from a keyless station is itself unsigned: refused, the key stays
        with pytest.raises(SigningSetupError, match="no heartbeat signed with key"):
            install_signing(srv.connection_string, OTHER, timeout=2.0)
        assert srv.signing.key == KEY
    finally:
        srv.stop()


@pytest.mark.timeout(30)
def test_a_captured_signed_command_replayed_is_refused() -> None:
    srv = BoatSimServer(cfg(signing_key=KEY), tcp_port=0).start()
    try:
        with socket.create_connection(("127.0.0.1", srv.port), timeout=5.0) as sock:
            enc = packer(KEY)
            cmd = set_mode_bytes(enc, MODE_HOLD)
            wait_until(lambda: srv.sim.boot_t > srv.cfg.mode_change_s, 10.0, "mode changes allowed")
            sock.sendall(cmd)
            wait_until(lambda: srv.sim.mode == MODE_HOLD, 10.0, "HOLD by the signed command")
            sock.sendall(set_mode_bytes(enc, MODE_MANUAL))
            wait_until(lambda: srv.sim.mode == MODE_MANUAL, 10.0, "MANUAL by the next signed command")
            sock.sendall(cmd)  # the recorded HOLD command again
            wait_until(lambda: srv.signing.counts.old_timestamp == 1, 5.0, "the replay refused")
            assert srv.sim.mode == MODE_MANUAL
    finally:
        srv.stop()


@pytest.mark.timeout(30)
@pytest.mark.parametrize("vehicle_key", [None, OTHER], ids=["vehicle-without-key", "vehicle-with-another-key"])
def test_a_refused_link_says_which_signature_fault_it_is(tmp_path, vehicle_key) -> None:
    """A client holding a key hears nothing from a vehicle that does not sign, or signs with another key; the
    two faults have two different fixes, so they are counted apart and the connection error names the right one."""
    srv = BoatSimServer(cfg(signing_key=vehicle_key), tcp_port=0).start()
    key_file = tmp_path / "boat0.key"
    key_file.write_bytes(KEY)
    client = MavlinkClient(srv.connection_string, signing_key_file=str(key_file))
    try:
        with pytest.raises(ConnectionFailed) as err:
            client.connect(3.0)
        st = client.state()
        assert not st.link_up and st.signature_refused == st.bad_signatures + st.unsigned_refused > 0
        if vehicle_key is None:
            assert st.unsigned_refused > 0 and st.bad_signatures == 0
            assert "refused for no signature: the vehicle does not sign" in str(err.value)
        else:
            assert st.bad_signatures > 0 and st.unsigned_refused == 0
            assert "refused for another key's signature: wrong signing key" in str(err.value)
    finally:
        client.close(hold=False)
        srv.stop()
