"""Authenticated inter-boat messages and signed shore commands (core/auth.py): what is accepted, what is refused."""

from __future__ import annotations

import hashlib
import hmac

import pytest

from asv_sampling.core import auth
from asv_sampling.core.auth import (
    AuthError,
    CommandVerifier,
    Receiver,
    Sealer,
    SenderCounter,
    command_keypair,
    seal,
    sign_command,
)
from asv_sampling.core.comms import decode_visits, encode_visits

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))
VISITS = encode_visits(1, 4, [(3, 4), (3, 5)], position=(3, 5))


def receiver(**kw) -> Receiver:
    return Receiver(keys=kw.pop("keys", {0: KEY}), senders=kw.pop("senders", range(3)), **kw)


def test_golden_layout_and_tag_is_truncated_hmac_sha256():
    data = seal(VISITS, key=KEY, key_id=7, sender=1, counter=300)
    head = bytes([0xA1, 7, 1, 0xAC, 0x02])  # version, key id, sender varint, counter 300 as varint
    assert data[:5] == head and data[5:-8] == VISITS
    expect = hmac.new(KEY, auth.CONTEXT + head + VISITS, hashlib.sha256).digest()[:8]
    assert data[-8:] == expect
    assert len(data) - len(VISITS) == auth.overhead(1, 300) == 13


def test_authentic_message_is_accepted_with_its_payload():
    r = receiver()
    v = r.accept(seal(VISITS, key=KEY, key_id=0, sender=1, counter=5))
    assert v.ok and v.reason == "accepted" and (v.sender, v.counter, v.key_id) == (1, 5, 0)
    assert decode_visits(v.payload) == decode_visits(VISITS)
    assert r.counts["accepted"] == 1


def test_every_single_bit_flip_is_refused():
    data = seal(VISITS, key=KEY, key_id=0, sender=1, counter=5)
    r = receiver()
    for i in range(len(data)):
        for bit in range(8):
            forged = bytearray(data)
            forged[i] ^= 1 << bit
            assert not r.accept(bytes(forged)).ok
    assert r.counts["accepted"] == 0
    assert r.counts["bad_tag"] > 0 and r.counts["unknown_key"] > 0 and r.counts["malformed"] > 0
    assert r.accept(data).ok  # the forgeries did not move the counter: the real message still counts


def test_wrong_key_unknown_sender_unknown_key_are_counted_apart():
    r = receiver()
    assert r.accept(seal(VISITS, key=OTHER, key_id=0, sender=1, counter=1)).reason == "bad_tag"
    assert r.accept(seal(VISITS, key=KEY, key_id=0, sender=3, counter=1)).reason == "unknown_sender"
    assert r.accept(seal(VISITS, key=KEY, key_id=9, sender=1, counter=1)).reason == "unknown_key"
    assert {k: r.counts[k] for k in ("bad_tag", "unknown_sender", "unknown_key", "accepted")} == {
        "bad_tag": 1, "unknown_sender": 1, "unknown_key": 1, "accepted": 0}


def test_replays_and_old_counters_are_refused_per_sender():
    r = receiver()
    m5 = seal(VISITS, key=KEY, key_id=0, sender=1, counter=5)
    assert r.accept(m5).ok
    assert r.accept(m5).reason == "replay"
    assert r.accept(seal(VISITS, key=KEY, key_id=0, sender=1, counter=4)).reason == "replay"
    assert r.accept(seal(VISITS, key=KEY, key_id=0, sender=2, counter=1)).ok  # another sender counts on its own
    assert r.accept(seal(VISITS, key=KEY, key_id=0, sender=1, counter=6)).ok
    assert r.counts["replay"] == 2 and r.last_accepted == {(0, 1): 6, (0, 2): 1}


def test_a_forged_huge_counter_cannot_lock_a_sender_out():
    r = receiver()
    r.accept(seal(VISITS, key=OTHER, key_id=0, sender=1, counter=2**62))  # not the fleet key
    assert r.accept(seal(VISITS, key=KEY, key_id=0, sender=1, counter=10)).ok


def test_a_restored_receiver_refuses_what_it_accepted_before_the_restart():
    first = receiver()
    m = seal(VISITS, key=KEY, key_id=0, sender=1, counter=5)
    assert first.accept(m).ok
    again = receiver(last_accepted=dict(first.last_accepted))
    assert again.accept(m).reason == "replay"


