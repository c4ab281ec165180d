"""The fleet's map at mission end: the posterior of every measurement the boats took, as GeoTIFF and PNG.

Which posterior: the *fleet's*, one posterior of all the boats' measurements (``core.team.measured_posterior``: the
values of every boat's samples from its status, quantised, duplicates once, one hyperparameter fit on all of
them), not one boat's own. Why: once the boats are back every measurement is in one place; a boat's own
posterior lacks what it never heard (out of range, lost, or after its last instant) and depends on its refit
schedule, while the fleet's is a function of the measurements alone, the map ``simulate_team`` ends with
(``TeamResult.final_map``), so a rehearsal's map RMSE is the core's for the same samples. Each planner leaves
its own final posterior beside its journal too (``<boat>.posterior.npz``, ``core.adaptive_boat``), and its
status says what it holds (``posterior``: observations, digest): boats in contact end with the same digest.

Methods that never learn (``policy``, ``coordinated`` ...) still get the map of what was measured (the prior
corrected by the measurements, which is what a user opens afterwards); the report's ``truth.map_rmse`` keeps the
core's convention (the posterior for ``adaptive:*`` and ``gp_ucb``, the prior for the others) beside
``truth.posterior_rmse`` and ``truth.prior_rmse``.

Files (next to report.json): ``posterior_mean.tif`` / ``posterior_std.tif`` (float32, one band, no-data NaN on
land) in the map frame's own CRS, the tangent plane at the field's ``geo_origin`` (PROJ's ellipsoidal
orthographic, ``core.geodesy.tangent_plane_crs``: the frame the cells are defined in, so QGIS puts each pixel on
its cell), and ``posterior_mean.png`` / ``posterior_std.png`` with the boats' paths. A field without a
``geo_origin`` has no CRS to write: PNGs only, and the report says so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.adaptive import AdaptiveSettings, map_rmse, split_method
from ..core.grid import Grid
from ..core.posterior import Posterior
from ..core.team import measured_posterior

GEOTIFFS = ("posterior_mean.tif", "posterior_std.tif")
FIGURES = ("posterior_mean.png", "posterior_std.png")
SOURCE = "fleet: one posterior of every boat's measurements (core.adaptive.fleet_map)"


@dataclass
class FleetMap:
    """The fleet's posterior and what the report says of it."""

    posterior: Posterior
    mean: np.ndarray
    std: np.ndarray
    observations: int


def report_observations(report: Mapping[str, Any]) -> list[tuple[int, int, float]]:
    """Every (row, col, value) the report's boats measured, boat by boat in sample order (None values skipped)."""
    out = []
    for b in report.get("boats", []):
        for cell, v in zip(b.get("visited", []), b.get("values", []), strict=False):
            if v is not None:
                out.append((int(cell[0]), int(cell[1]), float(v)))
    return out


def add_posterior(report: dict[str, Any], grid: Grid, method: str, settings: AdaptiveSettings,
                  truth: Grid | None, statuses: Sequence[Mapping[str, Any]]) -> FleetMap | None:
    """Put the ``posterior`` section (and, in a rehearsal, the map RMSEs under ``truth``) into ``report``; returns
    the map for :func:`write_maps`, or None when no sample has a value (no sensor: nothing to map)."""
    obs = report_observations(report)
    if not obs:
        return None
    post = measured_posterior(grid, method, obs, settings)
    mean = np.where(grid.navigable, post.mean(), 0.0)
    std = np.where(grid.navigable, post.std(), 0.0)
    boats = {}
    for b, st in zip(report.get("boats", []), statuses, strict=False):
        own = (st or {}).get("posterior")
        if own:
            boats[b["name"]] = {k: own.get(k) for k in ("observations", "digest", "readings_missed", "instants_cut",
                                                         "sample_ms", "instant_ms")}
    report["posterior"] = {"source": SOURCE, "method": method, "measurements": len(obs), **post.summary(), "boats": boats,
                           "files": [], "geotiff": ""}
    if truth is not None:
        learns = split_method(method)[0] or method == "gp_ucb"
        prior = np.where(grid.navigable, grid.scores, 0.0)
        t = report.setdefault("truth", {})
        t["map_rmse"] = map_rmse(mean if learns else prior, truth)  # the core's per-method figure (team_map)
        t["posterior_rmse"] = map_rmse(mean, truth)
        t["prior_rmse"] = map_rmse(prior, truth)
    return FleetMap(post, mean, std, len(obs))


