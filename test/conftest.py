"""Shared fixtures. ROS tests get their own DDS domain so parallel runs never hear each other."""

from __future__ import annotations

import hashlib
import os

import pytest


@pytest.fixture
def ros_domain_id(request) -> int:
    """A ROS_DOMAIN_ID unique per test name within [base, base + 40): 20 ids per xdist worker.

    ASV_TEST_DOMAIN_BASE lets concurrent suites (developers' helpers, CI) pick disjoint ranges.
    """
    base = int(os.environ.get("ASV_TEST_DOMAIN_BASE", "40"))
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0").lstrip("gw") or "0"
    digest = hashlib.sha1(request.node.nodeid.encode()).digest()
    return base + (int(worker) % 2) * 20 + digest[0] % 20


@pytest.fixture
def ros_env(tmp_path, ros_domain_id):
    """Environment for ROS child processes of one test."""
    from asv_sampling.procs import ros_env as make_env

    return make_env(domain_id=ros_domain_id, log_dir=tmp_path / "ros_log")
