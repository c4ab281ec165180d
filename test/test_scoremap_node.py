"""scoremap_publisher over real DDS, and the shared validated-parameter helpers (nodes/params.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from nav_msgs.msg import OccupancyGrid  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosharness import ThreadedProbe, check_shipped_params, private_domain_id  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from asv_sampling.core.geodesy import parse_xy  # noqa: E402
from asv_sampling.core.grid import GridError  # noqa: E402
from asv_sampling.core.scoremaps import load_scoremap  # noqa: E402
from asv_sampling.nodes.conversions import msg_to_grid  # noqa: E402
from asv_sampling.nodes.params import (  # noqa: E402
    ParamError,
    ParamSpec,
    declare_specs,
    declare_validated,
    help_text,
    in_range,
    one_of,
    positive,
    positive_int,
    wants_help,
)
from asv_sampling.nodes.scoremap_publisher import default_scoremap_path, parse_options  # noqa: E402
from asv_sampling.procs import spawn_module, stop_process  # noqa: E402

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
MODULE = "asv_sampling.nodes.scoremap_publisher"


# --- params.py (in-process, no graph traffic) ---------------------------------------------------------------
@pytest.fixture
def ctx(monkeypatch, tmp_path):
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "log"))
    contexts: list = []

    def make(args=None):
        c = rclpy.Context()
        rclpy.init(context=c, args=args, domain_id=private_domain_id())
        contexts.append(c)
        return c

    yield make
    for c in contexts:
        c.try_shutdown()


def test_declare_validated_refuses_bad_values_and_keeps_old(ctx):
    node = rclpy.create_node("p", context=ctx())
    seen: list = []
    assert declare_validated(node, "radius", 2.0, "metres", positive, on_change=lambda n, v: seen.append((n, v))) == 2.0
    assert node.describe_parameter("radius").description == "metres"
    res = node.set_parameters([Parameter("radius", value=-1.0)])[0]
    assert not res.successful and "radius out of range Min: 0.0" in res.reason  # the declared range
    res = node.set_parameters([Parameter("radius", value=0.0)])[0]  # in the range, refused by the validator
    assert not res.successful and "radius" in res.reason and "> 0" in res.reason
    assert node.get_parameter("radius").value == 2.0 and seen == []
    assert node.set_parameters([Parameter("radius", value=3.5)])[0].successful
    assert node.get_parameter("radius").value == 3.5 and seen == [("radius", 3.5)]
    node.destroy_node()


def test_bad_override_at_start_is_a_param_error(ctx):
    node = rclpy.create_node("p", context=ctx(["x", "--ros-args", "-p", "mode:=fast", "-p", "k:=1.5"]))
    with pytest.raises(ParamError, match="parameter 'mode' = 'fast': must be one of 'a', 'b'"):
        declare_validated(node, "mode", "a", "mode", one_of("a", "b"))
    with pytest.raises(ParamError, match="'k' must be of type int"):
        declare_specs(node, [ParamSpec("k", 3, "count", positive_int)])
    node.destroy_node()


def test_validators_and_help():
    assert positive(1) is None and positive(0.0) and positive(float("nan")) and positive(True)
    assert in_range(0, 1)(0.5) is None and in_range(0, 1)(2)
    assert positive_int(3) is None and positive_int(0) and positive_int(2.0)
    assert wants_help(["prog", "--help"]) and not wants_help(["prog", "--ros-args", "-p", "--help"])
    text = help_text("x", "does x", [ParamSpec("k", 3, "count")])
    assert "k (3): count" in text
    assert parse_xy("1, 2.5", "o") == (1.0, 2.5) and parse_xy("", "o") is None
    with pytest.raises(ValueError, match="two numbers"):
        parse_xy("1", "origin")
    assert parse_options("{normalize: true}") == {"normalize": True}
    with pytest.raises(ValueError, match="mapping"):
        parse_options("[1, 2]")


def test_load_grid_applies_expression_options_and_overrides():
    from asv_sampling.nodes.scoremap_publisher import SPECS, load_grid
    from asv_sampling.paths import share_path

    path = str(share_path("config", "fields", "reef_rgb.png"))
    values = {s.name: s.default for s in SPECS}
    values.update(scoremap_file=path, expression="g - r", loader_options="{clip_negative: true}",
                  resolution=2.0, origin="1, 2", geo_origin="10.5, -3")
    grid = load_grid(values)
    expected = load_scoremap(path, expression="g - r", clip_negative=True)
    assert np.array_equal(grid.scores, expected.scores)
    assert (grid.resolution, grid.origin, grid.geo_origin) == (2.0, (1.0, 2.0), (10.5, -3.0))
    with pytest.raises(GridError, match="no_such"):
        load_grid({**values, "loader_options": "{no_such: 1}"})


def test_help_does_not_start_ros():
    out = subprocess.run([sys.executable, "-m", MODULE, "--help"], capture_output=True, text=True, timeout=30,
                         env={**os.environ, "ROS_DOMAIN_ID": "999"})  # an invalid domain would fail rclpy.init
    assert out.returncode == 0 and "scoremap_file" in out.stdout and "loader_options" in out.stdout


# --- the node over DDS ---------------------------------------------------------------------------------------
def write_npz(path: Path, scores: np.ndarray, **extra) -> None:
    tmp = path.with_name("tmp_" + path.name)
    np.savez(tmp, scores=scores, **extra)
    os.replace(tmp, path)  # atomic, as an editor or a survey pipeline would


class Listener(ThreadedProbe):
    """A late-joining subscriber to /scoremap and /scoremap/occupancy, spun on its own thread."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id, "scoremap_listener")
        self.maps: list = []
        self.occ: list[OccupancyGrid] = []
        self.node.create_subscription(Float64MultiArray, "/scoremap", self._on_map, LATCHED)
        self.node.create_subscription(OccupancyGrid, "/scoremap/occupancy", self._on_occ, LATCHED)
        self.params = AsyncParameterClient(self.node, "/scoremap_publisher")
        self.start_spinning()

    def _on_map(self, msg) -> None:
        with self.lock:
            self.maps.append(msg_to_grid(msg))

    def _on_occ(self, msg) -> None:
        with self.lock:
            self.occ.append(msg)

    def timeout_detail(self) -> str:
        return f"; versions {[v for _, v in self.maps]}"

    def set(self, name: str, value) -> object:
        assert self.params.wait_for_services(timeout_sec=20.0)
        fut = self.params.set_parameters([Parameter(name, value=value)])
        self.wait(fut.done, 10, f"set {name}")
        return fut.result().results[0]