def fleet_posterior(report: dict[str, Any], fleet: Any, grid: Grid, truth: Grid | None,
                    statuses: Sequence[Mapping[str, Any] | None], log: Any = print) -> FleetMap | None:
    """:func:`add_posterior` with the fleet file's method and adaptive settings, for fleet_mission's recorder and
    fleet_report alike (so both write the same map); a failure is a warning line and None: the report comes first."""
    from ..nodes.planner_params import adaptive_settings
    from .processes import fleet_brain_method

    try:
        return add_posterior(report, grid, fleet_brain_method(fleet), adaptive_settings(fleet.planner), truth,
                             statuses)
    except Exception as exc:  # noqa: BLE001 - the report comes first
        log(f"warning: fleet posterior not computed: {exc}")
        return None


def write_maps(fleet_map: FleetMap, grid: Grid, report: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """The GeoTIFFs (georeferenced fields) and PNGs of :func:`add_posterior`'s map; their names go into
    ``report['posterior']['files']``, and ``report['posterior']['geotiff']`` says why there are none."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    section = report["posterior"]
    if grid.geo_origin is None:
        section["geotiff"] = "not written: the field has no geo_origin, so no CRS (set geo_origin in the fleet file)"
    else:
        for name, values, what in zip(GEOTIFFS, (fleet_map.mean, fleet_map.std),
                                      ("posterior mean", "posterior standard deviation"), strict=True):
            written.append(write_geotiff(out / name, grid, values, f"{what} of {fleet_map.observations} measurements"))
        section["geotiff"] = "tangent plane at geo_origin (PROJ ortho, the map frame)"
    written += write_figures(fleet_map, grid, report, out)
    section["files"] = [p.name for p in written]
    return written


def write_geotiff(path: Path, grid: Grid, values: np.ndarray, description: str) -> Path:
    """One float32 band on the grid's cells in the map frame's CRS (north up: row 0 of the grid is the south
    edge, so rows are flipped); land is no-data (NaN). Written to a temporary name, then renamed."""
    import rasterio
    from rasterio.crs import CRS
    from rasterio.transform import from_origin

    from ..core.geodesy import tangent_plane_crs

    assert grid.geo_origin is not None
    h, w = grid.shape
    res = float(grid.resolution)
    x0, y0 = grid.origin
    data = np.where(grid.navigable, values, np.nan)[::-1].astype(np.float32)
    tmp = path.with_name(path.stem + ".tmp.tif")
    profile = {"driver": "GTiff", "width": w, "height": h, "count": 1, "dtype": "float32", "nodata": np.nan,
               "crs": CRS.from_proj4(tangent_plane_crs(*grid.geo_origin)), "compress": "deflate",
               "transform": from_origin(x0, y0 + h * res, res, res)}
    with rasterio.Env(CPL_LOG="/dev/null"), rasterio.open(tmp, "w", **profile) as ds:
        ds.write(data, 1)
        ds.set_band_description(1, description)
        ds.update_tags(source="asv_sampling fleet_mission", geo_origin=f"{grid.geo_origin[0]!r},{grid.geo_origin[1]!r}")
    tmp.replace(path)
    return path


def write_figures(fleet_map: FleetMap, grid: Grid, report: Mapping[str, Any], out: Path) -> list[Path]:
    """posterior_mean.png and posterior_std.png: the package's map figure (metric axes, scale bar, north arrow)
    with each boat's path. The mean is shown clipped at 0, as the belief uses it."""
    from ..core.exports import cell_centres
    from ..experiments.plots import map_figure, save_map

    lines = [(b["name"], cell_centres(grid, b["visited"])) for b in report.get("boats", [])]
    n = fleet_map.observations
    figures = ((np.maximum(fleet_map.mean, 0.0), "posterior mean", f"fleet posterior mean ({n} measurements)"),
               (fleet_map.std, "posterior std", f"fleet posterior standard deviation ({n} measurements)"))
    written = []
    for name, (values, label, title) in zip(FIGURES, figures, strict=True):
        written.append(save_map(map_figure(grid.with_scores(values), lines, title, values_label=label), out / name))
    return written
