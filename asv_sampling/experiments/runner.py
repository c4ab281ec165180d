"""Trial runner: seeded trial specs, one worker function, and a spawn process pool (or a Ray cluster).

Why this shape: every trial is a small picklable :class:`Trial` whose random streams are derived from the
run's ``--seed`` and the trial's own configuration (never from worker identity or completion order), so a run
gives identical numbers on 1 or 16 workers, or on a Ray cluster. Grids are shipped to each worker once (pool
initializer; on Ray one object in the cluster's store), not per trial; each worker caches loaded θ files and
bounds.

Ray (``ray_address``; the optional extra ``requirements-ray.txt``): each trial is one Ray task running
:func:`run_trial` on a worker of the cluster at that address (:func:`map_on_ray`) (``auto``: the cluster this machine belongs to,
``ray://HOST:10001``: a remote one, ``local``: a fresh local instance with ``workers`` CPUs; an already
initialised Ray connection is used as it is). Every node of the cluster needs this package at the same version
(its workers import ``asv_sampling``) and the θ file at the same path.
"""

from __future__ import annotations

import json
import math
import os
import zlib
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from ..core.grid import Grid
from . import methods as _methods
from .trial import Trial


class ExperimentError(ValueError):
    """Bad experiment arguments or an unavailable method; the CLI prints it as one line and exits 2."""


def derive_seed(base_seed: int, *config: Any) -> int:
    """A 32-bit seed from ``base_seed`` and a configuration (order-sensitive, process-independent).

    ``hash()`` is salted per process, so the configuration is folded in with CRC32 of its canonical JSON
    and mixed by ``np.random.SeedSequence``.
    """
    canon = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    key = zlib.crc32(canon.encode("utf-8"))
    ss = np.random.SeedSequence(entropy=int(base_seed) & 0xFFFFFFFFFFFFFFFF, spawn_key=(key,))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


# ---- worker side ------------------------------------------------------------------------------------------
_GRIDS: dict[str, Grid] = {}


def _init_worker(grids: dict[str, Grid]) -> None:
    """Pool initializer: receive every grid once per worker process."""
    _GRIDS.clear()
    _GRIDS.update(grids)
    _methods.clear_caches()


def run_trial(trial: Trial) -> dict[str, Any]:
    """Run one trial on the worker's grid and return its metrics (plus paths/curve when asked)."""
    grid = _GRIDS[trial.grid_key]
    start_rng = np.random.default_rng(trial.start_seed)
    starts = _methods.resolve(grid, trial.start, trial.n_boats, start_rng)
    truth_key = dict(trial.options).get("truth")  # the field the boats measure (compare --truth, adaptive suite)
    out = _methods.run_method(grid, trial, starts, _GRIDS[truth_key] if truth_key is not None else None)
    paths = out["paths"]
    metrics = _methods.evaluate(grid, paths, trial.gamma)
    row: dict[str, Any] = {
        **trial.group_dict(),
        "method": trial.method,
        "n_boats": trial.n_boats,
        "horizon": trial.horizon,
        "start": trial.start,
        "comm_range": trial.comm_range,
        "comm_period": trial.comm_period,
        "trial": trial.trial,
        "seed": trial.seed,
        "start_seed": trial.start_seed,
        "discounted_reward": float(metrics["discounted_reward"]),
        "total_reward": float(metrics["total_reward"]),
        "overlap": float(metrics["overlap"]),
        "repeat_visits": int(metrics["repeat_visits"]),
        "messages": int(out.get("messages", 0)),
        "bytes": int(out.get("bytes", 0)),
        "messages_received": int(out.get("messages_received", 0)),
        "starts": ";".join(f"{int(r)},{int(c)}" for r, c in starts),
        **out.get("row", {}),
    }
    if "loss" in dict(trial.options):
        row["loss"] = float(dict(trial.options)["loss"])
    if trial.fail_boat is not None:
        row["fail_boat"] = trial.fail_boat
        row["fail_step"] = trial.fail_step
        row.update(_methods.failure_metrics(grid, paths, trial, metrics))
    if trial.with_bound:
        bound = _methods.bound(grid, starts, trial.horizon, trial.gamma)
        row["bound"] = float(bound)
        row["fraction_of_bound"] = float(metrics["discounted_reward"] / bound) if bound > 0 else 0.0
    if trial.keep_paths:
        row["_paths"] = [np.asarray(p, dtype=int).tolist() for p in paths]
    if trial.keep_curve:
        row["_curve"] = np.asarray(metrics["reward_curve"], dtype=float).tolist()
    return row


