"""Visit-message codec (the ROS wire format) and the simulator's range-limited channel."""

from __future__ import annotations

import numpy as np
import pytest

from asv_sampling.core.comms import (
    Channel,
    CommsError,
    VisitMessage,
    comm_range_cells,
    decode_visits,
    encode_visits,
    in_range,
    in_range_matrix,
)
from asv_sampling.core.grid import Grid

# --- codec ---------------------------------------------------------------------------------------------


def test_golden_bytes_keep_the_wire_format_stable():
    # version 1, flags 0, sender 2, seq 5, stride 1+5, count 3, zigzag deltas of 22, +1, +6
    data = encode_visits(2, 5, [(3, 4), (3, 5), (4, 5)])
    assert data == bytes([0x01, 0x00, 0x02, 0x05, 0x06, 0x03, 44, 2, 12])
    assert decode_visits(data) == VisitMessage(2, 5, [(3, 4), (3, 5), (4, 5)])


def test_golden_bytes_with_position_and_target():
    data = encode_visits(0, 1, [(1, 1)], position=(1, 1), target=(0, 2))
    # stride = 1 + 2 (target col); index(1,1) = 4 -> zigzag 8; position 4; target 2
    assert data == bytes([0x01, 0x03, 0x00, 0x01, 0x03, 0x01, 8, 4, 2])
    msg = decode_visits(data)
    assert msg.position == (1, 1) and msg.target == (0, 2) and msg.cells == [(1, 1)]


def test_golden_bytes_of_version_2():
    # version 2, flags varint 0x1D (position, step, heading, decisions), sender 1, seq 0, stride 1+3, one cell
    data = encode_visits(1, 0, [(2, 3)], position=(2, 3), step=130, heading=6, decisions=130)
    assert data == bytes([0x02, 0x1D, 0x01, 0x00, 0x04, 0x01, 22, 11, 0x82, 0x01, 0x06, 0x82, 0x01])
    msg = decode_visits(data)
    assert (msg.version, msg.step, msg.heading, msg.decisions, msg.intents, msg.down) == (2, 130, 6, 130, (), ())


def test_version_2_roundtrip_of_every_field():
    kw = dict(position=(7, 9), target=(30, 2), step=4000, heading=3, decisions=123456,
              intents=[(7, 10), (8, 10), (9, 11), (0, 0)], down=[5, 0, 17])
    msg = decode_visits(encode_visits(4, 9, [(6, 9), (7, 9)], **kw))
    assert msg == VisitMessage(4, 9, [(6, 9), (7, 9)], (7, 9), (30, 2), 4000, 3, 123456,
                               ((7, 10), (8, 10), (9, 11), (0, 0)), (0, 5, 17), 2)
    # intents without a position chain from index 0; an empty message with only a step is valid
    assert decode_visits(encode_visits(0, 0, [], intents=[(3, 1)])).intents == ((3, 1),)
    assert decode_visits(encode_visits(0, 0, [], step=0)).step == 0


def test_plain_messages_stay_version_1_and_version_1_bytes_still_decode():
    assert encode_visits(2, 5, [(3, 4)], position=(3, 4), target=(1, 1))[0] == 1
    assert encode_visits(2, 5, [(3, 4)], step=1)[0] == 2
    old = bytes([0x01, 0x03, 0x00, 0x01, 0x03, 0x01, 8, 4, 2])  # written by the version-1 encoder
    msg = decode_visits(old)
    assert (msg.version, msg.position, msg.target, msg.step, msg.decisions, msg.down) == (1, (1, 1), (0, 2), None,
                                                                                          None, ())
    with pytest.raises(CommsError, match="flags"):  # version-2 fields are not version-1 flags
        decode_visits(bytes([0x01, 0x04, 0, 0, 1, 0, 0]))


def test_version_2_refuses_truncation_and_bad_fields():
    data = encode_visits(3, 2, [(1, 2)], position=(1, 2), step=9, heading=1, decisions=9, intents=[(1, 3)], down=[1])
    for n in range(len(data)):
        with pytest.raises(CommsError):
            decode_visits(data[:n])
    with pytest.raises(CommsError, match="heading"):
        encode_visits(0, 0, [], heading=8)
    with pytest.raises(CommsError, match="heading"):
        decode_visits(bytes([0x02, 0x08, 0, 0, 1, 0, 9]))
    with pytest.raises(CommsError, match="down count"):
        decode_visits(bytes([0x02, 0x40, 0, 0, 1, 0, 9]))


