"""The byte pipe to one vehicle: connection strings, MAVLink 2 signing keys and one pymavlink connection.

Why apart from the client: what a connection *is* (TCP to SITL, UDP from a radio, a serial port, signed or not)
is independent of what is said over it, and it is the part that is opened, lost and re-opened. Everything that
touches the pymavlink connection object goes through :class:`Link`, behind one lock: pymavlink objects are not
thread safe.
"""

from __future__ import annotations

import hashlib
import logging
import select
import socket
import threading
import time
from pathlib import Path
from typing import Any

from .errors import ConnectionFailed, ConnectionStringError, SigningError
from .protocol import mavutil

LOG = logging.getLogger("asv_sampling.mavlink")


def parse_connection(connection: str, baud: int = 57600) -> tuple[str, int]:
    """(device, baud) for mavutil; accepts udpin:/udpout:/udp:/tcp:/tcpin:/udpbcast:, 'dev,baud' and /dev/..."""
    if not isinstance(connection, str) or not connection.strip():
        raise ConnectionStringError(f"connection string must be non-empty, got {connection!r}")
    c = connection.strip()
    for prefix in ("tcp:", "tcpin:", "udp:", "udpin:", "udpout:", "udpbcast:"):
        if c.startswith(prefix):
            hostport = c[len(prefix):]
            host, _, port = hostport.rpartition(":")
            if not host or not port.isdigit() or not 0 < int(port) < 65536:
                raise ConnectionStringError(f"connection {connection!r}: expected {prefix}HOST:PORT")
            return c, baud
    if "," in c:
        dev, _, b = c.rpartition(",")
        if not b.strip().isdigit():
            raise ConnectionStringError(f"connection {connection!r}: serial form is DEVICE,BAUD with an integer baud")
        return dev.strip(), int(b)
    if c.startswith("/dev/") or c.upper().startswith("COM"):
        return c, baud
    raise ConnectionStringError(
        f"connection {connection!r} not understood: use tcp:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT or DEVICE,BAUD"
    )


def load_signing_key(path: str | Path) -> bytes:
    """A 32-byte MAVLink 2 key from a file: 32 raw bytes, 64 hex digits, or a passphrase (SHA-256, as MAVProxy)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise SigningError(f"signing key file {p}: {e.strerror}") from None
    text = raw.strip()
    if len(raw) == 32 and not all(32 <= b < 127 for b in raw):
        return raw
    try:
        s = text.decode("ascii")
    except UnicodeDecodeError:
        raise SigningError(f"signing key file {p}: expected 32 raw bytes, 64 hex digits or a passphrase") from None
    if len(s) == 64 and all(ch in "0123456789abcdefABCDEF" for ch in s):
        return bytes.fromhex(s)
    if not s:
        raise SigningError(f"signing key file {p}: empty")
    return hashlib.sha256(s.encode()).digest()


class Link:
    """One pymavlink connection, open or not; a failed read or write closes it and the owner re-opens it."""

    def __init__(self, connection: str, baud: int, source_system: int, source_component: int,
                 key: bytes | None = None, signing_link_id: int = 1) -> None:
        self.connection = connection
        self._baud = baud
        self._source = (source_system, source_component)
        self._key = key
        self._signing_link_id = signing_link_id
        self._lock = threading.RLock()
        self._conn: Any = None
        self.closed_reason = ""  # why the connection was last closed ('' : by its owner)

    @property
    def is_open(self) -> bool:
        return self._conn is not None

    def open(self) -> None:
        """Open (or re-open) the connection; ConnectionFailed when the port cannot be opened."""
        device, baud = parse_connection(self.connection, self._baud)
        try:
            conn = mavutil.mavlink_connection(
                device, baud=baud, source_system=self._source[0], source_component=self._source[1],
                autoreconnect=False, retries=0,
            )
        except (OSError, ValueError) as e:
            raise ConnectionFailed(f"cannot open {self.connection}: {e}") from None
        conn.mav.robust_parsing = True  # SITL writes plain text onto its MAVLink port while it boots
        if self._key is not None:
            conn.setup_signing(self._key, sign_outgoing=True, allow_unsigned_callback=None,
                               link_id=self._signing_link_id)
        with self._lock:
            self._conn = conn
            self.closed_reason = ""

    def close(self, reason: str = "") -> None:
        with self._lock:
            conn, self._conn = self._conn, None
            if conn is not None:
                self.closed_reason = reason
        if conn is not None:
            try:
                conn.close()
            except OSError:
                pass

    def send(self, fn_name: str, *args: Any) -> bool:
        """Call ``conn.mav.<fn_name>(*args)`` (pymavlink's ``*_send``); False when closed or the write failed."""
        with self._lock:
            conn = self._conn
            if conn is None:
                return False
            try:
                getattr(conn.mav, fn_name)(*args)
                return True
            except OSError as e:
                LOG.debug("send %s failed: %s", fn_name, e)
                return False

    def recv(self) -> Any:
        """The next decoded message, or None (nothing buffered, or the read failed and the link is now closed)."""
        with self._lock:
            conn = self._conn
            if conn is None:
                return None
            try:
                return conn.recv_msg()
            except (OSError, ValueError) as e:
                LOG.warning("%s: read failed (%s)", self.connection, e)
                self.close(f"read failed ({e})")
                return None

    def wait_readable(self, timeout: float) -> None:
        """Sleep until bytes arrive or ``timeout``; notices a TCP peer that hung up and closes the link."""
        with self._lock:
            conn = self._conn
        if conn is None:
            return
        port = getattr(conn, "port", None)
        fd = getattr(conn, "fd", None)
        try:
            if isinstance(port, socket.socket):
                r, _, _ = select.select([port], [], [], timeout)
                if r and isinstance(conn, mavutil.mavtcp):
                    if port.recv(1, socket.MSG_PEEK) == b"":
                        LOG.warning("%s: connection closed by the vehicle", self.connection)
                        self.close("connection closed by the vehicle")
            elif fd is not None:
                select.select([fd], [], [], timeout)
            else:
                time.sleep(timeout)
        except (OSError, ValueError) as e:
            self.close(f"connection failed ({e})")