# ---- driver side ------------------------------------------------------------------------------------------
_GRIDS_TOKEN: list[str] = [""]  # which run's grids _GRIDS holds (a Ray worker serves many runs)


def run_trial_with(token: str, grids: dict[str, Grid], trial: Trial) -> dict[str, Any]:
    """:func:`run_trial` on a worker that may not hold this run's grids yet (a Ray task)."""
    if _GRIDS_TOKEN[0] != token:
        _init_worker(grids)
        _GRIDS_TOKEN[0] = token
    return run_trial(trial)


def run_trials(
    trials: Sequence[Trial],
    grids: dict[str, Grid],
    workers: int | None = None,
    progress: bool = True,
    desc: str = "trials",
    ray_address: str | None = None,
) -> list[dict[str, Any]]:
    """Run ``trials`` (in order of the returned list) on ``workers`` processes (spawn), with a progress bar.

    ``workers == 1`` runs in this process: same code path per trial, no pool start-up cost. ``ray_address``:
    one Ray task per trial on that cluster instead (module docstring); the rows are the same.
    """
    from tqdm import tqdm

    n = len(trials)
    workers = max(1, int(workers or os.cpu_count() or 1))
    results: list[dict[str, Any] | None] = [None] * n
    bar = tqdm(total=n, desc=desc, disable=not progress, unit="trial", dynamic_ncols=True)
    try:
        if ray_address is not None:
            import uuid

            results[:] = map_on_ray(run_trial_with, trials, ray_address, workers,
                                    common=(uuid.uuid4().hex, grids), on_done=lambda: bar.update(1))
        elif workers == 1 or n <= 1:
            _init_worker(grids)
            for i, t in enumerate(trials):
                results[i] = run_trial(t)
                bar.update(1)
        else:
            import multiprocessing as mp

            ctx = mp.get_context("spawn")
            with ProcessPoolExecutor(
                max_workers=min(workers, n), mp_context=ctx, initializer=_init_worker, initargs=(grids,)
            ) as pool:
                futures = {pool.submit(run_trial, t): i for i, t in enumerate(trials)}
                from concurrent.futures import as_completed

                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    bar.update(1)
    finally:
        bar.close()
    return [r for r in results if r is not None]


def map_on_ray(fn: Callable[..., Any], tasks: Sequence[Any], address: str, workers: int,
               common: Sequence[Any] = (), on_done: Callable[[], None] | None = None) -> list[Any]:
    """``[fn(*common, task) for task in tasks]``, one Ray task each on the cluster at ``address``, in task order.

    The one place for Ray here (the trial runner and ``benchmarks/eval_coordination.py`` both map on it): each
    of ``common`` goes into the cluster's object store once, not once per task; ``on_done`` is called as each
    task finishes (a progress bar). ``address``: ``auto``, ``ray://HOST:10001``, a GCS ``HOST:PORT``, or
    ``local`` (a fresh local instance with ``workers`` CPUs); an already initialised Ray connection is used as it
    is. Ray missing or the cluster unreachable is an :class:`ExperimentError` (one line, no traceback).
    """
    try:
        import ray
    except ImportError:
        raise ExperimentError("--ray needs the optional ray package: pip install -r requirements-ray.txt") from None

    if not ray.is_initialized():
        if address not in ("auto", "local"):
            _check_reachable(address)
        try:
            if address == "local":
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=address, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise ExperimentError(f"--ray {address}: cannot connect: {exc}") from None
    remote = ray.remote(num_cpus=1)(fn)
    refs_common = [ray.put(c) for c in common]
    index = {remote.remote(*refs_common, t): i for i, t in enumerate(tasks)}
    results: list[Any] = [None] * len(tasks)
    refs = list(index)
    while refs:
        ready, refs = ray.wait(refs, num_returns=min(len(refs), 16), timeout=1.0)
        for ref in ready:
            results[index[ref]] = ray.get(ref)
            if on_done is not None:
                on_done()
    return results


