"""Figures in the style of the paper: mean lines with standard-error bands, and path pictures on the field.

matplotlib is imported here only (Agg backend), so the CLI's ``--help`` and the runner stay light.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink",
           "tab:cyan", "tab:olive", "tab:gray")


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _panel_axes(plt: Any, n: int, ncols: int, cell: tuple[float, float]) -> tuple[Any, Any]:
    """A figure with ``n`` panels in rows of at most ``ncols``, each ``cell`` inches; returns (fig, flat axes)."""
    ncols = min(ncols, n)
    nrows = (n + ncols - 1) // ncols
    fig, axes = plt.subplots(nrows, ncols, figsize=(cell[0] * ncols, cell[1] * nrows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    return fig, axes.ravel()


def _save(plt: Any, fig: Any, path: Path | str, dpi: int) -> Path:
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def band_plot(
    path: Path | str,
    series: Sequence[dict[str, Any]],
    xlabel: str,
    ylabel: str,
    title: str = "",
    dpi: int = 90,
    size: tuple[float, float] = (5.0, 3.4),
) -> Path:
    """Lines of mean ± SEM; each series: {label, x, mean, sem[, style]}."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=size)
    for i, s in enumerate(series):
        x = np.asarray(s["x"], dtype=float)
        m = np.asarray(s["mean"], dtype=float)
        e = np.asarray(s["sem"], dtype=float)
        color = s.get("color", _COLORS[i % len(_COLORS)])
        ax.plot(x, m, s.get("style", "-"), color=color, label=s["label"], lw=s.get("lw", 1.6),
                marker=s.get("marker"), ms=3)
        ax.fill_between(x, m - e, m + e, color=color, alpha=0.25, lw=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return _save(plt, fig, path, dpi)


def grid_of_band_plots(
    path: Path | str,
    panels: Sequence[dict[str, Any]],
    xlabel: str,
    ylabel: str,
    ncols: int = 3,
    dpi: int = 80,
) -> Path:
    """Several band plots side by side; each panel: {title, series}."""
    plt = _plt()
    fig, axes = _panel_axes(plt, len(panels), ncols, (4.2, 3.1))
    for ax, panel in zip(axes, panels, strict=False):
        for i, s in enumerate(panel["series"]):
            x = np.asarray(s["x"], dtype=float)
            m = np.asarray(s["mean"], dtype=float)
            e = np.asarray(s["sem"], dtype=float)
            color = s.get("color", _COLORS[i % len(_COLORS)])
            ax.plot(x, m, "-", color=color, label=s["label"], lw=1.4)
            ax.fill_between(x, m - e, m + e, color=color, alpha=0.25, lw=0)
        ax.set_title(panel["title"], fontsize=9)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="best")
    return _save(plt, fig, path, dpi)


def _draw_paths(ax: Any, scores: np.ndarray, navigable: np.ndarray, paths: Sequence[Any], title: str,
                fail: tuple[int, int] | None = None) -> None:
    shown = np.ma.masked_where(~navigable, scores)
    ax.imshow(shown, origin="lower", cmap="viridis", interpolation="nearest")
    for k, p in enumerate(paths):
        p = np.asarray(p)
        color = _COLORS[k % len(_COLORS)]
        ax.plot(p[:, 1], p[:, 0], "-", color=color, lw=1.0, alpha=0.9)
        ax.plot(p[0, 1], p[0, 0], "*", color=color, ms=9, mec="white", mew=0.6)
        if fail is not None and k == fail[0]:
            t = min(fail[1], len(p) - 1)
            ax.plot(p[t, 1], p[t, 0], "X", color="white", ms=8, mec="black")
    ax.set_title(title, fontsize=8)
    ax.set_xticks([])
    ax.set_yticks([])


def path_pictures(
    path: Path | str,
    panels: Sequence[dict[str, Any]],
    ncols: int = 4,
    dpi: int = 80,
) -> Path:
    """Path pictures: each panel {title, scores, navigable, paths[, fail=(boat, step)]}; stars mark starts."""
    plt = _plt()
    fig, axes = _panel_axes(plt, len(panels), ncols, (2.8, 2.8))
    for ax, panel in zip(axes, panels, strict=False):
        _draw_paths(ax, np.asarray(panel["scores"]), np.asarray(panel["navigable"]), panel["paths"],
                    panel["title"], panel.get("fail"))
    return _save(plt, fig, path, dpi)


