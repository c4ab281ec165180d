"""A boat's fleet link and the shore's commands without ROS (core/fleet_link.py, core/fleet_commands.py)."""

from __future__ import annotations

import json

import pytest

from asv_sampling.core.auth import (
    Receiver,
    Sealer,
    SenderCounter,
    command_keypair,
    overhead,
    seal,
    sign_command,
)
from asv_sampling.core.comms import encode_visits
from asv_sampling.core.fleet_commands import (
    BoatCommands,
    CommandError,
    ShoreCommands,
    command_name,
    parse_name,
    start_time,
)
from asv_sampling.core.fleet_link import FleetLink, status_summary


def test_the_newest_broadcast_is_sent_then_repeated_and_given_to_a_new_reader():
    link = FleetLink(boat=0, n_boats=3, digest_period=10.0)
    assert link.repeat_due(0.0) is None and link.new_reader(0.0) is None  # nothing to repeat yet
    m0 = encode_visits(0, 0, [(1, 1)], position=(1, 1))
    assert link.send(m0, 5.0) == m0
    assert link.repeat_due(14.9) is None and link.repeat_due(15.0) == m0
    m1 = encode_visits(0, 1, [(1, 1), (1, 2)], position=(1, 2))
    link.send(m1, 20.0)
    assert link.new_reader(21.0) == m1  # at once, whatever the period
    assert link.repeat_due(30.9) is None and link.repeat_due(31.0) == m1
    s = link.stats(31.0)
    assert (s["sent_messages"], s["repeats"]) == (5, 3)
    assert s["sent_bytes"] == len(m0) * 2 + len(m1) * 3 and s["sent_bytes_per_s"] == pytest.approx(s["sent_bytes"] / 26)
    assert FleetLink(boat=0, n_boats=1, digest_period=0.0).repeat_due(1e9) is None


def test_each_teammate_message_is_passed_once_and_everything_else_dropped_and_counted():
    link = FleetLink(boat=1, n_boats=3)
    a = encode_visits(0, 4, [(2, 2)])
    assert link.hear(a).passed and link.hear(a).reason == "duplicate"
    assert link.hear(encode_visits(1, 0, [(3, 3)])).reason == "own"
    assert link.hear(encode_visits(5, 0, [(3, 3)])).reason == "unknown_sender"
    junk = link.hear(b"\x09\x00")
    assert junk.reason == "junk" and "version" in junk.error
    assert link.hear(encode_visits(0, 5, [(2, 2), (2, 3)])).message.cells == [(2, 2), (2, 3)]
    c = link.counts
    assert (c["heard_messages"], c["passed"], c["duplicate"], c["own"], c["unknown_sender"], c["junk"]) == (6, 2, 1, 1, 1, 1)


def test_the_rehearsal_range_gate_uses_the_positions_in_the_messages():
    link = FleetLink(boat=0, n_boats=2, range_cells=5.0)
    far = encode_visits(1, 0, [(9, 9)], position=(9, 9))
    assert link.hear(far).passed  # this boat's own cell not known yet: nothing to gate on
    link.own_cell = (0, 0)
    assert link.hear(encode_visits(1, 1, [(9, 9)], position=(9, 9))).reason == "out_of_range"
    assert link.hear(encode_visits(1, 1, [(3, 4)], position=(3, 4))).passed  # distance 5: inclusive, as the simulator
    assert link.hear(encode_visits(1, 2, [(9, 9)])).passed  # no position: cannot be gated
    assert FleetLink(boat=0, n_boats=2, own_cell=(0, 0)).in_range((99, 99))  # no gate


def _sealed_link(boat: int, n: int, key: bytes, counter_file=None, clock=lambda: 1.7e9) -> FleetLink:
    return FleetLink(boat, n, digest_period=10.0, sealer=Sealer(key, 0, boat, SenderCounter(counter_file, clock)),
                     receiver=Receiver({0: key}, range(n)))


def test_sealed_visits_pass_and_forged_replayed_or_unsealed_ones_are_refused_by_reason(tmp_path):
    key, other = bytes(range(32)), bytes(32)
    a, b = _sealed_link(0, 2, key), _sealed_link(1, 2, key)
    m = encode_visits(0, 0, [(1, 1)], position=(1, 1))
    wire = a.send(m, 0.0)
    assert len(wire) - len(m) == overhead(0, a.sealer.counter.last) == a.counts["auth_bytes"]
    got = b.hear(wire)
    assert got.passed and got.payload == m and got.message.cells == [(1, 1)]  # the planner gets the plain message
    again = a.repeat_due(10.0)
    assert again != wire and b.hear(again).reason == "duplicate"  # a repeat: a fresh counter, not a "replay"
    assert b.hear(wire).reason == "auth_replay"  # the old one again: its counter is not above the last
    assert b.hear(seal(encode_visits(0, 9, [(5, 5)]), key=other, key_id=0, sender=0, counter=10**15)).reason == \
        "auth_bad_tag"  # a forger without the key; its huge counter moved nothing:
    assert b.hear(a.send(encode_visits(0, 1, [(1, 1), (1, 2)]), 11.0)).passed
    assert b.hear(encode_visits(0, 2, [(7, 7)])).reason == "auth_malformed"  # no envelope at all
    assert b.hear(seal(m, key=key, key_id=3, sender=0, counter=10**15)).reason == "auth_unknown_key"
    assert b.hear(seal(m, key=key, key_id=0, sender=7, counter=10**15)).reason == "auth_unknown_sender"
    # a key holder (a captured boat) speaking for another boat inside the message
    assert b.hear(seal(encode_visits(0, 3, [(8, 8)]), key=key, key_id=0, sender=1, counter=10**15)).reason == \
        "auth_sender_mismatch"
    assert b.refused_auth == 6 and b.counts["passed"] == 2
    # a restarted receiver keeps refusing the replay (its state file), a restarted sender never reuses a counter
    state = b.auth_state()
    b2 = _sealed_link(1, 2, key)
    b2.restore_auth_state({**state, "junk": 1, "0:x": 2})
    assert b2.hear(wire).reason == "auth_replay"
    path = tmp_path / "visits_counter"
    first = _sealed_link(0, 2, key, path, clock=lambda: 1.8e9).send(m, 0.0)
    rebooted = _sealed_link(0, 2, key, path, clock=lambda: 1.6e9)  # and its clock went back
    assert b2.hear(first).passed and b2.hear(rebooted.send(m, 0.0)).reason == "duplicate"  # accepted, seen before