@pytest.fixture
def listener(ros_env, ros_domain_id, monkeypatch):
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR", "RMW_IMPLEMENTATION", "HOME"):
        monkeypatch.setenv(key, ros_env[key])
    made: list[Listener] = []

    def make() -> Listener:
        made.append(Listener(ros_domain_id))
        return made[-1]

    yield make
    for x in made:
        x.close()


def start(ros_env, tmp_path: Path, *params: str) -> tuple[subprocess.Popen, Path]:
    log = tmp_path / "publisher.log"
    args = ["--ros-args"] + [a for p in params for a in ("-p", p)]
    proc = spawn_module(MODULE, args, env=ros_env, stdout=open(log, "wb"), stderr=subprocess.STDOUT)  # noqa: SIM115
    return proc, log


def wait_log(proc, log: Path, needle: str, timeout: float = 15.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if needle in log.read_text(errors="replace"):
            return
        assert proc.poll() is None, log.read_text()
        time.sleep(0.02)
    raise AssertionError(f"{needle!r} not in log:\n{log.read_text()}")


@pytest.mark.timeout(90)
def test_scoremap_reaches_late_subscriber_exactly_and_follows_the_file(tmp_path, ros_env, listener):
    path = tmp_path / "field.npz"
    rng = np.random.default_rng(0)
    scores = rng.random((9, 13)) * 7.0 + 1e-13
    nav = np.ones((9, 13), dtype=bool)
    nav[0, :4] = False
    write_npz(path, scores, navigable=nav, resolution=np.float64(3.0), origin=np.array([-4.0, 8.0]),
              geo_origin=np.array([59.9, 10.7]))
    proc, log = start(ros_env, tmp_path, f"scoremap_file:={path}", "poll_period:=0.1")
    try:
        wait_log(proc, log, "published scoremap v1")  # published before anyone listens: latched
        sub = listener()
        sub.wait(lambda: len(sub.maps) == 1 and len(sub.occ) == 1, 20, "the latched scoremap")
        grid, version = sub.maps[0]
        expected = load_scoremap(path)
        assert version == 1
        assert grid.scores.tobytes() == expected.scores.tobytes()  # full float64, bit for bit
        assert np.array_equal(grid.navigable, nav) and grid.shape == (9, 13)
        assert (grid.resolution, grid.origin, grid.geo_origin) == (3.0, (-4.0, 8.0), (59.9, 10.7))
        assert (sub.occ[0].info.width, sub.occ[0].info.height, sub.occ[0].info.resolution) == (13, 9, 3.0)

        # the file changes: republished
        write_npz(path, scores[::-1].copy(), navigable=nav, resolution=np.float64(3.0))
        sub.wait(lambda: len(sub.maps) == 2, 15, "the republished map")
        grid2, v2 = sub.maps[1]
        assert v2 == 2 and np.array_equal(grid2.scores, load_scoremap(path).scores)

        # a bad new file is refused; the last good map stays (a new late subscriber still gets v2)
        bad = scores.copy()
        bad[3, 3] = np.nan
        write_npz(path, bad)
        wait_log(proc, log, "refused, keeping the last good map")
        assert "non-finite" in log.read_text()
        late = listener()
        late.wait(lambda: len(late.maps) == 1, 20, "the latched map")
        assert late.maps[0][1] == 2 and len(sub.maps) == 2

        write_npz(path, scores, navigable=nav, resolution=np.float64(3.0))  # good again: v3 from the file
        sub.wait(lambda: len(sub.maps) == 3, 15, "v3")

        # parameters: a bad value is refused with the reason, a good one republishes
        res = late.set("resolution", -1.0)
        assert not res.successful and "resolution out of range Min: 0.0" in res.reason
        res = late.set("scoremap_file", str(tmp_path / "missing.npz"))
        assert not res.successful and "missing.npz" in res.reason
        res = late.set("loader_options", "{no_such_option: 1}")
        assert not res.successful and "no_such_option" in res.reason
        res = late.set("resolution", 0.5)
        assert res.successful, res.reason
        sub.wait(lambda: len(sub.maps) == 4, 15, "the map with the new resolution")
        assert sub.maps[3][0].resolution == 0.5 and sub.maps[3][1] == 4
        assert np.array_equal(sub.maps[3][0].scores, sub.maps[2][0].scores)
    finally:
        assert stop_process(proc) == 0, log.read_text()


@pytest.mark.timeout(60)
def test_default_field_and_bad_file_at_start(tmp_path, ros_env, listener):
    garbage = tmp_path / "junk.npz"
    garbage.write_bytes(b"not a zip")
    out = subprocess.run([sys.executable, "-m", MODULE, "--ros-args", "-p", f"scoremap_file:={garbage}"],
                         env=ros_env, capture_output=True, text=True, timeout=30)
    assert out.returncode == 2 and str(garbage) in out.stderr and "Traceback" not in out.stderr
    proc, log = start(ros_env, tmp_path)
    try:
        sub = listener()
        sub.wait(lambda: len(sub.maps) == 1, 20, "the default map")
        expected = load_scoremap(default_scoremap_path())
        grid, _ = sub.maps[0]
        assert grid.scores.tobytes() == expected.scores.tobytes() and grid.geo_origin == expected.geo_origin
    finally:
        assert stop_process(proc) == 0, log.read_text()


def test_shipped_params_file_matches_the_declared_defaults(monkeypatch, tmp_path):
    from asv_sampling.nodes.scoremap_publisher import SPECS

    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "log"))
    check_shipped_params(tmp_path, "scoremap_publisher.yaml", "scoremap_publisher", SPECS, "scoremap_publisher",
                         ("poll_period", 2.5))
