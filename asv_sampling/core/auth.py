"""Authenticated inter-boat messages: an HMAC-SHA-256 envelope with a per-sender counter, under a fleet key.

Why: the visits topic crosses open air. A well-formed forged message (any sender index below ``n_boats``) zeroes
the best cells of every belief and empties the survey; an old broadcast replayed later is believed again. The
envelope makes a message count only if it was made by a holder of the fleet key (the tag), by a boat of this
fleet (the sender), and is newer than anything already accepted from that sender (the counter).

Wire format (any encoded payload inside, typically a ``core.comms`` visits message of any version)::

    byte 0      envelope version = 0xA1 (never a visits version: those count up from 1)
    byte 1      key id (0..255): which fleet key made the tag, so keys can be rotated while boats are out
    varint      sender (boat index)
    varint      counter: strictly increasing per sender (see :class:`SenderCounter`)
    ...         payload
    8 bytes     tag = HMAC-SHA-256(key, CONTEXT + bytes 0.. end of payload)[:8]

Tag size, 8 bytes (64 bits): a forger's best attack is guessing, one try per message the receivers hear. At the
whole 20 kbit/s of a telemetry radio and 30-byte messages, that is ~80 tries/s, so a forgery is expected after
2^63 / 80 s, about 3.6e9 years (and every failed try is counted on the receivers). 12 bytes would buy nothing
real here and cost 4 more bytes on every broadcast; 4 bytes would fall in ~1 year of jamming-level traffic.
MAVLink 2 signing makes the same trade with 6 bytes.

Counters across a reboot: a receiver refuses a counter not above the last one it accepted from that sender, so
a rebooted boat must never count from 0 again. :class:`SenderCounter` takes the larger of (the last counter it
persisted + 1) and (milliseconds since 2020-01-01 on the boat's clock), and persists each value (write, fsync,
rename) *before* it is used. The persisted floor survives a clock that jumps back (a companion computer without
a real-time clock boots with an old time); the clock part survives a lost counter file (a new SD card). Only
both at once (file lost *and* clock behind the last message) leave a boat refused until its clock passes the
old counter, or the fleet moves to a new key id (counters are tracked per key id).

The receiver (:class:`Receiver`) never raises on junk: every message gets a :class:`Verdict`, and each reason
for refusal is counted (``counts``) for /diagnostics. Tags are compared in constant time (hmac.compare_digest).
The receiver only moves a sender's counter forward after the tag checked out, so a forger cannot lock a boat
out by sending a huge counter. What it does not do: hide the content (anyone can still read visits), stop a
jammer, or tell boats apart among key holders (the fleet key is shared: a captured boat can speak for any boat
until the key is rotated; see docs/SECURITY.md).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from .journal import fsync_dir

ENVELOPE_VERSION = 0xA1
TAG_SIZE = 8
KEY_SIZE = 32
CONTEXT = b"asv_sampling/visits/v1\x00"  # domain separation: a visits tag is never valid for anything else
COUNTER_EPOCH_MS = 1_577_836_800_000  # 2020-01-01T00:00:00Z in Unix milliseconds
_MAX_VARINT_BYTES = 10
REASONS = ("accepted", "malformed", "unknown_key", "unknown_sender", "bad_tag", "replay")


class AuthError(ValueError):
    """A key, key id, sender or counter given to the sealing side is unusable; the message names it."""


def key_fingerprint(key: bytes) -> str:
    """A short public name for a key (16 hex digits of a domain-separated SHA-256): safe to print and log."""
    return hashlib.sha256(b"asv_sampling key fingerprint\x00" + bytes(key)).hexdigest()[:16]


def _put_varint(out: bytearray, value: int) -> None:
    while value >= 0x80:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)


def _get_varint(data: bytes, pos: int, end: int) -> tuple[int, int] | None:
    """(value, next position), or None when truncated or longer than 64 bits."""
    value = shift = 0
    for i in range(pos, min(end, pos + _MAX_VARINT_BYTES)):
        b = data[i]
        value |= (b & 0x7F) << shift
        if not b & 0x80:
            return value, i + 1
        shift += 7
    return None


def _parse_head(data: object, version: int, trailer: int) -> tuple[bytes, int, int, int, int, int] | None:
    """(bytes, end of the signed part, key id, first varint, second varint, position after them) of a message
    laid out as version, key id, two varints, body, ``trailer`` bytes of tag; None for anything else."""
    try:
        raw = bytes(data)  # type: ignore[call-overload]
    except (TypeError, ValueError, OverflowError):
        return None
    end = len(raw) - trailer
    if end < 4 or raw[0] != version:
        return None
    first = _get_varint(raw, 2, end)
    second = _get_varint(raw, first[1], end) if first is not None else None
    if second is None:
        return None
    return raw, end, raw[1], first[0], second[0], second[1]  # type: ignore[index]


def _check_key(key: object, what: str) -> bytes:
    if not isinstance(key, bytes | bytearray) or len(key) != KEY_SIZE:
        raise AuthError(f"{what} must be {KEY_SIZE} bytes, got {type(key).__name__} of length "
                        f"{len(key) if isinstance(key, bytes | bytearray) else '?'}")
    return bytes(key)


def _check_byte(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 255:
        raise AuthError(f"{name} must be an integer in 0..255, got {value!r}")
    return value


def _check_uint(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**63:
        raise AuthError(f"{name} must be an integer in [0, 2^63), got {value!r}")
    return value


def _tag(key: bytes, signed: bytes | memoryview, tag_size: int) -> bytes:
    return hmac.new(key, CONTEXT + bytes(signed), hashlib.sha256).digest()[:tag_size]


def seal(payload: bytes, *, key: bytes, key_id: int, sender: int, counter: int, tag_size: int = TAG_SIZE) -> bytes:
    """The envelope around ``payload`` (format in the module docstring): what a boat broadcasts."""
    k = _check_key(key, "fleet key")
    out = bytearray((ENVELOPE_VERSION, _check_byte(key_id, "key_id")))
    _put_varint(out, _check_uint(sender, "sender"))
    _put_varint(out, _check_uint(counter, "counter"))
    out += bytes(payload)
    out += _tag(k, out, tag_size)
    return bytes(out)


def overhead(sender: int, counter: int, tag_size: int = TAG_SIZE) -> int:
    """Bytes the envelope adds to a payload for this sender and counter (version, key id, varints, tag)."""
    out = bytearray()
    _put_varint(out, _check_uint(sender, "sender"))
    _put_varint(out, _check_uint(counter, "counter"))
    return 2 + len(out) + tag_size


@dataclass(frozen=True)
class Verdict:
    """What the receiver made of one message: ``ok`` with the payload, or the reason it was refused."""

    ok: bool
    reason: str  # one of REASONS
    sender: int | None = None
    counter: int | None = None
    key_id: int | None = None
    payload: bytes = b""


@dataclass
class Receiver:
    """Checks envelopes from the boats of one fleet; remembers the last counter accepted from each sender.

    ``keys``: key id -> 32-byte fleet key (the current one and, during a rotation, the previous one).
    ``senders``: the boat indices of the fleet. ``last_accepted``: (key id, sender) -> counter, e.g. restored from a
    journal so that a rebooted receiver does not accept a replay of what it already heard.
    """

    keys: Mapping[int, bytes]
    senders: Iterable[int]
    tag_size: int = TAG_SIZE
    last_accepted: dict[tuple[int, int], int] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))

    def __post_init__(self) -> None:
        self.keys = {_check_byte(k, "key id"): _check_key(v, f"fleet key {k}") for k, v in dict(self.keys).items()}
        self.senders = frozenset(_check_uint(s, "sender") for s in self.senders)
        if not 4 <= int(self.tag_size) <= 32:
            raise AuthError(f"tag_size must be 4..32 bytes, got {self.tag_size!r}")

    def _refuse(self, reason: str, **known: int | None) -> Verdict:
        self.counts[reason] += 1
        return Verdict(False, reason, **known)

    def accept(self, data: object) -> Verdict:
        """Verdict on one received message; never raises, whatever ``data`` is."""
        head = _parse_head(data, ENVELOPE_VERSION, self.tag_size)
        if head is None:
            return self._refuse("malformed")
        raw, end, key_id, sender, counter, pos = head
        known = {"sender": sender, "counter": counter, "key_id": key_id}
        key = self.keys.get(key_id)
        if key is None:
            return self._refuse("unknown_key", **known)
        if sender not in self.senders:
            return self._refuse("unknown_sender", **known)
        if not hmac.compare_digest(_tag(key, memoryview(raw)[:end], self.tag_size), raw[end:]):
            return self._refuse("bad_tag", **known)
        last = self.last_accepted.get((key_id, sender))
        if last is not None and counter <= last:
            return self._refuse("replay", **known)
        self.last_accepted[(key_id, sender)] = counter
        self.counts["accepted"] += 1
        return Verdict(True, "accepted", sender, counter, key_id, raw[pos:end])


def clock_counter(now: float | None = None) -> int:
    """Milliseconds since 2020-01-01 on the boat's clock (0 before it): the time part of a sender counter."""
    t = time.time() if now is None else float(now)
    return max(0, int(t * 1000.0) - COUNTER_EPOCH_MS)