def test_the_status_summary_is_small_whatever_the_mission():
    status = {"boat": 1, "name": "boat1", "state": "running", "samples": 500, "horizon": 600,
              "visited": [[r, c] for r in range(25) for c in range(20)], "collected": 12.3456789, "heard": 7}
    s = status_summary(status, {"acks": [3]})
    assert s["cell"] == [24, 19] and s["acks"] == [3] and len(json.dumps(s)) < 300


@pytest.fixture(scope="module")
def keys():
    private, public = command_keypair()
    return private, public


def _shore(keys, boats=("boat0", "boat1")):
    counter = iter(range(100, 200))
    return ShoreCommands("fleetA", boats, (0, keys[0]), lambda: next(counter), period=2.0)


def test_a_command_is_repeated_until_every_boat_acknowledges_it(keys):
    shore = _shore(keys)
    b0, b1 = (BoatCommands(n, "fleetA", {0: keys[1]}) for n in ("boat0", "boat1"))
    data = shore.issue("start", 10.0, at=12.5)
    got = b0.receive(data)
    assert got.reason == "accepted" and got.command.cmd == "start" and got.command.at == 12.5
    assert shore.due(11.0) == [] and shore.due(12.0) == [data]
    assert shore.ack("boat0", b0.acks) == ["/fleet/start"] and shore.waiting() == {"/fleet/start": ["boat1"]}
    again = b0.receive(data)  # a repeat it already obeyed: acknowledged, not obeyed twice
    assert again.reason == "replay" and again.ack == got.ack and again.command is None
    b1.receive(data)
    shore.ack("boat1", b1.acks)
    assert shore.pending == [] and shore.due(100.0) == []


def test_a_boat_obeys_only_its_own_fleet_and_its_own_commands(keys, tmp_path):
    shore = _shore(keys)
    b0 = BoatCommands("boat0", "fleetA", {0: keys[1]})
    assert b0.receive(shore.issue("pause", 0.0, boat="boat1")).reason == "other_boat"
    other = ShoreCommands("fleetB", ("boat0",), (0, keys[0]), lambda: 500)
    assert b0.receive(other.issue("abort", 0.0)).reason == "other_fleet"
    forged = sign_command("/fleet/abort", b'{"fleet": "fleetA"}', private_key=command_keypair()[0], key_id=0,
                          counter=900)
    assert b0.receive(forged).reason == "bad_signature" and b0.receive(b"junk").reason == "malformed"
    assert BoatCommands("boat0", "fleetA", {}).receive(forged).reason == "no_keys"
    assert b0.applied == [] and b0.refused["bad_signature"] == 1 and b0.refused["other_fleet"] == 1


def test_newest_wins_per_group_and_survives_a_restart(keys, tmp_path):
    shore = _shore(keys)
    state = tmp_path / "commands.json"
    start = shore.issue("start", 0.0)
    pause = shore.issue("pause", 1.0, boat="boat0")
    resume = shore.issue("resume", 2.0, boat="boat0")
    assert [parse_name(p.name) for p in shore.pending] == [("start", None), ("resume", "boat0")]  # pause retired
    b0 = BoatCommands("boat0", "fleetA", {0: keys[1]}, state)
    assert b0.receive(resume).command.cmd == "resume"
    assert b0.receive(pause).reason == "replay"  # older than the resume: acknowledged, never obeyed
    assert b0.receive(start).command.cmd == "start"  # another group: a later pause does not make it stale
    rebooted = BoatCommands("boat0", "fleetA", {0: keys[1]}, state)
    assert rebooted.receive(resume).reason == "replay" and rebooted.receive(start).reason == "replay"
    abort = shore.issue("abort", 3.0)
    assert [p.data for p in shore.pending] == [abort]  # abort retires everything still pending


def test_command_names_and_the_start_rule():
    assert command_name("abort") == "/fleet/abort" and command_name("pause", "boat2") == "/boat2/pause"
    assert parse_name("/boat2/resume") == ("resume", "boat2") and parse_name("/fleet/start") == ("start", None)
    for bad in ("/boat2/start", "/fleet/pause", "/x", "/a/b/c"):
        with pytest.raises(CommandError):
            parse_name(bad)
    with pytest.raises(CommandError, match="needs a boat"):
        command_name("pause")
    with pytest.raises(CommandError, match="not in the fleet"):
        _shore((b"\0" * 32, None)).issue("pause", 0.0, boat="boat7")
    assert start_time(None, None) is None and start_time(100.0, None) == 100.0
    assert start_time(100.0, 90.0) == 90.0 and start_time(None, 90.0) == 90.0 and start_time(80.0, 90.0) == 80.0