def test_golden_bytes_of_version_3():
    # version 3, flags varint 0x80 (values), sender 1, seq 0, stride 1+3, two cells (row-major 11, 15), then the
    # values: zigzag(-10) = 19, two values, codes 512 (0.5 * 1024) and 513 as deltas from 0: zigzag 1024, 2
    data = encode_visits(1, 0, [(2, 3), (3, 3)], values=[0.5, 0.5009], value_exponent=-10)
    assert data == bytes([0x03, 0x80, 0x01, 0x01, 0x00, 0x04, 0x02, 22, 8, 19, 0x02, 0x80, 0x08, 0x02])
    msg = decode_visits(data)
    assert (msg.version, msg.values, msg.value_exponent) == (3, (0.5, 513 / 1024), -10)


def test_version_3_carries_values_and_only_when_given():
    cells = [(5, c) for c in range(10)]
    vals = [0.1 * c + 0.0003 * (c % 3) for c in range(10)]
    vals[4] = None
    kw = dict(position=(5, 9), step=12, heading=2, decisions=12)
    msg = decode_visits(encode_visits(2, 3, cells, values=vals, **kw))
    assert msg.version == 3 and msg.values[4] is None and msg.step == 12
    for v, got in zip(vals, msg.values, strict=True):
        if v is not None:
            assert abs(got - v) <= 2.0**-10 / 2  # at most half a quantum
    # the lowest version that carries what is given: no value at all is version 2 (or 1), byte for byte
    assert encode_visits(2, 3, cells, values=[None] * 10, **kw) == encode_visits(2, 3, cells, **kw)
    assert encode_visits(2, 3, cells, values=[None] * 10)[0] == 1
    assert decode_visits(encode_visits(0, 0, cells[:1], values=[-3.25], value_exponent=-2)).values == (-3.25,)
    # compact: smooth values along a path (1 % of the peak from cell to cell) cost a byte each, plus 3 bytes
    plain = encode_visits(2, 3, cells, **kw)
    assert len(encode_visits(2, 3, cells, values=[0.01 * c for c in range(10)], **kw)) <= len(plain) + 1 + 2 + 10


def test_version_3_refuses_bad_values():
    data = encode_visits(3, 2, [(1, 2), (1, 3)], position=(1, 3), step=2, values=[0.25, None])
    for n in range(len(data)):
        with pytest.raises(CommsError):
            decode_visits(data[:n])
    with pytest.raises(CommsError, match="values"):
        encode_visits(0, 0, [(1, 1)], values=[0.1, 0.2])
    with pytest.raises(CommsError, match=r"values\[0\]"):
        encode_visits(0, 0, [(1, 1)], values=[float("nan")])
    with pytest.raises(CommsError, match="value_exponent"):
        encode_visits(0, 0, [(1, 1)], values=[1.0], value_exponent=99)
    # header v3, flags 0x80, sender, seq, stride 1, one cell (index 0), exponent 0, then a bad count or bitmap
    with pytest.raises(CommsError, match="values count"):
        decode_visits(bytes([3, 0x80, 0x01, 0, 0, 1, 1, 0, 0, 2, 0]))
    with pytest.raises(CommsError, match="bitmap"):  # two cells, one value, but a bitmap marking both
        decode_visits(bytes([3, 0x80, 0x01, 0, 0, 2, 2, 0, 2, 0, 1, 0x03, 0]))
    with pytest.raises(CommsError, match="past the last cell"):
        decode_visits(bytes([3, 0x80, 0x01, 0, 0, 2, 2, 0, 2, 0, 1, 0x05, 0]))
    with pytest.raises(CommsError, match="flags"):  # values are not a version-2 field
        decode_visits(bytes([2, 0x80, 0x01, 0, 0, 1, 1, 0, 0, 1, 0]))


@pytest.mark.parametrize(
    "sender,seq,cells",
    [
        (0, 0, []),
        (7, 123456789, [(0, 0)]),
        (99, 3, [(5, 9), (5, 8), (4, 8), (4, 7), (3, 7), (2, 7), (2, 8)]),
        (1, 2, [(1023, 1023), (0, 0), (1023, 0), (0, 1023)]),
        (2**40, 2**62, [(2**20, 2**20), (3, 3)]),
    ],
)
def test_roundtrip(sender, seq, cells):
    msg = decode_visits(encode_visits(sender, seq, cells))
    assert (msg.sender, msg.seq, msg.cells) == (sender, seq, cells)
    assert msg.position is None and msg.target is None


def test_numpy_cells_and_compactness():
    path = np.array([(10, c) for c in range(100, 140)], dtype=np.int64)  # a straight run east
    data = encode_visits(1, 0, path)
    assert decode_visits(data).cells == [tuple(p) for p in path.tolist()]
    header = 6 + 2  # version, flags, sender, seq, stride (2 bytes: 140), count ; first index 2 bytes
    assert len(data) <= header + 2 + (len(path) - 1)  # every later step of +1 costs one byte
    north = [(r, 5) for r in range(40)]  # steps of +stride: one byte each while stride < 64
    assert len(encode_visits(1, 0, north)) <= 6 + 1 + len(north)


