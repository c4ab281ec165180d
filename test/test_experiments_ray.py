"""Sweeps on a Ray cluster (the optional extra, requirements-ray.txt): a local Ray instance started here runs the
same trials as the local process pool, row for row (run_experiments, the fleet-size sweep) and figure for figure
(benchmarks/eval_coordination.py). Those tests skip, saying why, without ray; that ``--ray`` without ray is a
one-line error runs everywhere."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from asv_sampling.cli.run_experiments import main

EVAL_COORDINATION = Path(__file__).resolve().parents[1] / "benchmarks" / "eval_coordination.py"
NO_RAY = "the optional ray extra is not installed: pip install -r requirements-ray.txt (run_experiments --ray)"


@pytest.fixture(scope="module")
def local_ray():
    """The ray module, with a bounded local instance: 2 CPUs, no dashboard; shut down after the module.

    Ray gives its raylet a fixed 30 s to register (ray/_private/node.py), which a machine loaded far beyond its
    cores can miss: a start that timed out is tried again, and after three the test is skipped saying so (Ray's
    start-up is not what it checks)."""
    ray = pytest.importorskip("ray", reason=NO_RAY)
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
    yield ray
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
    assert local_ray.is_initialized()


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


def _eval_coordination(tmp_path, name: str, *extra: str, prelude: str = "") -> tuple[subprocess.CompletedProcess, Path]:
    """The benchmark script as a user runs it (its trial function is then one of ``__main__``, which Ray ships by
    value): 2 boats from the shared start on one held-out mog field, 2 trials, the quick methods."""
    out = tmp_path / f"{name}.json"
    argv = [str(EVAL_COORDINATION), "--families", "mog", "--scenarios", "shared", "--boats", "2",
            "--methods", "policy,coordinated,greedy", "--trials", "2", "--fields", "1", "--field-offset", "5",
            "--workers", "2", "--json", str(out), *extra]
    if prelude:  # run the script after some Python of the test's, in the same interpreter
        argv = ["-c", f"import runpy, sys; {prelude}; sys.argv = {argv!r}; "
                      f"runpy.run_path({str(EVAL_COORDINATION)!r}, run_name='__main__')"]
    proc = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=240,
                          cwd=EVAL_COORDINATION.parents[1])
    return proc, out


@pytest.mark.timeout(300)
def test_the_coordination_evaluation_on_ray_gives_the_figures_of_the_process_pool(tmp_path, local_ray):
    """Issue 20's 40-field evaluation, small: the same trial figures on the instance this test started."""
    pool, pool_json = _eval_coordination(tmp_path, "pool")
    assert pool.returncode == 0, pool.stderr[-3000:]
    address = local_ray.get_runtime_context().gcs_address  # this test's instance, not whatever "auto" finds
    on_ray, ray_json = _eval_coordination(tmp_path, "ray", "--ray", address)
    assert on_ray.returncode == 0, on_ray.stderr[-3000:]
    figures = json.loads(pool_json.read_text())
    assert sorted(figures) == [f"mog|shared|2|{m}" for m in ("coordinated", "greedy", "policy")]
    assert all(len(v) == 2 for v in figures.values())
    assert ray_json.read_text() == pool_json.read_text()
    table = [ln for ln in pool.stdout.splitlines() if ln.startswith("mog ") or "[met]" in ln or "NOT met" in ln]
    assert table and all(ln in on_ray.stdout.splitlines() for ln in table)


@pytest.mark.timeout(120)
def test_ray_without_the_ray_package_is_one_line_error(tmp_path, monkeypatch, capsys):
    """Runs with or without the extra: ``import ray`` is made to fail the way it fails where ray is missing."""
    proc, out = _eval_coordination(tmp_path, "none", "--ray", "local", prelude="sys.modules['ray'] = None")
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "eval_coordination: error: --ray needs the optional ray package: pip install -r requirements-ray.txt" \
        in proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()
    monkeypatch.setitem(sys.modules, "ray", None)
    np.save(tmp_path / "f.npy", np.ones((6, 6)))
    with pytest.raises(SystemExit) as exc:
        main(["compare", "--scoremap", str(tmp_path / "f.npy"), "--robots", "1", "--horizon", "5", "--trials", "1",
              "--methods", "random", "--out", str(tmp_path / "run"), "--no-progress", "--ray", "local"])
    assert exc.value.code == 2
    assert "--ray needs the optional ray package" in capsys.readouterr().err


@pytest.mark.timeout(120)
def test_ray_at_an_address_nobody_answers_is_one_line_error(tmp_path):
    pytest.importorskip("ray", reason=NO_RAY)
    proc, _ = _eval_coordination(tmp_path, "closed", "--ray", "ray://127.0.0.1:1")
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "--ray ray://127.0.0.1:1: cannot connect: nothing answers at 127.0.0.1:1" in proc.stderr
    assert "Traceback" not in proc.stderr