class SenderCounter:
    """A boat's message counter: strictly increasing across restarts and clock jumps (module docstring).

    ``path``: the file that keeps the last counter used (in the boat's journal folder); None keeps it in memory
    (tests, the simulator). ``clock``: seconds since the Unix epoch (injected in tests).
    """

    def __init__(self, path: str | os.PathLike | None, clock: Callable[[], float] = time.time) -> None:
        self.path = Path(path) if path is not None else None
        self._clock = clock
        self.last = self._load()

    def _load(self) -> int:
        if self.path is None or not self.path.exists():
            return -1
        try:
            text = self.path.read_text(encoding="ascii").strip()
            value = int(text)
        except (OSError, ValueError) as exc:
            raise AuthError(f"{self.path}: unreadable sender counter file ({exc}); delete it to fall back on "
                            "the clock") from None
        if not 0 <= value < 2**63:
            raise AuthError(f"{self.path}: sender counter {value} out of range")
        return value

    def next(self) -> int:
        """The counter of the next message, persisted (fsync) before it is returned."""
        value = max(self.last + 1, clock_counter(self._clock()))
        if self.path is not None:
            tmp = self.path.with_name(self.path.name + ".tmp")
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(tmp, "w", encoding="ascii") as fh:
                fh.write(f"{value}\n")
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
            fsync_dir(self.path.parent)  # the rename itself survives a power cut
        self.last = value
        return value