@pytest.mark.parametrize(
    "kwargs,field",
    [
        (dict(sender=-1, seq=0, cells=[]), "sender"),
        (dict(sender=0, seq=1.5, cells=[]), "seq"),
        (dict(sender=0, seq=0, cells=[(-1, 2)]), "non-negative"),
        (dict(sender=0, seq=0, cells=[(1, 2, 3)]), "cells[0]"),
        (dict(sender=0, seq=0, cells=[(1, 2)], target=(0, -3)), "target"),
    ],
)
def test_encode_rejects_bad_input(kwargs, field):
    with pytest.raises(CommsError, match=field.replace("[", r"\[").replace("]", r"\]")):
        encode_visits(**kwargs)


def test_every_truncation_is_refused():
    data = encode_visits(300, 70000, [(3, 4), (300, 5), (4, 5)], position=(2, 2), target=(9, 9))
    for n in range(len(data)):
        with pytest.raises(CommsError):
            decode_visits(data[:n])


@pytest.mark.parametrize(
    "data,what",
    [
        (bytes([4, 0, 0, 0, 1, 0]), "version"),
        (bytes([2, 0x80, 0x01, 0, 0, 1, 0]), "flags"),
        (bytes([1, 0x84, 0, 0, 1, 0]), "flags"),
        (bytes([1, 0, 0, 0, 1, 0, 7]), "trailing"),
        (bytes([1, 0, 0, 0, 0, 0]), "stride"),
        (bytes([1, 0, 0, 0, 1, 50, 2]), "count"),
        (bytes([1, 0] + [0xFF] * 11 + [0]), "over-long"),
        (bytes([1, 0, 0, 0, 1, 1, 1]), "negative"),
    ],
)
def test_decode_names_the_problem(data, what):
    with pytest.raises(CommsError, match=what):
        decode_visits(data)


def test_garbage_only_ever_raises_comms_error():
    rng = np.random.default_rng(5)
    for _ in range(3000):
        blob = rng.integers(0, 256, size=int(rng.integers(0, 24)), dtype=np.uint8).tobytes()
        if rng.random() < 0.5 and blob:
            blob = bytes([1, int(rng.integers(0, 4))]) + blob
        try:
            msg = decode_visits(blob)
        except CommsError:
            continue
        assert all(r >= 0 and c >= 0 for r, c in msg.cells)


# --- range ---------------------------------------------------------------------------------------------


def test_comm_range_cells_conversions():
    grid = Grid(np.ones((30, 40)), resolution=2.0)  # D_max = 50 cells = 100 m
    assert comm_range_cells(grid) == float("inf")
    assert comm_range_cells(grid, comm_range=0.1) == pytest.approx(5.0)
    assert comm_range_cells(grid, comm_range=1.0) == pytest.approx(50.0)
    assert comm_range_cells(grid, comm_range_m=10.0) == pytest.approx(5.0)
    for bad in (-0.1, 1.5, float("nan"), "x"):
        with pytest.raises(CommsError, match="comm_range"):
            comm_range_cells(grid, comm_range=bad)
    with pytest.raises(CommsError, match="comm_range_m"):
        comm_range_cells(grid, comm_range_m=-1)
    with pytest.raises(CommsError, match="not both"):
        comm_range_cells(grid, comm_range=0.1, comm_range_m=3)


def test_disk_boundary_is_inclusive():
    grid = Grid(np.ones((30, 40)), resolution=2.0)
    rc = comm_range_cells(grid, comm_range=0.1)  # 5 cells, from a fraction (rounding absorbed)
    assert in_range((0, 0), (3, 4), rc)  # exactly 5 cells apart
    assert not in_range((0, 0), (3, 4), np.nextafter(5.0, 0) - 1e-6)  # just short of it
    assert not in_range((0, 0), (4, 4), rc)  # 5.66 cells
    assert in_range((0, 0), (0, 0), 1.0) and not in_range((0, 0), (0, 0), 0.0)  # range 0: radios off
    m = in_range_matrix(np.array([(0, 0), (3, 4), (0, 6)]), rc)
    assert m.tolist() == [[False, True, False], [True, False, True], [False, True, False]]


def _own(positions):
    """Each boat's first message: its own cell."""
    return [encode_visits(i, 0, [p]) for i, p in enumerate(positions)]