def _check_reachable(address: str) -> None:
    """A clear error at once for a cluster address nobody answers at (Ray itself retries for 30 s to minutes)."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ExperimentError(f"--ray {address}: expected auto, local, ray://HOST:PORT or HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5.0).close()
    except OSError as exc:
        raise ExperimentError(f"--ray {address}: cannot connect: nothing answers at {host}:{port} "
                              f"({exc.strerror or exc})") from None


# ---- aggregation ------------------------------------------------------------------------------------------
def mean_sem(values: Iterable[float]) -> tuple[float, float]:
    """Mean and standard error of the mean (0 for a single value)."""
    arr = np.asarray(list(values), dtype=float)
    if arr.size == 0:
        return (math.nan, math.nan)
    if arr.size == 1:
        return (float(arr[0]), 0.0)
    return (float(arr.mean()), float(arr.std(ddof=1) / math.sqrt(arr.size)))


METRICS = ("discounted_reward", "total_reward", "overlap", "repeat_visits", "messages", "messages_received", "bytes",
           "fraction_of_bound")


def aggregate(rows: Sequence[dict[str, Any]], keys: Sequence[str], metrics: Sequence[str] = METRICS) -> list[dict]:
    """Group rows by ``keys`` (first-seen order) and give ``<metric>_mean`` / ``<metric>_sem`` and ``n``."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in keys), []).append(r)
    out = []
    for gk, members in groups.items():
        agg: dict[str, Any] = dict(zip(keys, gk, strict=True))
        agg["n"] = len(members)
        for m in metrics:
            vals = [r[m] for r in members if m in r]
            if vals:
                agg[f"{m}_mean"], agg[f"{m}_sem"] = mean_sem(vals)
        out.append(agg)
    return out


def curve_stats(rows: Sequence[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    """Per-step mean and SEM of the trials' cumulative discounted reward curves."""
    curves = np.asarray([r["_curve"] for r in rows], dtype=float)
    mean = curves.mean(axis=0)
    sem = curves.std(axis=0, ddof=1) / math.sqrt(len(curves)) if len(curves) > 1 else np.zeros_like(mean)
    return mean, sem


def write_csv(path: os.PathLike | str, rows: Sequence[dict[str, Any]]) -> None:
    """Rows to CSV; columns are the union of keys in first-seen order; private ``_`` keys are dropped."""
    import csv

    cols: list[str] = []
    for r in rows:
        for k in r:
            if not k.startswith("_") and k not in cols:
                cols.append(k)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in cols})


def write_json(path: os.PathLike | str, obj: Any) -> None:
    """JSON with numpy scalars converted; NaN written as null so any JSON reader accepts the file."""

    def clean(o: Any) -> Any:
        if isinstance(o, dict):
            return {str(k): clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if isinstance(o, np.ndarray):
            return clean(o.tolist())
        if isinstance(o, np.integer):
            return int(o)
        if isinstance(o, (float, np.floating)):
            f = float(o)
            return None if not math.isfinite(f) else f
        return o

    with open(path, "w") as fh:
        json.dump(clean(obj), fh, indent=2)
        fh.write("\n")