@dataclass
class Sealer:
    """One boat's sending side: the current fleet key and id, its index and its counter."""

    key: bytes
    key_id: int
    sender: int
    counter: SenderCounter
    tag_size: int = TAG_SIZE

    def __post_init__(self) -> None:
        self.key = _check_key(self.key, "fleet key")
        _check_byte(self.key_id, "key_id")
        _check_uint(self.sender, "sender")

    def seal(self, payload: bytes) -> bytes:
        return seal(payload, key=self.key, key_id=self.key_id, sender=self.sender, counter=self.counter.next(),
                    tag_size=self.tag_size)


# ---------------------------------------------------------------------------------------------------------
# signed shore commands (/fleet/abort, lifecycle transitions): Ed25519, because boats must verify what they
# cannot make. The fleet HMAC key is on every boat, so a captured boat could forge anything tagged with it; a
# command signed with the shore's private key can only come from the shore laptop, whichever boat was taken.
# ---------------------------------------------------------------------------------------------------------

COMMAND_VERSION = 0xA2
COMMAND_CONTEXT = b"asv_sampling/command/v1\x00"
SIGNATURE_SIZE = 64  # Ed25519
_MAX_NAME = 200


def command_keypair() -> tuple[bytes, bytes]:
    """(private, public) raw 32-byte Ed25519 keys for a shore station (``fleet_keys`` stores them)."""
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    private = Ed25519PrivateKey.generate()
    raw = serialization.Encoding.Raw
    return (private.private_bytes(raw, serialization.PrivateFormat.Raw, serialization.NoEncryption()),
            private.public_key().public_bytes(raw, serialization.PublicFormat.Raw))


