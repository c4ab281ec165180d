"""What ``ros2 param`` shows and resolves: declared ranges on bounded parameters, per-boat values winning over the
shipped shared params files (the README's ``ros2 run`` line)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time

import pytest
import rclpy
from rosharness import call_idempotent

from asv_sampling.nodes.params import (
    INT_MAX,
    ParamSpec,
    declare_specs,
    in_range,
    non_negative_int,
    positive,
    positive_int,
)
from asv_sampling.paths import share_path


def _private_context(args: list[str]) -> rclpy.Context:
    ctx = rclpy.Context()
    domain = int(os.environ.get("ASV_TEST_DOMAIN_BASE", "40")) + 38
    rclpy.init(context=ctx, args=["x", "--ros-args", *args], domain_id=domain)
    return ctx


@pytest.mark.parametrize("order", ["p_first", "file_first"])
def test_boat_index_from_the_command_line_wins_over_the_shipped_planner_yaml(order: str) -> None:
    """README: ``-p boat_index:=1 --params-file <share>/config/planner.yaml`` must run boat 1, in either order."""
    from asv_sampling.nodes.planner import SPECS

    shipped = str(share_path("config", "planner.yaml"))
    p, f = ["-p", "boat_index:=1"], ["--params-file", shipped]
    ctx = _private_context([*p, *f] if order == "p_first" else [*f, *p])
    try:
        node = rclpy.create_node("planner", context=ctx, namespace="/boat1")
        values = declare_specs(node, SPECS)
        assert values["boat_index"] == 1
        assert values["horizon"] == 100  # the file's other values still apply
        node.destroy_node()
    finally:
        ctx.try_shutdown()


def test_bounded_validators_declare_their_ranges() -> None:
    ctx = _private_context([])
    specs = (
        ParamSpec("rate", 2.0, "r", positive),
        ParamSpec("p", 0.1, "p", in_range(0.0, 1.0)),
        ParamSpec("n", 3, "n", positive_int),
        ParamSpec("k", 5, "k", non_negative_int, bounds=(0, 9)),
        ParamSpec("idx", -1, "i", None, bounds=(-1, 40)),
        ParamSpec("name", "a", "no range"),
    )
    try:
        node = rclpy.create_node("ranges", context=ctx)
        declare_specs(node, specs)
        d = {s.name: node.describe_parameter(s.name) for s in specs}
        assert (d["rate"].floating_point_range[0].from_value, d["rate"].floating_point_range[0].to_value) == (
            0.0, math.inf)
        assert (d["p"].floating_point_range[0].from_value, d["p"].floating_point_range[0].to_value) == (0.0, 1.0)
        assert (d["n"].integer_range[0].from_value, d["n"].integer_range[0].to_value) == (1, INT_MAX)
        assert (d["k"].integer_range[0].from_value, d["k"].integer_range[0].to_value) == (0, 9)
        assert (d["idx"].integer_range[0].from_value, d["idx"].integer_range[0].to_value) == (-1, 40)
        assert not d["name"].integer_range and not d["name"].floating_point_range
        # the validator still judges what a closed range cannot say (> 0)
        assert not node.set_parameters([rclpy.Parameter("rate", value=0.0)])[0].successful
        assert not node.set_parameters([rclpy.Parameter("p", value=1.5)])[0].successful
        node.destroy_node()
    finally:
        ctx.try_shutdown()


@pytest.mark.timeout(90)
def test_a_running_node_describes_its_ranges_over_the_graph(ros_env, monkeypatch) -> None:
    """What ``ros2 param describe /sim_clock time_scale`` asks: the node's describe_parameters service."""
    from rcl_interfaces.srv import DescribeParameters
    from rclpy.executors import SingleThreadedExecutor

    proc = subprocess.Popen([sys.executable, "-m", "asv_sampling.nodes.sim_clock"], env=ros_env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR", "HOME"):
        monkeypatch.setenv(k, ros_env[k])
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx)
    node = rclpy.create_node("describer", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        cli = node.create_client(DescribeParameters, "/sim_clock/describe_parameters")
        end = time.monotonic() + 60
        while not cli.service_is_ready():
            assert proc.poll() is None and time.monotonic() < end, proc.stderr.read() if proc.poll() else "timeout"
            ex.spin_once(timeout_sec=0.1)
        fut = call_idempotent(ex, cli, DescribeParameters.Request(names=["time_scale", "wait_for_subscribers"]),
                              end, "/sim_clock/describe_parameters")
        scale, wait = fut.result().descriptors
        assert scale.floating_point_range[0].from_value == 0.0 and scale.floating_point_range[0].to_value == math.inf
        assert wait.integer_range[0].from_value == 0 and wait.integer_range[0].to_value == INT_MAX
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        proc.send_signal(2)
        proc.wait(30)
