"""run_experiments on a Ray cluster (the optional extra, requirements-ray.txt): a local Ray instance started
here runs the same trials as the local process pool, row for row. Skipped, saying why, without ray."""

from __future__ import annotations

import json

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="the optional ray extra is not installed: "
                                        "pip install -r requirements-ray.txt (run_experiments --ray)")

from asv_sampling.cli.run_experiments import main  # noqa: E402


@pytest.fixture(scope="module")
def local_ray():
    """A bounded local instance: 2 CPUs, no dashboard; shut down after the module.

    Ray gives its raylet a fixed 30 s to register (ray/_private/node.py), which a machine loaded far beyond its
    cores can miss: a start that timed out is tried again, and after three the test is skipped saying so (Ray's
    start-up is not what it checks)."""
    for _ in range(3):
        try:
            ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
            break
        except Exception as exc:  # ray raises a bare Exception for a startup timeout
            ray.shutdown()
            if "timed out during startup" not in str(exc):
                raise
    else:
        pytest.skip("a local Ray instance did not start within Ray's fixed 30 s, three times (machine overloaded)")
    yield
    ray.shutdown()


def _run(tmp_path, name: str, *extra: str) -> dict:
    field = tmp_path / "f.npy"
    if not field.exists():
        r, c = np.mgrid[0:14, 0:12].astype(float)
        np.save(field, 3.0 * np.exp(-((r - 3) ** 2 + (c - 8) ** 2) / 6.0) + np.exp(-((r - 10) ** 2 + (c - 3) ** 2) / 4))
    out = tmp_path / name
    rc = main(["compare", "--scoremap", str(field), "--robots", "2", "--horizon", "15", "--trials", "2",
               "--seed", "5", "--methods", "policy,coordinated,random", "--start", "random", "--out", str(out),
               "--no-progress", *extra])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    for k in ("wall_time_s", "workers", "ray", "args", "figures"):  # figures: paths under each run's own folder
        summary.pop(k)
    return summary


@pytest.mark.timeout(600)
def test_trials_on_a_local_ray_instance_are_those_of_the_process_pool(tmp_path, local_ray):
    pool = _run(tmp_path, "pool", "--workers", "2")
    on_ray = _run(tmp_path, "ray", "--ray", "auto")  # the instance this test started
    assert json.dumps(on_ray, sort_keys=True) == json.dumps(pool, sort_keys=True)
    assert (tmp_path / "ray" / "trials.csv").read_text() == (tmp_path / "pool" / "trials.csv").read_text()
    assert ray.is_initialized()


@pytest.mark.timeout(300)
def test_a_fleet_size_sweep_on_ray_is_that_of_the_process_pool(tmp_path, local_ray):
    """The sweep that outgrows one machine (issue 20): the same table and knee on Ray as on the local pool."""
    r, c = np.mgrid[0:12, 0:12].astype(float)
    np.save(tmp_path / "f.npy", np.exp(-((r - 3) ** 2 + (c - 9) ** 2) / 5.0) + np.exp(-((r - 9) ** 2 + (c - 2) ** 2) / 4))
    got = {}
    for name, extra in (("pool", ["--workers", "2"]), ("ray", ["--ray", "auto"])):
        rc = main(["fleet-size", "--scoremap", str(tmp_path / "f.npy"), "--fleet-sizes", "1-3", "--trials", "2",
                   "--horizon", "12", "--start", "6,6", "--out", str(tmp_path / name), "--no-progress", *extra])
        assert rc == 0
        got[name] = json.loads((tmp_path / name / "fleet_size.json").read_text())["fields"]
        assert (tmp_path / name / "trials.csv").exists()
    assert json.dumps(got["ray"], sort_keys=True) == json.dumps(got["pool"], sort_keys=True)
    assert (tmp_path / "ray" / "trials.csv").read_text() == (tmp_path / "pool" / "trials.csv").read_text()