def sign_command(name: str, request: bytes, *, private_key: bytes, key_id: int, counter: int) -> bytes:
    """A signed command: ``name`` (the service it stands for, e.g. ``/fleet/abort``) and its serialized request.

    Layout: version 0xA2, key id, varint counter, varint name length, UTF-8 name, request bytes, then the
    64-byte Ed25519 signature of COMMAND_CONTEXT + everything before it.
    """
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    key = _check_key(private_key, "shore private key")
    encoded = name.encode() if isinstance(name, str) else b""
    if not encoded or len(encoded) > _MAX_NAME:
        raise AuthError(f"command name must be 1..{_MAX_NAME} bytes of text, got {name!r}")
    out = bytearray((COMMAND_VERSION, _check_byte(key_id, "key_id")))
    _put_varint(out, _check_uint(counter, "counter"))
    _put_varint(out, len(encoded))
    out += encoded + bytes(request)
    out += Ed25519PrivateKey.from_private_bytes(key).sign(COMMAND_CONTEXT + bytes(out))
    return bytes(out)


@dataclass(frozen=True)
class CommandVerdict:
    ok: bool
    reason: str  # accepted | malformed | unknown_key | bad_signature | replay | not_allowed
    name: str = ""
    key_id: int | None = None
    counter: int | None = None
    request: bytes = b""


COMMAND_REASONS = ("accepted", "malformed", "unknown_key", "bad_signature", "replay", "not_allowed")


@dataclass
class CommandVerifier:
    """What a boat (or the recorder) runs before obeying a shore command; never raises on junk.

    ``public_keys``: key id -> 32-byte Ed25519 public key of a shore station. ``allowed``: the command names this
    node obeys. ``last_accepted``: key id -> counter (persist it with the node's state to refuse replays across
    restarts too).
    """

    public_keys: Mapping[int, bytes]
    allowed: Iterable[str]
    last_accepted: dict[int, int] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(COMMAND_REASONS, 0))

    def __post_init__(self) -> None:
        from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey

        self._keys = {_check_byte(k, "key id"): Ed25519PublicKey.from_public_bytes(_check_key(v, f"shore key {k}"))
                      for k, v in dict(self.public_keys).items()}
        self.allowed = frozenset(self.allowed)

    def _refuse(self, reason: str, **known: object) -> CommandVerdict:
        self.counts[reason] += 1
        return CommandVerdict(False, reason, **known)  # type: ignore[arg-type]

    def verify(self, data: object) -> CommandVerdict:
        from cryptography.exceptions import InvalidSignature

        head = _parse_head(data, COMMAND_VERSION, SIGNATURE_SIZE)
        if head is None or head[4] > _MAX_NAME or head[5] + head[4] > head[1]:
            return self._refuse("malformed")
        raw, end, key_id, counter, length, pos = head
        try:
            name = raw[pos:pos + length].decode()
        except UnicodeDecodeError:
            return self._refuse("malformed")
        known = {"name": name, "key_id": key_id, "counter": counter}
        key = self._keys.get(key_id)
        if key is None:
            return self._refuse("unknown_key", **known)
        try:
            key.verify(raw[end:], COMMAND_CONTEXT + raw[:end])
        except InvalidSignature:
            return self._refuse("bad_signature", **known)
        if name not in self.allowed:
            return self._refuse("not_allowed", **known)
        last = self.last_accepted.get(key_id)
        if last is not None and counter <= last:
            return self._refuse("replay", **known)
        self.last_accepted[key_id] = counter
        self.counts["accepted"] += 1
        return CommandVerdict(True, "accepted", name, key_id, counter, raw[pos + length:end])


# ---------------------------------------------------------------------------------------------------------
# the fleet's key store (written by the fleet_keys CLI, read by the nodes that sign and check)
# ---------------------------------------------------------------------------------------------------------

STORE_DIR_MODE = 0o700
KEY_FILE_MODE = 0o600


class KeyStoreError(AuthError):
    """The key store is missing, incomplete, too open, or would be overwritten; names the path, never a key."""


def _write_secret(path: Path, data: bytes, *, overwrite: bool) -> None:
    """Create ``path`` with mode 0600 from the start (no window where it is readable), then fsync it."""
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    try:
        fd = os.open(path, flags, KEY_FILE_MODE)
    except FileExistsError:
        raise KeyStoreError(f"{path}: already exists (use --force, or the rotate verb)") from None
    try:
        os.fchmod(fd, KEY_FILE_MODE)  # O_TRUNC keeps an old file's mode
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)


