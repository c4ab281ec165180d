"""numba's on-disk cache of the planners' kernels, filled once so that no mission waits for a compiler.

Why: every ``@njit(cache=True)`` kernel (features, policy, lookahead, training) is compiled on its first call
and then loaded from the cache beside its module (``core/__pycache__/*.nbi``, ``*.nbc``; ``NUMBA_CACHE_DIR``
when set) in milliseconds. On a fresh clone the first mission's three planners each compiled the same kernels
at once on two cores (~30 s of silence before "graph ready"). :func:`warm` runs every online method on a tiny
field in one process, so that everything a planner or ``simulate_team`` calls is compiled once and cached
(training's parallel kernels are left to ``train_policy``'s first run: ~1 minute more that no mission needs);
:func:`is_warm` answers without importing numba, from a stamp of what numba keys its cache on (the modules'
modification times and sizes, the numba and Python versions, the CPU), so a second ``scripts/setup_venv.sh``
or mission skips it in milliseconds.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
import time
from importlib import metadata
from pathlib import Path

CORE = Path(__file__).resolve().parent
STAMP_NAME = "asv_kernel_cache.json"


def _cpu() -> str:
    """The CPU model (numba's cache index is per CPU): /proc/cpuinfo's model name, else the platform's."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cache_key(core: Path = CORE) -> str:
    """What the cached kernels depend on: every module's mtime and size under ``core``, numba/llvmlite/Python,
    the CPU and ``NUMBA_CACHE_DIR``."""
    files = sorted(p for p in core.rglob("*.py") if "__pycache__" not in p.parts)
    doc = {
        "numba": metadata.version("numba"), "llvmlite": metadata.version("llvmlite"),
        "python": sys.version, "cpu": _cpu(), "machine": platform.machine(),
        "cache_dir": os.environ.get("NUMBA_CACHE_DIR", ""),
        "files": [[str(p.relative_to(core)), p.stat().st_mtime_ns, p.stat().st_size] for p in files],
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def stamp_path(core: Path = CORE) -> Path:
    """Beside the cache: ``NUMBA_CACHE_DIR`` when set, else ``core/__pycache__`` (numba's in-tree cache), else
    the user's cache folder (numba's own fallback when the package folder is read-only)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"]) / STAMP_NAME
    in_tree = core / "__pycache__"
    if os.access(in_tree if in_tree.exists() else core, os.W_OK):
        return in_tree / STAMP_NAME
    tag = hashlib.sha256(str(core).encode()).hexdigest()[:12]
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "asv_sampling" / f"{tag}-{STAMP_NAME}"


def is_warm(core: Path = CORE) -> bool:
    """True when :func:`warm` ran on exactly these modules, numba and CPU (no planner kernel to compile)."""
    try:
        return json.loads(stamp_path(core).read_text()).get("key") == cache_key(core)
    except (OSError, ValueError):
        return False


def warm() -> float:
    """Compile (or load) the planners' cached kernels once, record the stamp; returns the seconds it took.

    Each online method (``brains.ONLINE``) flies two boats for a few steps with the shipped θ, and the heading-
    constrained θ flies one: the argument types are the real ones, so the cache entries are those the planners
    and the simulator load.
    """
    import numpy as np

    from ..paths import share_path
    from .brains import ONLINE
    from .features import Belief
    from .grid import Grid
    from .policy import load_theta
    from .team import simulate_team

    key, t0 = cache_key(), time.perf_counter()  # the key first: a module changed meanwhile re-warms next time
    grid = Grid(np.random.default_rng(0).random((10, 10)), resolution=5.0)
    policy = load_theta()
    for method in ONLINE:
        simulate_team(grid, method, 2, 6, "corners", seed=0, comm_range=0.5, comm_period=2, policy=policy)
    Belief(grid, policy.layout).restore(np.array([[0, 0]]), np.array([1.0]))  # coordinated boats' undo kernel
    heading = share_path("config", "theta_heading3.yaml")
    if heading.exists():
        simulate_team(grid, "policy", 1, 6, "corners", seed=0, policy=load_theta(heading))
    seconds = time.perf_counter() - t0
    path = stamp_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"key": key, "seconds": round(seconds, 1)}))
    tmp.replace(path)
    return seconds
