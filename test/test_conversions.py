"""Grid <-> /scoremap message (exact, validated), OccupancyGrid for RViz, pose/path/cell helpers."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402

from asv_sampling.core.grid import Grid, GridError  # noqa: E402
from asv_sampling.nodes.conversions import (  # noqa: E402
    ScoremapMessageError,
    bytes_msg,
    cell_pose,
    grid_to_msg,
    grid_to_occupancy,
    msg_bytes,
    msg_to_grid,
    path_msg,
    pose_cell,
    pose_stamped,
    sec_to_stamp,
    stamp_to_sec,
)


def grid(geo=(43.25, 5.375)) -> Grid:
    rng = np.random.default_rng(1)
    scores = rng.random((5, 7)) * 1e3 + np.pi * 1e-12  # digits a float32 or int8 would lose
    nav = np.ones((5, 7), dtype=bool)
    nav[2, 3] = False
    return Grid(scores, nav, resolution=2.5, origin=(-10.0, 4.0), geo_origin=geo, source="t")


def test_roundtrip_is_exact_through_serialization():
    g = grid()
    msg = deserialize_message(serialize_message(grid_to_msg(g, version=4)), Float64MultiArray)
    back, version = msg_to_grid(msg)
    assert version == 4
    assert back.scores.tobytes() == g.scores.tobytes()  # bit-exact float64
    assert np.array_equal(back.navigable, g.navigable)
    assert (back.resolution, back.origin, back.geo_origin) == (2.5, (-10.0, 4.0), (43.25, 5.375))
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [("layer", 2, 70), ("rows", 5, 35), ("cols", 7, 7)]
    assert msg.layout.data_offset == 8 and list(msg.data[:8]) == [1, 2.5, -10.0, 4.0, 1, 43.25, 5.375, 4]


def test_no_geo_origin_roundtrips_as_none():
    back, _ = msg_to_grid(grid_to_msg(grid(geo=None)))
    assert back.geo_origin is None


def _mutate(fn):
    msg = grid_to_msg(grid())
    fn(msg)
    return msg


@pytest.mark.parametrize(
    "mutation,needle",
    [
        (lambda m: m.layout.dim.pop(), "must have 3 entries"),
        (lambda m: setattr(m.layout.dim[0], "label", "band"), "labels must be"),
        (lambda m: setattr(m.layout.dim[0], "size", 3), "layer) size must be 2"),
        (lambda m: setattr(m.layout.dim[2], "stride", 6), "strides must be"),
        (lambda m: setattr(m.layout, "data_offset", 0), "data_offset must be 8"),
        (lambda m: setattr(m, "data", m.data[:-1]), "data has 77 values"),
        (lambda m: m.data.__setitem__(0, 2.0), "format_version must be 1"),
        (lambda m: m.data.__setitem__(1, 0.0), "resolution must be a positive"),
        (lambda m: m.data.__setitem__(4, 0.5), "has_geo must be 0 or 1"),
        (lambda m: m.data.__setitem__(5, 123.0), "geo_origin must be"),
        (lambda m: m.data.__setitem__(7, -1.0), "version must be a non-negative integer"),
        (lambda m: m.data.__setitem__(8 + 3, float("nan")), "non-finite"),
        (lambda m: m.data.__setitem__(8 + 3, float("inf")), "non-finite"),
        (lambda m: m.data.__setitem__(8 + 9, -0.5), "must be >= 0"),
        (lambda m: m.data.__setitem__(8 + 35 + 1, 0.5), "navigable layer must hold 0.0/1.0"),
        (lambda m: setattr(m, "data", np.concatenate([np.asarray(m.data)[: 8 + 35], np.zeros(35)])), "no navigable cell"),
    ],
)
def test_bad_messages_are_refused_with_the_reason(mutation, needle):
    msg = _mutate(mutation)
    with pytest.raises(ScoremapMessageError, match=re.escape(needle)) as info:
        msg_to_grid(msg, source="/scoremap")
    assert isinstance(info.value, GridError) and "/scoremap" in str(info.value)


def test_empty_dimension_refused():
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=n, size=0, stride=0) for n in ("layer", "rows", "cols")]
    with pytest.raises(ScoremapMessageError):
        msg_to_grid(msg)


def test_occupancy_for_rviz():
    g = grid()
    occ = grid_to_occupancy(g, sec_to_stamp(12.5))
    assert (occ.info.width, occ.info.height, occ.info.resolution) == (7, 5, 2.5)
    assert (occ.info.origin.position.x, occ.info.origin.position.y) == (-10.0, 4.0)
    assert occ.header.frame_id == "map" and occ.header.stamp.sec == 12
    data = np.array(occ.data).reshape(5, 7)
    assert data[2, 3] == 100  # land is "occupied"
    best = np.unravel_index(np.argmax(g.scores), g.shape)
    assert data[best] == 99 and data[g.navigable].min() >= 0 and data[g.navigable].max() <= 99


def test_cell_pose_and_back():
    g = grid()
    p = cell_pose(g, (1, 2), toward_from=(0, 2))
    assert (p.pose.position.x, p.pose.position.y) == g.cell_center((1, 2)) == (-10.0 + 2.5 * 2.5, 4.0 + 1.5 * 2.5)
    assert p.header.frame_id == "map"
    assert math.isclose(2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w), math.pi / 2)  # facing north
    assert pose_cell(g, p) == (1, 2)
    assert pose_cell(g, pose_stamped(-10.01, 4.0)) is None
    assert pose_cell(g, pose_stamped(float("nan"), 5.0)) is None
    assert pose_cell(g, pose_stamped(-10.0 + 7 * 2.5 - 1e-9, 4.0 + 5 * 2.5 - 1e-9)) == (4, 6)


def test_path_message():
    g = grid()
    cells = [(0, 0), (0, 1), (1, 1)]
    msg = path_msg(g, cells, [sec_to_stamp(t) for t in (1.0, 2.0, 3.5)])
    assert [(q.pose.position.x, q.pose.position.y) for q in msg.poses] == [g.cell_center(c) for c in cells]
    assert [stamp_to_sec(q.header.stamp) for q in msg.poses] == [1.0, 2.0, 3.5]
    assert msg.header.frame_id == "map" and stamp_to_sec(msg.header.stamp) == 3.5


def test_stamps_and_bytes():
    for t in (0.0, 1.5, 1e9 + 0.123456789, 2.9999999999):
        assert abs(stamp_to_sec(sec_to_stamp(t)) - t) < 1e-6
        assert sec_to_stamp(t).nanosec < 1_000_000_000
    data = bytes(range(256))
    assert msg_bytes(bytes_msg(data)) == data
