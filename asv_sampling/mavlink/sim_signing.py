"""The boat simulator's MAVLink 2 signing, as ArduPilot does it (GCS_Signing.cpp, mavlink_signature_check).

Why its own check rather than pymavlink's parser: the bridge's refusal to arm over an unsigned link and its
counters are only tested if the vehicle end refuses what ArduPilot refuses, and pymavlink's receiver differs
from ArduPilot's where it matters to an attacker (it records a stream's timestamp *before* it checks the
signature, so one forged message with a far-future timestamp locks the real ground station out). ArduPilot's
rules, one vehicle-wide state shared by every link:

- **SETUP_SIGNING** (over any link that accepts it) stores the key and its initial timestamp and switches
  signing on at once on every link; refused with "ERROR: Won't setup signing when armed"; an all-zero key with
  timestamp 0 switches signing off. Loading a key sets the signing timestamp to the stored one + 60 s.
- Once a key is set, an incoming message is accepted only if signed with it (the signature is checked first),
  and then only if its 48-bit timestamp is above the last one of its stream (link id, system, component) or, for
  a new stream, not more than 60 s behind the vehicle's signing timestamp; the vehicle's timestamp follows the
  largest accepted one, and the GPS time once there is a fix. Unsigned or wrongly signed: refused, except
  RADIO_STATUS and RADIO (radios inject them). ArduPilot also accepts everything on its channel 0 (USB on a
  flight controller, SERIAL0 = TCP 5760 on SITL); the simulator's ports are all like radio ports (channel >= 1),
  the ones a bridge uses on a real boat.
- Every outgoing message is signed (the link id is the channel) once a key is set.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field

EPOCH_2015 = 1420070400  # MAVLink signing timestamps count 10 us units from 2015-01-01
NEW_STREAM_WINDOW = 6000 * 1000  # 60 s in 10 us units: mavlink_signature_check's limit for a new stream
LOAD_AHEAD = 60 * 100 * 1000  # load_signing_key: stored timestamp + 1 minute
ACCEPT_UNSIGNED = frozenset({109, 166})  # RADIO_STATUS, RADIO (GCS_Signing.cpp accept_list)
SETUP_SIGNING_ID = 256
SIGNATURE_LEN = 13


def signing_timestamp_now(now: float | None = None) -> int:
    """The MAVLink signing timestamp of a wall time (10 us units since 2015-01-01)."""
    return int(max((time.time() if now is None else now) - EPOCH_2015, 0.0) * 100_000)


@dataclass
class SigningCounts:
    """What the vehicle refused, for tests and the operator: ArduPilot keeps only the last status per link."""

    unsigned: int = 0  # unsigned messages refused (not RADIO_STATUS/RADIO)
    bad_signature: int = 0  # signed with another key (or corrupted)
    old_timestamp: int = 0  # a correct signature but a replayed or too old timestamp
    accepted_unsigned: int = 0  # RADIO_STATUS/RADIO


@dataclass
class SimSigning:
    """The vehicle's signing key and stream timestamps (shared by its links) and the accept rule."""

    key: bytes | None = None
    timestamp: int = 0  # the vehicle's signing timestamp (10 us units): what it signs with, the new-stream bound
    streams: dict[tuple[int, int, int], int] = field(default_factory=dict)
    counts: SigningCounts = field(default_factory=SigningCounts)

    @classmethod
    def with_key(cls, key: bytes | None) -> SimSigning:
        """A vehicle that booted with ``key`` in storage (its stored timestamp: now)."""
        s = cls()
        if key is not None:
            s._load(key, signing_timestamp_now())
        return s

    @property
    def enabled(self) -> bool:
        return self.key is not None

    def _load(self, key: bytes, stored: int) -> None:
        if stored == 0 and not any(key):
            self.key = None  # all zero: signing off
            return
        self.key = bytes(key)
        self.timestamp = stored + LOAD_AHEAD

    def setup(self, secret_key: bytes, initial_timestamp: int, armed: bool) -> str | None:
        """SETUP_SIGNING: the error text ArduPilot sends, or None when the key took effect."""
        if armed:
            return "ERROR: Won't setup signing when armed"
        self._load(secret_key, initial_timestamp)
        return None

    def gps_time(self, now: float | None = None) -> None:
        """update_signing_timestamp: the GPS time raises the vehicle's signing timestamp."""
        self.timestamp = max(self.timestamp, signing_timestamp_now(now))

    def accept(self, msgbuf: bytes | bytearray, msg_id: int) -> bool:
        """ArduPilot's decision for one parsed message (its full wire bytes) on a radio port."""
        if self.key is None:
            return True
        signed = len(msgbuf) > SIGNATURE_LEN and msgbuf[0] == 0xFD and bool(msgbuf[2] & 0x01)
        if signed and self._check(bytes(msgbuf)):
            return True
        if msg_id in ACCEPT_UNSIGNED:
            self.counts.accepted_unsigned += 1
            return True
        if not signed:
            self.counts.unsigned += 1
        return False

    def _check(self, buf: bytes) -> bool:
        sig = buf[-SIGNATURE_LEN:]
        if hashlib.sha256(self.key + buf[:-6]).digest()[:6] != sig[7:]:
            self.counts.bad_signature += 1
            return False
        link_id, stamp = sig[0], int.from_bytes(sig[1:7], "little")
        stream = (link_id, buf[5], buf[6])  # link id, system, component
        last = self.streams.get(stream)
        if (last is not None and stamp <= last) or (last is None and stamp + NEW_STREAM_WINDOW < self.timestamp):
            self.counts.old_timestamp += 1
            return False
        self.streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        return True