def _private_dir(path: Path) -> None:
    path.mkdir(mode=STORE_DIR_MODE, parents=True, exist_ok=True)
    os.chmod(path, STORE_DIR_MODE)  # mkdir's mode is filtered by the umask


def _read_hex_key(path: Path) -> bytes:
    try:
        text = path.read_text(encoding="ascii").strip()
        key = bytes.fromhex(text)
    except (OSError, ValueError, UnicodeDecodeError):
        raise KeyStoreError(f"{path}: not a key file of 64 hex digits") from None
    if len(key) != KEY_SIZE:
        raise KeyStoreError(f"{path}: not a key file of 64 hex digits")
    return key


@dataclass(frozen=True)
class KeyInfo:
    """One key as ``fleet_keys show`` lists it: never the key, only its role, id, fingerprint, file and mode."""

    role: str  # fleet | mavlink | command | command-public
    name: str  # key id (fleet, command) or boat name (mavlink)
    fingerprint: str
    path: Path
    mode: int


class KeyStore:
    """A fleet's keys in one folder (mode 0700), one file per key (mode 0600, 64 hex digits and a newline)::

        fleet/<id>.key         fleet HMAC key of the visits envelope, id 0..255 (highest = current)
        mavlink/<boat>.key     the boat's MAVLink 2 signing key (load_signing_key reads it)
        mavlink/retired/       keys replaced by a rotation (needed once, to sign the next SETUP_SIGNING)
        command/<id>.key       the shore's Ed25519 private key (stays on the shore laptop)
        command/<id>.pub       its public key (goes to the boats and the recorder)
    """

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)

    # --- paths --------------------------------------------------------------------------------------
    def mavlink_key_path(self, boat: str) -> Path:
        return self.root / "mavlink" / f"{boat}.key"

    def _ids(self, folder: str, suffix: str) -> list[int]:
        d = self.root / folder
        ids = []
        for p in d.glob(f"*{suffix}") if d.is_dir() else []:
            stem = p.name[: -len(suffix)]
            if stem.isdigit() and 0 <= int(stem) <= 255:
                ids.append(int(stem))
        return sorted(ids)

    def exists(self) -> bool:
        return any(self.root.glob("*/*.key"))

    # --- reading ------------------------------------------------------------------------------------
    def fleet_keys(self) -> dict[int, bytes]:
        """Every fleet key by id (the receivers accept all of them during a rotation)."""
        ids = self._ids("fleet", ".key")
        if not ids:
            raise KeyStoreError(f"{self.root}: no fleet key (run fleet_keys init)")
        return {i: _read_hex_key(self.root / "fleet" / f"{i}.key") for i in ids}

    def current_fleet_key(self) -> tuple[int, bytes]:
        keys = self.fleet_keys()
        kid = max(keys)
        return kid, keys[kid]

    def mavlink_key(self, boat: str) -> bytes:
        path = self.mavlink_key_path(boat)
        if not path.exists():
            raise KeyStoreError(f"{path}: no MAVLink signing key for {boat} (run fleet_keys init or rotate)")
        return _read_hex_key(path)

    def command_public_keys(self) -> dict[int, bytes]:
        return {i: _read_hex_key(self.root / "command" / f"{i}.pub") for i in self._ids("command", ".pub")}

    def command_private_key(self) -> tuple[int, bytes]:
        ids = self._ids("command", ".key")
        if not ids:
            raise KeyStoreError(f"{self.root}: no shore command key here (it stays on the shore laptop)")
        return ids[-1], _read_hex_key(self.root / "command" / f"{ids[-1]}.key")

    def listing(self) -> list[KeyInfo]:
        """Every key file with its fingerprint and mode (for ``fleet_keys show``)."""
        out = []
        for role, folder, suffix in (("fleet", "fleet", ".key"), ("mavlink", "mavlink", ".key"),
                                     ("command", "command", ".key"), ("command-public", "command", ".pub")):
            d = self.root / folder
            for p in sorted(d.glob(f"*{suffix}")) if d.is_dir() else []:
                out.append(KeyInfo(role, p.name[: -len(suffix)], key_fingerprint(_read_hex_key(p)), p,
                                   p.stat().st_mode & 0o777))
        return out

    def too_open(self) -> list[Path]:
        """Store paths readable or writable by group or others (a key store must be the owner's alone)."""
        bad = []
        for p in [self.root, *self.root.rglob("*")]:
            if p.is_symlink():
                bad.append(p)
            elif p.stat().st_mode & 0o077:
                bad.append(p)
        return bad

    # --- writing ------------------------------------------------------------------------------------
    def init(self, boats: Iterable[str], *, force: bool = False) -> None:
        """Fresh keys: fleet key 0, one MAVLink key per boat, shore command key 0. Refuses an existing store
        unless ``force`` (which replaces every key: the autopilots then need install-signing again)."""
        if self.exists() and not force:
            raise KeyStoreError(f"{self.root}: a key store is already here (rotate it, or --force to replace it)")
        for sub in ("", "fleet", "mavlink", "command"):
            _private_dir(self.root / sub)
        if force:
            for old in [*self.root.glob("fleet/*.key"), *self.root.glob("command/*")]:
                old.unlink()
        _write_secret(self.root / "fleet" / "0.key", _hex(os.urandom(KEY_SIZE)), overwrite=force)
        for boat in boats:
            _write_secret(self.mavlink_key_path(boat), _hex(os.urandom(KEY_SIZE)), overwrite=force)
        self._new_command_key(0, overwrite=force)

    def _new_command_key(self, kid: int, *, overwrite: bool = False) -> None:
        private, public = command_keypair()
        _write_secret(self.root / "command" / f"{kid}.key", _hex(private), overwrite=overwrite)
        _write_secret(self.root / "command" / f"{kid}.pub", _hex(public), overwrite=overwrite)

    def rotate(self, what: str, boats: Iterable[str] = (), *, retire: bool = False) -> list[str]:
        """New keys for ``what`` (fleet | mavlink | command); returns what changed, by fingerprint.

        fleet / command: a new id above the highest; the old ones stay (receivers accept them until the whole
        fleet has the new one) unless ``retire``, which deletes every older id. mavlink: each boat's key moves
        to ``mavlink/retired/<boat>.key`` (install-signing signs the SETUP_SIGNING of the new key with it).
        """
        if not self.exists():
            raise KeyStoreError(f"{self.root}: no key store to rotate (run fleet_keys init)")
        changed = []
        if what == "fleet":
            kid = self._next_id("fleet", ".key")
            key = os.urandom(KEY_SIZE)
            _write_secret(self.root / "fleet" / f"{kid}.key", _hex(key), overwrite=False)
            changed.append(f"fleet key {kid} {key_fingerprint(key)}")
            if retire:
                for old in self._ids("fleet", ".key")[:-1]:
                    (self.root / "fleet" / f"{old}.key").unlink()
                    changed.append(f"retired fleet key {old}")
        elif what == "command":
            kid = self._next_id("command", ".key")
            self._new_command_key(kid)
            changed.append(f"command key {kid} {key_fingerprint(self.command_public_keys()[kid])}")
            if retire:
                for old in [i for i in self._ids("command", ".pub") if i != kid]:
                    for suffix in (".key", ".pub"):
                        (self.root / "command" / f"{old}{suffix}").unlink(missing_ok=True)
                    changed.append(f"retired command key {old}")
        elif what == "mavlink":
            _private_dir(self.root / "mavlink" / "retired")
            for boat in boats:
                path = self.mavlink_key_path(boat)
                if path.exists():
                    os.replace(path, self.root / "mavlink" / "retired" / f"{boat}.key")
                key = os.urandom(KEY_SIZE)
                _write_secret(path, _hex(key), overwrite=False)
                changed.append(f"mavlink key {boat} {key_fingerprint(key)}")
        else:
            raise KeyStoreError(f"rotate: unknown key kind {what!r} (fleet, mavlink or command)")
        return changed

    def retired_mavlink_key(self, boat: str) -> bytes | None:
        path = self.root / "mavlink" / "retired" / f"{boat}.key"
        return _read_hex_key(path) if path.exists() else None

    def _next_id(self, folder: str, suffix: str) -> int:
        ids = self._ids(folder, suffix)
        kid = ids[-1] + 1 if ids else 0
        if kid > 255:
            raise KeyStoreError(f"{self.root / folder}: key ids are exhausted (255); retire old ones and start a "
                                "new store")
        return kid


def _hex(key: bytes) -> bytes:
    return key.hex().encode() + b"\n"
