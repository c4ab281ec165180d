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
