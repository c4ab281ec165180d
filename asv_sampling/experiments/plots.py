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
