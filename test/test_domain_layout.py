"""The DDS domain layout of the ROS tests (conftest's ros_domain_id): workers never share an id, all ids valid."""

from __future__ import annotations

import pytest

pytest.importorskip("rclpy")  # rosharness is the ROS tests' helper module

from rosharness import DOMAIN_SPAN, MAX_DOMAIN_ID, private_domain_id, worker_domain_id  # noqa: E402

TESTS = [f"test/test_x.py::test_{i}" for i in range(200)]


@pytest.mark.parametrize("n_workers", [1, 2, 3, 4, 8, 16, 39])
def test_workers_get_disjoint_blocks_inside_the_suite_span(monkeypatch, n_workers: int) -> None:
    monkeypatch.setenv("ASV_TEST_DOMAIN_BASE", "80")
    used = [{worker_domain_id(t, f"gw{k}", n_workers) for t in TESTS} for k in range(n_workers)]
    for k, ids in enumerate(used):
        assert all(80 <= i < 80 + DOMAIN_SPAN - 1 for i in ids), (k, ids)
        for other in used[k + 1:]:
            assert not ids & other
    assert private_domain_id() == 80 + DOMAIN_SPAN - 1 and not any(private_domain_id() in ids for ids in used)
    if n_workers <= 4:
        assert all(len(ids) > 1 for ids in used)  # a worker's consecutive tests are spread over its block


def test_bad_layouts_are_refused_clearly(monkeypatch) -> None:
    monkeypatch.setenv("ASV_TEST_DOMAIN_BASE", str(MAX_DOMAIN_ID - DOMAIN_SPAN + 1))
    assert private_domain_id() == MAX_DOMAIN_ID
    monkeypatch.setenv("ASV_TEST_DOMAIN_BASE", str(MAX_DOMAIN_ID - DOMAIN_SPAN + 2))
    with pytest.raises(ValueError, match="valid ROS domain id"):
        private_domain_id()
    monkeypatch.setenv("ASV_TEST_DOMAIN_BASE", "0")
    with pytest.raises(ValueError, match="40 xdist workers do not fit"):
        worker_domain_id(TESTS[0], "gw0", 40)


def test_a_domain_held_by_another_process_is_not_taken(tmp_path) -> None:
    """Two suites with one base on one machine: an id locked by another process (here a child holding the lease
    of the preferred id) makes the test take the next free id of its block; released, it is free again."""
    import subprocess
    import sys

    from rosharness import LEASE_DIR, DomainLease

    ids = range(1000, 1003)  # beyond every valid domain id: the lease only names lock files, and no test holds these
    LEASE_DIR.mkdir(parents=True, exist_ok=True)
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys\n"
         f"fd = os.open({str(LEASE_DIR / '1000.lock')!r}, os.O_RDWR | os.O_CREAT, 0o666)\n"
         "fcntl.flock(fd, fcntl.LOCK_EX)\nprint('held', flush=True)\nsys.stdin.read()\n"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        a = DomainLease(1000, ids, timeout=10.0)
        b = DomainLease(1000, ids, timeout=10.0)
        assert (a.domain_id, b.domain_id) == (1001, 1002)  # the ids after the preferred one, in order
        with pytest.raises(TimeoutError, match="held by other tests"):
            DomainLease(1000, ids, timeout=0.5)  # all three held
        a.release()
        c = DomainLease(1000, ids, timeout=10.0)
        assert c.domain_id == a.domain_id  # freed by the release
        c.release()
        b.release()
    finally:
        holder.stdin.close()
        holder.wait(10)
    d = DomainLease(1000, ids, timeout=10.0)  # the holder is gone: its lock with it
    assert d.domain_id == 1000
    d.release()
