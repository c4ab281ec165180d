"""Putting a boat's MAVLink 2 signing key on its autopilot (SETUP_SIGNING), and proving it took.

Why a separate step over a trusted link: SETUP_SIGNING carries the secret key in clear, so it must travel over
the USB or serial cable at the dock, never the radio. ArduPilot stores the key, signs everything it sends from
then on and refuses unsigned commands on its other ports (its USB port, channel 0, keeps accepting unsigned
messages by design: that is the trusted link). SETUP_SIGNING has no acknowledgement, so the proof is the
autopilot's next HEARTBEAT signed with the new key, checked by pymavlink's signature verification.

A key already on the autopilot (a rotation) is used to sign the request itself (``current_key``), so a rotation
works even on a port that already refuses unsigned messages. The key never appears in a message or log line:
errors name the connection and the key's fingerprint only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from asv_sampling.core.auth import key_fingerprint

from .errors import MavlinkError
from .link import parse_connection
from .protocol import mavlink, mavutil

SIGNING_EPOCH = 1_420_070_400  # 2015-01-01, the MAVLink 2 signing timestamp's epoch (10 us units)
GCS_SYSTEM, GCS_COMPONENT = 255, 190  # as the MAVLink client introduces itself
SETUP_LINK_ID = 0  # signing link id of this one-off link


class SigningSetupError(MavlinkError):
    """The key could not be installed or the autopilot did not confirm it; the message says which step."""


@dataclass(frozen=True)
class SigningSetup:
    """What happened: which vehicle took which key (by fingerprint), and the timestamp it was given."""

    target_system: int
    fingerprint: str
    initial_timestamp: int
    confirmed_after_s: float


def signing_timestamp(now: float | None = None) -> int:
    """MAVLink 2 signing time: 10 microsecond units since 2015-01-01 (never before it)."""
    t = time.time() if now is None else float(now)
    return int(max(t - SIGNING_EPOCH, 0.0) * 100_000)


def _check_key(key: object, what: str) -> bytes:
    if not isinstance(key, bytes | bytearray) or len(key) != 32:
        raise SigningSetupError(f"{what} must be 32 bytes")
    return bytes(key)


def install_signing(
    connection: str,
    key: bytes,
    *,
    current_key: bytes | None = None,
    target_system: int | None = None,
    target_component: int = 0,
    baud: int = 57600,
    timeout: float = 10.0,
) -> SigningSetup:
    """Send SETUP_SIGNING with ``key`` over ``connection`` and wait for a HEARTBEAT signed with it.

    ``target_system`` defaults to the system id of the first autopilot heartbeat heard. Raises
    SigningSetupError when no autopilot is heard, or none of its heartbeats is signed with the new key within
    ``timeout`` seconds (not MAVLink 2, a firmware without signing, or the request refused).
    """
    new = _check_key(key, "signing key")
    old = None if current_key is None else _check_key(current_key, "current signing key")
    device, baud = parse_connection(connection, baud)
    try:
        conn = mavutil.mavlink_connection(device, baud=baud, source_system=GCS_SYSTEM,
                                          source_component=GCS_COMPONENT, autoreconnect=False, retries=0)
    except (OSError, ValueError) as exc:
        raise SigningSetupError(f"cannot open {connection}: {exc}") from None
    try:
        conn.mav.robust_parsing = True
        accept_all = lambda _mav, _msgid: True  # noqa: E731 - hear unsigned traffic; signed status is checked
        if old is not None:
            conn.setup_signing(old, sign_outgoing=True, allow_unsigned_callback=accept_all, link_id=SETUP_LINK_ID)
        deadline = time.monotonic() + float(timeout)
        system = target_system
        while system is None:
            hb = _next_heartbeat(conn, deadline)
            if hb is None:
                raise SigningSetupError(f"{connection}: no autopilot heartbeat within {timeout:g} s")
            system = hb.get_srcSystem()
        stamp = signing_timestamp()
        start = time.monotonic()
        conn.mav.setup_signing_send(system, target_component, list(new), stamp)
        conn.setup_signing(new, sign_outgoing=True, allow_unsigned_callback=accept_all, link_id=SETUP_LINK_ID,
                           initial_timestamp=stamp)
        next_request = start + 1.0
        while True:
            hb = _next_heartbeat(conn, min(deadline, next_request), system)
            if hb is not None and hb.get_signed():
                return SigningSetup(system, key_fingerprint(new), stamp, time.monotonic() - start)
            now = time.monotonic()
            if now >= deadline:
                raise SigningSetupError(
                    f"{connection}: system {system} sent no heartbeat signed with key {key_fingerprint(new)} within "
                    f"{timeout:g} s after SETUP_SIGNING (is the link MAVLink 2, the port a trusted USB/serial one, "
                    "the firmware built with signing?)")
            if now >= next_request:  # a request lost on a serial line at boot: say it again, signed this time
                conn.mav.setup_signing_send(system, target_component, list(new), signing_timestamp())
                next_request = now + 1.0
    finally:
        conn.close()


def _next_heartbeat(conn, deadline: float, system: int | None = None):
    """The next autopilot HEARTBEAT (from ``system`` when given) before ``deadline``, or None."""
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=min(left, 0.2))
        if msg is None:
            continue
        if msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            continue  # another ground station on the same link
        if system is None or msg.get_srcSystem() == system:
            return msg
