"""Shared fixtures. ROS tests get their own DDS domain so parallel runs never hear each other."""

from __future__ import annotations

import os

import pytest


@pytest.fixture
def ros_domain_id(request):
    """This test's ROS_DOMAIN_ID: disjoint between xdist workers and between suites.

    Layout: a suite owns the 40 ids [base, base + 40), base = ASV_TEST_DOMAIN_BASE (default 40), so concurrent
    suites (developers' helpers, CI) pick disjoint ranges by picking bases 40 apart (base + 39 <= 232, the
    largest id Fast DDS maps to valid ports).

    - base + 0 .. base + 38: one block per xdist worker. With n workers (PYTEST_XDIST_WORKER_COUNT; 1 without
      xdist) worker gwK owns the 39 // n ids [base + K * b, base + (K + 1) * b), b = 39 // n; the test takes the
      id at sha1(test id) % b in its worker's block. Two tests that run at the same time are on different workers,
      so they never share a domain; consecutive tests of one worker are spread over its block, away from
      a previous test's stragglers.
    - base + 39: in-process contexts that make no graph traffic (``rosharness.private_domain_id``).

    The id is leased machine-wide for the test (``rosharness.DomainLease``): when another suite on this machine
    (same base) holds it, the test takes the next free id of its block.
    """
    from rosharness import DomainLease, worker_block, worker_domain_id

    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    n_workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    lease = DomainLease(worker_domain_id(request.node.nodeid, worker, n_workers), worker_block(worker, n_workers))
    yield lease.domain_id
    lease.release()


@pytest.fixture
def ros_env(tmp_path, ros_domain_id):
    """Environment for ROS child processes of one test."""
    from asv_sampling.procs import ros_env as make_env

    return make_env(domain_id=ros_domain_id, log_dir=tmp_path / "ros_log")