def training_curve(path: Path | str, curve: Sequence[dict[str, Any]], title: str = "") -> Path:
    """train_policy's curve: validation returns (stochastic, greedy) and the training objective per iteration."""
    plt = _plt()
    it = [r["iteration"] for r in curve]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(it, [r["val_return"] for r in curve], label="validation, stochastic (γ=0.99)")
    ax.plot(it, [r["val_return_greedy"] for r in curve], label="validation, greedy (γ=0.99)")
    ax2 = ax.twinx()
    ax2.plot(it, [r["train_return"] for r in curve], color="grey", alpha=0.6, label="training objective")
    ax.set_xlabel("iteration")
    ax.set_ylabel("discounted return (validation)")
    ax2.set_ylabel("training objective (training discount)")
    ax.legend(loc="lower right")
    ax.set_title(title)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return _save(plt, fig, path, 100)


# ---------------------------------------------------------------------------------------------------------
# paths on the raster (paths.png of fleet_mission, the mission_recorder and plan_survey)
# ---------------------------------------------------------------------------------------------------------
SCALE_BAR_GID = "scale_bar"
NORTH_ARROW_GID = "north_arrow"


def nice_length(span: float) -> float:
    """A round scale-bar length (1, 2 or 5 x 10^k metres) of about a fifth of ``span`` metres."""
    target = max(span / 5.0, 1e-9)
    base = 10.0 ** np.floor(np.log10(target))
    return float(max(m * base for m in (1.0, 2.0, 5.0) if m * base <= target))


def _metres(length: float) -> str:
    return f"{length / 1000:g} km" if length >= 1000 else f"{length:g} m"


def map_figure(
    grid: Any,
    paths: Sequence[tuple[str, Any]],
    title: str = "",
    *,
    values_label: str = "prior score",
    markers: bool = True,
) -> Any:
    """The raster in map metres (east right, north up) with each boat's path, a scale bar and a north arrow.

    Why one function: a field team reads a path figure against a chart, so every path figure the package
    writes has the same metric axes, scale bar and north arrow. ``paths``: (label, (N, 2) map-frame x, y
    points) per boat. Returns the matplotlib Figure (the caller saves it, see :func:`save_map`).
    """
    plt = _plt()
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    h, w = grid.shape
    x0, y0 = grid.origin
    res = float(grid.resolution)
    extent = (x0, x0 + w * res, y0, y0 + h * res)
    fig, ax = plt.subplots(figsize=(6.5, 6))
    shown = np.ma.masked_where(~np.asarray(grid.navigable), np.asarray(grid.scores))
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.6")  # land / not navigable in grey
    im = ax.imshow(shown, origin="lower", cmap=cmap, extent=extent, interpolation="nearest")
    fig.colorbar(im, ax=ax, shrink=0.8, label=values_label)
    for i, (label, xy) in enumerate(paths):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if not len(xy):
            continue
        col = _COLORS[i % len(_COLORS)]
        ax.plot(xy[:, 0], xy[:, 1], "-", color=col, lw=1.6, label=label)
        if markers:
            ax.plot(xy[0, 0], xy[0, 1], "o", color=col, ms=8, mec="k")
            ax.plot(xy[-1, 0], xy[-1, 1], "s", color=col, ms=6, mec="k")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    geo = getattr(grid, "geo_origin", None)
    if geo is not None:
        ax.text(0.0, -0.15, f"map origin {geo[0]:.6f}, {geo[1]:.6f} (WGS-84); cells {res:g} m",
                transform=ax.transAxes, fontsize=7, color="0.3")
    length = nice_length(extent[1] - extent[0])
    bar = AnchoredSizeBar(ax.transData, length, _metres(length), "lower left", pad=0.4, borderpad=0.6,
                          sep=4, color="k", frameon=True, size_vertical=max(res * 0.25, length / 60))
    bar.set_gid(SCALE_BAR_GID)
    ax.add_artist(bar)
    arrow = ax.annotate("N", xy=(0.93, 0.95), xytext=(0.93, 0.80), xycoords="axes fraction",
                        ha="center", va="center", fontsize=12, fontweight="bold",
                        arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 2},
                        bbox={"boxstyle": "circle,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8})
    arrow.set_gid(NORTH_ARROW_GID)  # the map frame's +y is north (the tangent plane at geo_origin)
    if title:
        ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize=8)
    return fig


def save_map(fig: Any, path: Path | str, dpi: int = 110) -> Path:
    """Write a :func:`map_figure` and close it."""
    return _save(_plt(), fig, path, dpi)
