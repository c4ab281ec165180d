"""numba's on-disk cache of the planners' kernels, filled once so that no mission waits for a compiler.

Why: every ``@njit(cache=True)`` kernel (features, policy, lookahead, training) is compiled on its first call
and then loaded from the cache beside its module (``core/__pycache__/*.nbi``, ``*.nbc``; ``NUMBA_CACHE_DIR``
when set) in milliseconds. On a fresh clone the first mission's three planners each compiled the same kernels
at once on two cores (~30 s of silence before "graph ready"). :func:`warm` flies each job (an online method
with a θ) on a tiny field in one process, so that everything a planner or ``simulate_team`` calls for it is
compiled once and cached: ``scripts/setup_venv.sh`` warms every online method with both shipped θ, and
``fleet_mission`` the method and θ of its fleet when those are not cached yet (training's parallel kernels are
left to ``train_policy``'s first run: ~1 minute more that no mission needs). :func:`is_warm` answers without
importing numba, from a stamp of what numba keys its cache on (the modules' modification times and sizes, the
numba and Python versions, the CPU) and the jobs warmed, so a second ``setup_venv.sh`` or mission skips it in
milliseconds.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
import time
from collections.abc import Sequence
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


Job = tuple[str, str | None]  # (online method, θ file; None: the shipped θ)


def theta_id(theta: str | Path | None) -> str:
    """What a θ file changes in the kernels' argument types: its layout, action set and parametrization (not
    its values). Read with yaml alone, so that asking costs no numba import; an unreadable file has no id."""
    import yaml

    from ..paths import share_path

    path = Path(theta) if theta is not None else share_path("config", "theta_default.yaml")
    try:
        doc = yaml.safe_load(path.read_text())
        shape = [doc["layout"], doc["action_set"], doc["parametrization"]]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return f"unreadable:{path}"
    return hashlib.sha256(json.dumps(shape, sort_keys=True).encode()).hexdigest()[:16]


def _job_ids(jobs: Sequence[Job]) -> set[str]:
    return {f"{method}|{theta_id(theta)}" for method, theta in jobs}


def _stamp(core: Path = CORE) -> dict:
    try:
        doc = json.loads(stamp_path(core).read_text())
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) and doc.get("key") == cache_key(core) else {}


def is_warm(jobs: Sequence[Job] | None = None, core: Path = CORE) -> bool:
    """True when :func:`warm` ran on exactly these modules, numba and CPU: for ``jobs`` (method, θ) pairs, or
    with ``jobs`` None the whole set (every online method, both shipped θ): nothing of theirs left to compile."""
    doc = _stamp(core)
    if jobs is None:
        return bool(doc.get("full"))
    return _job_ids(jobs) <= set(doc.get("warmed", ()))


def warm(jobs: Sequence[Job] | None = None) -> float:
    """Compile (or load) the kernels of ``jobs`` (default: every online method with the shipped θ, and the
    heading-constrained θ), record them in the stamp; returns the seconds it took.

    Each job flies two boats of its method for a few steps with its θ on a tiny field: the argument types are
    the real ones, so the cache entries are those the planners and the simulator load.
    """
    import numpy as np

    from ..paths import share_path
    from .brains import ONLINE
    from .features import Belief
    from .grid import Grid
    from .policy import load_theta
    from .team import simulate_team

    key, t0 = cache_key(), time.perf_counter()  # the key first: a module changed meanwhile re-warms next time
    full = jobs is None
    if jobs is None:
        heading = share_path("config", "theta_heading3.yaml")
        jobs = [(m, None) for m in ONLINE] + ([("policy", str(heading))] if heading.exists() else [])
    grid = Grid(np.random.default_rng(0).random((10, 10)), resolution=5.0)
    for method, theta in jobs:
        policy = load_theta(theta)
        simulate_team(grid, method, 2, 6, "corners", seed=0, comm_range=0.5, comm_period=2, policy=policy)
        Belief(grid, policy.layout).restore(np.array([[0, 0]]), np.array([1.0]))  # coordinated boats' undo
    seconds = time.perf_counter() - t0
    before = _stamp()
    doc = {"key": key, "full": full or bool(before.get("full")), "seconds": round(seconds, 1),
           "warmed": sorted(_job_ids(jobs) | set(before.get("warmed", ())))}
    path = stamp_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(doc))
    tmp.replace(path)
    return seconds