def test_rotation_accepts_both_key_ids_while_the_fleet_moves_over():
    r = receiver(keys={0: KEY, 1: OTHER})
    assert r.accept(seal(VISITS, key=KEY, key_id=0, sender=1, counter=5)).ok
    assert r.accept(seal(VISITS, key=OTHER, key_id=1, sender=1, counter=1)).ok  # counters are per key id
    assert r.accept(seal(VISITS, key=KEY, key_id=1, sender=1, counter=2)).reason == "bad_tag"


@pytest.mark.parametrize("junk", [None, 5, "text", b"", b"\xa1", bytes(30), [1, 2, 300], object()])
def test_junk_is_refused_never_raised(junk):
    v = receiver().accept(junk)
    assert not v.ok and v.reason == "malformed"


def test_bad_settings_are_named():
    with pytest.raises(AuthError, match="fleet key must be 32 bytes"):
        seal(VISITS, key=b"short", key_id=0, sender=0, counter=0)
    with pytest.raises(AuthError, match="key_id"):
        seal(VISITS, key=KEY, key_id=256, sender=0, counter=0)
    with pytest.raises(AuthError, match="fleet key 0 must be 32 bytes"):
        Receiver(keys={0: b"x"}, senders=[0])


def test_sender_counter_survives_a_restart_and_a_clock_jumping_back(tmp_path):
    path = tmp_path / "j" / "visits.counter"
    now = [1_800_000_000.0]
    c = SenderCounter(path, clock=lambda: now[0])
    first = c.next()
    assert first == int(now[0] * 1000) - auth.COUNTER_EPOCH_MS and c.next() == first + 1  # same ms: still +1
    now[0] -= 3600.0  # the companion computer rebooted with an old clock
    again = SenderCounter(path, clock=lambda: now[0])
    assert again.next() == first + 2  # the persisted floor wins over the clock
    path.unlink()  # the counter file is lost, but the clock is right again
    now[0] += 7200.0
    fresh = SenderCounter(path, clock=lambda: now[0])
    assert fresh.next() > first + 2
    path.write_text("garbage\n")
    with pytest.raises(AuthError, match="unreadable sender counter"):
        SenderCounter(path)


def test_a_rebooted_sender_is_not_refused_as_a_replay(tmp_path):
    path = tmp_path / "boat1.counter"
    r = receiver()
    s = Sealer(KEY, 0, 1, SenderCounter(path))
    assert r.accept(s.seal(VISITS)).ok
    rebooted = Sealer(KEY, 0, 1, SenderCounter(path))
    assert r.accept(rebooted.seal(VISITS)).ok


# --- signed shore commands -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def shore():
    return command_keypair()


def test_signed_command_is_obeyed_once(shore):
    private, public = shore
    v = CommandVerifier({3: public}, allowed={"/fleet/abort"})
    cmd = sign_command("/fleet/abort", b"", private_key=private, key_id=3, counter=10)
    got = v.verify(cmd)
    assert got.ok and got.name == "/fleet/abort" and got.request == b"" and got.counter == 10
    assert v.verify(cmd).reason == "replay"


def test_commands_from_other_keys_names_or_tampered_are_refused(shore):
    private, public = shore
    other_private, _ = command_keypair()
    v = CommandVerifier({3: public}, allowed={"/fleet/abort", "/boat0/planner/change_state"})
    assert v.verify(sign_command("/fleet/abort", b"", private_key=other_private, key_id=3, counter=1)).reason == \
        "bad_signature"
    assert v.verify(sign_command("/fleet/abort", b"", private_key=private, key_id=4, counter=1)).reason == \
        "unknown_key"
    assert v.verify(sign_command("/boat1/planner/change_state", b"\x03", private_key=private, key_id=3,
                                 counter=2)).reason == "not_allowed"
    good = sign_command("/boat0/planner/change_state", b"\x03", private_key=private, key_id=3, counter=3)
    tampered = bytearray(good)
    tampered[-65] ^= 0x01  # the request byte: deactivate becomes another transition
    assert v.verify(bytes(tampered)).reason == "bad_signature"
    assert v.verify(good).ok and v.verify(good).reason == "replay"
    assert v.verify(b"\xa2\x03junk").reason == "malformed"
    assert v.counts["accepted"] == 1