def test_channel_gating_exactly_at_range():
    pos = [(0, 0), (3, 4)]
    inbox = Channel(2, 5.0, 1).deliver(_own(pos), pos, [True, True])
    assert [m.cells for m in inbox[1]] == [[(0, 0)]] and [m.cells for m in inbox[0]] == [[(3, 4)]]
    inbox = Channel(2, 5.0 - 1e-6, 1).deliver(_own(pos), pos, [True, True])
    assert inbox == [[], []]


def test_channel_counts_messages_bytes_and_deliveries_every_k():
    ch = Channel(2, 100.0, 3)
    assert [t for t in range(1, 10) if ch.due(t)] == [3, 6, 9]
    sent = []
    for seq in range(2):
        msgs = [encode_visits(0, seq, [(0, seq), (0, seq + 1)]), None if seq else encode_visits(1, 0, [(5, 5)])]
        sent.append(msgs)
        inbox = ch.deliver(msgs, [(0, 0), (5, 0)], [True, True])
        assert [m.seq for m in inbox[1]] == [seq] and len(inbox[0]) == (0 if seq else 1)
    assert ch.stats.messages_sent.tolist() == [2, 1]
    assert ch.stats.messages_received.tolist() == [1, 2]
    assert ch.stats.bytes_sent[0] == sum(len(m[0]) for m in sent)
    assert not Channel(2, 100.0, 0).due(10)


def test_channel_disabled_sends_nothing():
    pos = [(0, 0), (0, 0)]
    ch = Channel(2, 0.0, 1)
    assert not ch.enabled
    assert ch.deliver(_own(pos), pos, [True, True]) == [[], []]
    assert ch.stats.messages_sent.sum() == 0


def test_dead_boats_neither_send_nor_receive():
    pos = [(0, 0), (0, 1), (0, 2)]
    ch = Channel(3, 10.0, 1)
    inbox = ch.deliver(_own(pos), pos, [True, False, True])
    assert [m.sender for m in inbox[0]] == [2] and inbox[1] == [] and [m.sender for m in inbox[2]] == [0]
    assert ch.stats.messages_sent.tolist() == [1, 0, 1]


def test_loss_is_seeded_and_per_delivery():
    def run(seed, loss):
        ch = Channel(4, 100.0, 1, loss=loss, rng=np.random.default_rng(seed))
        for t in range(200):
            ch.deliver([encode_visits(i, t, [(i, t)]) for i in range(4)], [(i, 0) for i in range(4)], [True] * 4)
        return ch.stats

    a, b = run(1, 0.3), run(1, 0.3)
    assert a.messages_received.tolist() == b.messages_received.tolist()
    deliveries = 200 * 3  # per receiver
    frac = a.messages_lost.sum() / (4 * deliveries)
    assert 0.25 < frac < 0.35
    assert (a.messages_lost + a.messages_received == deliveries).all()
    assert run(2, 0.3).messages_lost.tolist() != a.messages_lost.tolist()
    full = run(1, 1.0)
    assert full.messages_received.sum() == 0 and full.messages_sent.sum() == 800
    with pytest.raises(CommsError, match="loss"):
        Channel(2, 1.0, 1, loss=1.5, rng=np.random.default_rng(0))
    with pytest.raises(CommsError, match="seeded rng"):
        Channel(2, 1.0, 1, loss=0.5)


@pytest.mark.parametrize("gossip", [False, True])
def test_gossip_relays_beyond_range_own_only_does_not(gossip):
    from asv_sampling.core.mission import BoatMission
    from asv_sampling.core.online import MaximaBrain

    grid = Grid(np.zeros((1, 11)))  # nothing to collect: the boats stay where they start
    pos = [(0, 0), (0, 5), (0, 10)]  # 0 <-> 1 <-> 2, but 0 and 2 are 10 apart
    boats = [BoatMission(grid, MaximaBrain(grid, i, p, grid.navigable), comm_period=1, gossip=gossip)
             for i, p in enumerate(pos)]
    boats[0].start(pos[0])
    ch = Channel(3, 5.0, 1)

    def instant(t):
        inbox = ch.deliver([b.broadcast(t) for b in boats], pos, [True] * 3)
        for b, msgs in zip(boats, inbox, strict=True):
            b.hear_all(msgs)
        return inbox

    first = instant(1)
    assert [m.sender for m in first[1]] == [0] and first[2] == []  # out of 0's range
    relayed = [c for m in instant(2)[2] for c in m.cells]
    assert relayed == ([(0, 0)] if gossip else [])
    for t in range(3, 7):
        instant(t)
    # each boat forwards a cell at most once: the relay dies out instead of echoing forever
    assert ch.stats.messages_sent.tolist() == ([1, 1, 1] if gossip else [1, 0, 0])
