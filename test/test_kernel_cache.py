"""numba's on-disk cache of the planners' kernels (core/kernel_cache.py, the warm_cache step of setup_venv.sh
and fleet_mission): the stamp follows what numba keys its cache on, and after the warm-up a fresh process runs
every online method without compiling anything."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from asv_sampling.core import kernel_cache

ROOT = Path(__file__).resolve().parent.parent


def test_the_stamp_follows_what_numba_keys_its_cache_on(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    core = tmp_path / "core"
    (core / "sub").mkdir(parents=True)
    mod = core / "sub" / "kernels.py"
    mod.write_text("x = 1\n")
    key = kernel_cache.cache_key(core)
    assert kernel_cache.cache_key(core) == key and not kernel_cache.is_warm(None, core)
    stamp = kernel_cache.stamp_path(core)
    assert stamp == core / "__pycache__" / kernel_cache.STAMP_NAME  # in-tree, beside numba's own index files
    stamp.parent.mkdir()
    coordinated = [("coordinated", None)]
    stamp.write_text(json.dumps({"key": key, "full": False, "warmed": sorted(kernel_cache._job_ids(coordinated))}))
    assert kernel_cache.is_warm(coordinated, core) and not kernel_cache.is_warm(None, core)  # one method only
    assert not kernel_cache.is_warm([("lookahead", None)], core)
    heading = kernel_cache.theta_id(ROOT / "config" / "theta_heading3.yaml")
    assert heading != kernel_cache.theta_id(None) and kernel_cache.theta_id(tmp_path / "none.yaml").startswith("unr")
    stamp.write_text(json.dumps({"key": key, "full": True, "warmed": []}))
    assert kernel_cache.is_warm(None, core)
    st = mod.stat()
    os.utime(mod, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))  # numba recompiles on a new mtime
    assert kernel_cache.cache_key(core) != key and not kernel_cache.is_warm(None, core)
    stamp.write_text(json.dumps({"key": kernel_cache.cache_key(core), "full": True}))
    mod.write_text("x = 22\n")
    os.utime(mod, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))  # same mtime, another size
    assert not kernel_cache.is_warm(None, core)
    stamp.write_text("not json")
    assert not kernel_cache.is_warm(None, core)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "nc"))  # another cache folder: its own stamp and key
    assert kernel_cache.stamp_path(core) == tmp_path / "nc" / kernel_cache.STAMP_NAME


CHECK_NO_COMPILE = """
import json, sys
import numpy as np
from numba.core.registry import CPUDispatcher
from asv_sampling.core.brains import ONLINE
from asv_sampling.core.grid import Grid
from asv_sampling.core.mission import warm_up
from asv_sampling.core.policy import load_theta
from asv_sampling.core.team import simulate_team
grid = Grid(np.random.default_rng(5).random((17, 13)), resolution=2.0)  # not the warm-up's field
policy = load_theta()
warm_up(policy)  # what the planner node runs at configure
for method in ONLINE:
    simulate_team(grid, method, 3, 12, "random", seed=9, comm_range=0.3, comm_period=3, policy=policy)
hits, misses = 0, []
for name, mod in list(sys.modules.items()):
    if name.startswith("asv_sampling.core"):
        for fname, f in vars(mod).items():
            if isinstance(f, CPUDispatcher):
                hits += sum(f.stats.cache_hits.values())
                misses += [f"{name}.{fname}"] * sum(f.stats.cache_misses.values())
print(json.dumps({"hits": hits, "misses": sorted(set(misses))}))
"""


@pytest.mark.timeout(400)
def test_after_the_warm_up_a_fresh_process_compiles_nothing(tmp_path):
    """In an empty cache folder (NUMBA_CACHE_DIR), so that only the warm-up can have filled it."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba_cache")}
    cli = [sys.executable, "-m", "asv_sampling.cli.warm_cache"]
    assert subprocess.run([*cli, "--check"], env=env, timeout=60).returncode == 1
    r = subprocess.run([*cli, "--quiet"], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "the planners' kernels are cached" in r.stdout, r.stdout + r.stderr
    assert subprocess.run([*cli, "--check"], env=env, timeout=60).returncode == 0
    again = subprocess.run([*cli, "--quiet"], env=env, capture_output=True, text=True, timeout=60)
    assert again.returncode == 0 and again.stdout == "" and again.stderr == ""  # up to date: silent
    r = subprocess.run([sys.executable, "-c", CHECK_NO_COMPILE], env=env, capture_output=True, text=True,
                       timeout=200)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["misses"] == [] and out["hits"] >= 8, out
