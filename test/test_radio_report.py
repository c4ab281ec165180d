"""What the comms emulator shows of its radio (nodes/radio_report.py): /comms/stats content, trails, markers.
Built from a RadioModel on a simulated clock; no ROS graph."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

from asv_sampling.core.comms import encode_visits  # noqa: E402
from asv_sampling.core.radio import COUNTERS, RadioModel, RadioSettings  # noqa: E402
from asv_sampling.nodes.radio_report import FORGOTTEN, PALETTE, extend_trail, fleet_markers, radio_stats  # noqa: E402


def radio() -> RadioModel:
    r = RadioModel(["boat0", "boat1", "boat2"], RadioSettings(range=10.0, silence_timeout=5.0),
                   np.random.default_rng(0))
    r.update_position("boat0", (0.0, 0.0), 0.0)
    r.update_position("boat1", (3.0, 4.0), 0.0)  # 5 m away: in range
    r.submit("boat0", encode_visits(0, 0, [(1, 1), (1, 2)]), 1.0)
    r.due(1.0)
    return r


def test_stats_sum_the_counters_and_list_who_is_heard():
    r = radio()
    st = radio_stats(r, ["boat0", "boat1", "boat2"], 1.0)
    assert set(st) == {"boats", "totals", "alive", "positions", "range_m", "time"}
    assert set(st["totals"]) == set(COUNTERS)
    assert st["totals"]["sent_messages"] == 1 and st["totals"]["received_messages"] == 1
    assert st["totals"]["received_bytes"] == st["boats"]["boat0"]["sent_bytes"] > 0
    assert st["alive"] == ["boat0", "boat1"] and st["positions"] == {"boat0": [0.0, 0.0], "boat1": [3.0, 4.0]}
    assert (st["range_m"], st["time"]) == (10.0, 1.0)
    assert radio_stats(r, ["boat0", "boat1", "boat2"], 5.5)["alive"] == ["boat0"]  # boat1 silent > 5 s


def test_a_trail_grows_by_steps_and_keeps_its_length():
    trail: list[tuple[float, float]] = []
    for x in (0.0, 0.1, 0.2, 0.3, 1.0, 2.0, 3.0):
        extend_trail(trail, (x, 0.0), 3)
    assert trail == [(1.0, 0.0), (2.0, 0.0), (3.0, 0.0)]  # 0.1 and 0.2 within 0.25 m of 0.0; then capped at 3


def test_markers_grey_a_forgotten_boat_and_delete_its_disk():
    r = radio()
    trails = {"boat0": [(0.0, 0.0)], "boat1": [(3.0, 4.0)], "boat2": []}  # boat2: never heard, no marker
    out = fleet_markers(r, trails, 5.5, Time(sec=5), 2.0)
    by = {(m.ns, m.id): m for m in out.markers}
    assert set(by) == {("boats", 0), ("paths", 0), ("comm", 0), ("boats", 1), ("paths", 1), ("comm", 1)}
    boat0, boat1 = by[("boats", 0)], by[("boats", 1)]
    assert (boat0.color.r, boat0.color.g, boat0.color.b) == pytest.approx(PALETTE[0])
    assert (boat1.color.r, boat1.color.g, boat1.color.b) == pytest.approx(FORGOTTEN)  # silent > 5 s
    assert boat0.scale.x == pytest.approx(1.6) and boat0.text == "boat0" and boat0.header.frame_id == "map"
    assert by[("comm", 0)].type == Marker.CYLINDER and by[("comm", 0)].scale.x == 20.0  # disk of the range
    assert by[("comm", 1)].action == Marker.DELETE
    assert [(p.x, p.y) for p in by[("paths", 1)].points] == [(3.0, 4.0)]
    assert fleet_markers(r, trails, 5.5, Time(sec=5), None).markers[0].scale.x == 2.0  # no map yet
