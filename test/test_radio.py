"""The radio model (core/radio.py) on a simulated clock: range, liveness, loss, latency, bandwidth, queue, counters.

Every time here is a plain float passed in, so each assertion is exact: no DDS, no wall clock.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from asv_sampling.core.radio import (
    COUNTERS,
    RANGE_TOLERANCE,
    Delivery,
    RadioError,
    RadioModel,
    RadioSettings,
    within_range,
)

BOATS = ("boat0", "boat1", "boat2")


def radio(positions: dict[str, tuple[float, float]], now: float = 0.0, seed: int | None = None, **settings) -> RadioModel:
    """A radio over BOATS with the given boats heard at ``now`` at these positions."""
    rng = None if seed is None else np.random.default_rng(seed)
    r = RadioModel(BOATS, RadioSettings(**settings), rng)
    for b, xy in positions.items():
        r.update_position(b, xy, now)
    return r


def received(deliveries: list[Delivery]) -> list[tuple[str, str, bytes]]:
    return [(d.sender, d.receiver, d.data) for d in deliveries]


# --- range ---------------------------------------------------------------------------------------------------


def test_range_boundary_is_inclusive_with_one_relative_tolerance():
    assert within_range(5.0, 5.0) and not within_range(5.0 + 1e-6, 5.0)
    assert within_range(1.0 + 0.9e-9, 1.0) and not within_range(1.0 + 1.1e-9, 1.0)  # absolute below 1
    big = 1000.0  # relative above 1: the same rule in cells and in metres
    assert within_range(big + 0.9 * RANGE_TOLERANCE * big, big)
    assert not within_range(big + 1.1 * RANGE_TOLERANCE * big, big)
    assert not within_range(0.0, 0.0) and not within_range(0.0, -1.0)  # range <= 0: radios off
    assert within_range(1e300, math.inf)
    d = np.array([0.0, 4.0, 5.0, 6.0])
    assert within_range(d, 5.0).tolist() == [True, True, True, False]
    assert within_range(d, 0.0).tolist() == [False] * 4


def test_gate_delivers_in_range_counts_out_of_range():
    r = radio({"boat0": (0.0, 0.0), "boat1": (3.0, 4.0), "boat2": (3.0, 4.1)}, range=5.0)
    r.submit("boat0", b"hello", 1.0)
    assert received(r.due(1.0)) == [("boat0", "boat1", b"hello")]
    c = r.counters
    assert c["boat0"]["sent_messages"] == 1 and c["boat0"]["sent_bytes"] == 5
    assert c["boat1"]["received_messages"] == 1 and c["boat1"]["received_bytes"] == 5
    assert c["boat2"]["out_of_range"] == 1 and c["boat2"]["received_messages"] == 0
    assert c["boat0"]["received_messages"] == 0  # the sender never hears itself
    assert set(c["boat0"]) == set(COUNTERS)


def test_range_zero_means_no_communication_even_co_located():
    r = radio({b: (1.0, 1.0) for b in BOATS}, range=0.0)
    r.submit("boat0", b"x", 0.0)
    assert r.due(0.0) == []
    assert [r.counters[b]["out_of_range"] for b in BOATS] == [0, 1, 1]


def test_unknown_range_drops_as_no_map_until_known():
    r = radio({"boat0": (0.0, 0.0), "boat1": (1.0, 0.0)}, range=None)
    r.submit("boat0", b"a", 0.0)
    assert r.due(0.0) == [] and r.counters["boat0"]["no_map"] == 1
    r.configure(range=10.0)
    r.submit("boat0", b"b", 1.0)
    assert received(r.due(1.0)) == [("boat0", "boat1", b"b")]


def test_gate_uses_positions_when_the_transmission_starts():
    """A message waiting for the radio is gated on where the boats are when it goes on air, not when submitted."""
    r = radio({"boat0": (0.0, 0.0), "boat1": (5.0, 0.0), "boat2": (50.0, 0.0)}, range=10.0, bandwidth=10.0)
    r.submit("boat0", b"0123456789", 0.0)  # on air 0..1
    r.submit("boat0", b"abcdefghij", 0.0)  # waits, on air 1..2
    r.update_position("boat2", (8.0, 0.0), 0.5)  # moves into range before the second starts
    out = r.due(2.0)
    assert received(out) == [("boat0", "boat1", b"0123456789"), ("boat0", "boat1", b"abcdefghij"),
                             ("boat0", "boat2", b"abcdefghij")]
    assert r.counters["boat2"]["out_of_range"] == 1


# --- latency and bandwidth ------------------------------------------------------------------------------------


def test_latency_delays_delivery_exactly():
    r = radio({"boat0": (0.0, 0.0), "boat1": (1.0, 0.0)}, latency=0.3)
    r.submit("boat0", b"m", 10.0)
    assert r.next_due() == pytest.approx(10.3)
    assert r.due(10.29) == [] and r.counters["boat1"]["received_messages"] == 0
    (d,) = r.due(10.3)
    assert (d.sent, d.due, d.receiver) == (10.0, pytest.approx(10.3), "boat1")
    assert r.next_due() is None and r.counters["boat1"]["received_messages"] == 1


def test_bandwidth_serialises_each_senders_messages_by_air_time():
    """100 B/s, 25-byte messages: each occupies the radio 0.25 s; deliveries at start + air time + latency."""
    r = radio({"boat0": (0.0, 0.0), "boat1": (1.0, 0.0), "boat2": (2.0, 0.0)}, bandwidth=100.0, latency=0.1)
    msgs = [bytes([i]) * 25 for i in range(3)]
    for m in msgs:
        r.submit("boat0", m, 0.0)
    r.submit("boat1", b"z" * 50, 0.0)  # another sender's radio is independent
    out = r.due(10.0)
    times = {(d.sender, d.receiver, d.data): (d.sent, d.due) for d in out}
    for k, m in enumerate(msgs):
        assert times[("boat0", "boat1", m)] == (pytest.approx(0.25 * k), pytest.approx(0.25 * (k + 1) + 0.1))
    assert times[("boat1", "boat0", b"z" * 50)] == (0.0, pytest.approx(0.6))
    assert [d.due for d in out] == sorted(d.due for d in out)  # returned in due order


def test_a_message_submitted_to_an_idle_radio_starts_at_once():
    r = radio({"boat0": (0.0, 0.0), "boat1": (1.0, 0.0)}, bandwidth=10.0)
    r.submit("boat0", b"x" * 10, 0.0)  # on air 0..1
    r.submit("boat0", b"y" * 10, 5.0)  # the radio has been free since 1.0
    assert [(d.sent, d.due) for d in r.due(100.0)] == [(0.0, 1.0), (5.0, 6.0)]


def test_full_queue_drops_the_oldest_waiting():
    """queue_limit 2: seq 0 goes on air at once, 1..5 queue behind it; 1, 2, 3 are the oldest and dropped."""
    r = radio({"boat0": (0.0, 0.0), "boat1": (1.0, 0.0)}, bandwidth=100.0, queue_limit=2)
    msgs = [bytes([seq]) * 25 for seq in range(6)]
    for m in msgs:
        r.submit("boat0", m, 0.0)
    assert [d.data[0] for d in r.due(100.0)] == [0, 4, 5]
    c = r.counters["boat0"]
    assert c["dropped_queue"] == 3 and c["sent_messages"] == 6 and c["sent_bytes"] == 150


def test_unlimited_bandwidth_never_queues():
    r = radio({"boat0": (0.0, 0.0), "boat1": (1.0, 0.0)}, queue_limit=1)
    for i in range(5):
        r.submit("boat0", bytes([i]), 0.0)
    assert [d.data for d in r.due(0.0)] == [bytes([i]) for i in range(5)]
    assert r.counters["boat0"]["dropped_queue"] == 0


def test_next_due_reports_the_next_transmission_or_delivery():
    r = radio({"boat0": (0.0, 0.0), "boat1": (1.0, 0.0)}, bandwidth=10.0)
    assert r.next_due() is None
    r.submit("boat0", b"x" * 10, 0.0)
    r.submit("boat0", b"y" * 10, 0.0)
    assert r.next_due() == 1.0  # the first arrives and the second goes on air at 1.0
    assert len(r.due(1.0)) == 1 and r.next_due() == 2.0


# --- loss ----------------------------------------------------------------------------------------------------


def test_loss_is_one_seeded_draw_per_in_range_live_receiver():
    n = 40
    r = radio({"boat0": (0.0, 0.0), "boat1": (5.0, 0.0), "boat2": (500.0, 0.0)}, seed=7, range=10.0, loss=0.5)
    for seq in range(n):
        r.submit("boat0", bytes([seq]), float(seq))
    keep = np.random.default_rng(7).random(n) >= 0.5  # boat2 is out of range: no draw for it
    assert [d.data[0] for d in r.due(float(n))] == [i for i in range(n) if keep[i]]
    assert r.counters["boat1"]["lost"] == n - keep.sum() and r.counters["boat2"]["lost"] == 0


def test_loss_draws_follow_transmission_order_then_roster_order():
    """Queued messages go on air earliest first across senders (boat1's second before boat0's), each drawing
    for its receivers in roster order."""

    def keeps(s: int) -> list[bool]:
        return (np.random.default_rng(s).random(8) >= 0.5).tolist()

    seed = next(s for s in range(100) if keeps(s)[4:6] != keeps(s)[6:8])  # roster order would differ
    r = radio({b: (float(i), 0.0) for i, b in enumerate(BOATS)}, seed=seed, loss=0.5, bandwidth=10.0)
    r.submit("boat0", b"a" * 15, 0.0)  # on air 0..1.5
    r.submit("boat0", b"b" * 15, 0.0)  # waits, on air 1.5..3
    r.submit("boat1", b"c" * 10, 0.0)  # on air 0..1
    r.submit("boat1", b"d" * 10, 0.0)  # waits, on air 1..2: before boat0's second
    keep = iter(keeps(seed))
    order = [("boat0", "boat1", b"a"), ("boat0", "boat2", b"a"), ("boat1", "boat0", b"c"), ("boat1", "boat2", b"c"),
             ("boat1", "boat0", b"d"), ("boat1", "boat2", b"d"), ("boat0", "boat1", b"b"), ("boat0", "boat2", b"b")]
    want = {o for o in order if next(keep)}
    assert {(d.sender, d.receiver, d.data[:1]) for d in r.due(10.0)} == want


def test_same_inputs_and_seed_give_the_same_deliveries():
    def run(seed: int) -> list[Delivery]:
        r = radio({b: (float(i), 0.0) for i, b in enumerate(BOATS)}, seed=seed, loss=0.3, bandwidth=50.0,
                  latency=0.2, queue_limit=3)
        out: list[Delivery] = []
        for k in range(60):
            r.submit(BOATS[k % 3], bytes([k]) * (5 + k % 7), 0.1 * k)
            out += r.due(0.1 * k)
        return out + r.due(1e9)

    assert run(3) == run(3) and run(3) != run(4)


def test_loss_one_loses_everything_and_needs_an_rng():
    r = radio({"boat0": (0.0, 0.0), "boat1": (1.0, 0.0)}, seed=0, loss=1.0)
    r.submit("boat0", b"x", 0.0)
    assert r.due(0.0) == [] and r.counters["boat1"]["lost"] == 1
    with pytest.raises(RadioError, match="seeded rng"):
        RadioModel(BOATS, RadioSettings(loss=0.5))
    plain = RadioModel(BOATS)
    with pytest.raises(RadioError, match="seeded rng"):
        plain.configure(loss=0.1)
    assert plain.settings.loss == 0.0  # refused: the old settings stay


# --- liveness ------------------------------------------------------------------------------------------------


def test_silent_boats_are_forgotten_until_heard_again():
    r = radio({b: (float(i), 0.0) for i, b in enumerate(BOATS)}, silence_timeout=1.0)
    assert r.alive_boats(1.0) == list(BOATS)  # the timeout is inclusive
    r.update_position("boat0", (0.0, 0.0), 1.5)
    r.update_position("boat2", (2.0, 0.0), 1.5)
    assert r.alive_boats(2.0) == ["boat0", "boat2"] and not r.alive("boat1", 1.0 + 1e-9)
    r.submit("boat0", b"x", 2.0)
    assert received(r.due(2.0)) == [("boat0", "boat2", b"x")]  # the forgotten boat gets nothing
    assert r.counters["boat1"]["out_of_range"] == 0 and r.counters["boat1"]["lost"] == 0
    r.submit("boat1", b"y", 2.0)  # a broadcast revives it (its position is known)
    assert {d.receiver for d in r.due(2.0)} == {"boat0", "boat2"}
    assert r.alive("boat1", 2.0)


def test_a_sender_without_position_or_forgotten_when_on_air_is_not_relayed():
    r = RadioModel(BOATS, RadioSettings(silence_timeout=1.0))
    r.update_position("boat1", (0.0, 0.0), 0.0)
    r.submit("boat0", b"x", 0.0)  # heard, but no position: never alive
    assert r.due(0.0) == [] and r.counters["boat0"]["sent_messages"] == 1 and not r.alive("boat0", 0.0)
    r = radio({"boat0": (1.0, 0.0), "boat1": (0.0, 0.0)}, silence_timeout=1.0, bandwidth=10.0)
    for _ in range(3):
        r.submit("boat0", b"y" * 10, 0.0)  # on air at 0, 1 and 2: the last after the sender is forgotten
    for t in (0.5, 1.5, 2.5):
        r.update_position("boat1", (0.0, 0.0), t)  # the receiver stays alive throughout
    assert [d.sent for d in r.due(10.0)] == [0.0, 1.0]


def test_a_rejected_message_is_counted_but_not_heard():
    r = RadioModel(BOATS, RadioSettings(silence_timeout=1.0))
    r.update_position("boat0", (0.0, 0.0), 0.0)
    r.reject("boat0")
    assert r.counters["boat0"]["rejected"] == 1 and not r.alive("boat0", 5.0)


# --- roster and settings -------------------------------------------------------------------------------------


def test_roster_change_keeps_staying_boats_and_drops_deliveries_to_removed_ones():
    r = radio({b: (float(i), 0.0) for i, b in enumerate(BOATS)}, latency=1.0)
    r.submit("boat0", b"x", 0.0)
    r.set_roster(["boat0", "boat2", "boat3"])
    assert r.boats == ("boat0", "boat2", "boat3")
    assert received(r.due(1.0)) == [("boat0", "boat2", b"x")]
    assert r.counters["boat0"]["sent_messages"] == 1 and r.position("boat3") is None
    with pytest.raises(RadioError, match="boat1"):
        r.submit("boat1", b"x", 2.0)
    with pytest.raises(RadioError, match="duplicate"):
        r.set_roster(["boat0", "boat0"])


@pytest.mark.parametrize("bad", [
    {"loss": 1.5}, {"loss": float("nan")}, {"latency": -1.0}, {"bandwidth": -1.0}, {"bandwidth": math.inf},
    {"queue_limit": 0}, {"queue_limit": 2.5}, {"silence_timeout": -0.1}, {"range": float("nan")}, {"range": "x"},
])
def test_bad_settings_are_refused_naming_the_field(bad):
    (name,) = bad
    with pytest.raises(RadioError, match=name):
        RadioSettings(**bad)
