"""Plots used across the course.

Learning curves follow seed 003's figures: the median across seeds as a line,
the 10th-90th percentile range as a shaded band. Several seeds are the norm in
RL; a single curve says little about an algorithm.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average along the last axis (same length; the first
    points average over what is available)."""
    y = np.asarray(y, dtype=np.float64)
    if window <= 1:
        return y
    c = np.cumsum(y, axis=-1)
    out = np.empty_like(c)
    out[..., :window] = c[..., :window] / np.arange(1, min(window, y.shape[-1]) + 1)
    out[..., window:] = (c[..., window:] - c[..., :-window]) / window
    return out


def percentile_band(runs: np.ndarray, low: float = 10, high: float = 90):
    """Median and (low, high) percentiles across seeds: runs (n_seeds, T) -> 3 x (T,)."""
    runs = np.asarray(runs, dtype=np.float64)
    if runs.ndim != 2:
        raise ValueError(f"runs must be (n_seeds, T), got shape {runs.shape}")
    lo, med, hi = np.percentile(runs, [low, 50, high], axis=0)
    return med, lo, hi


def plot_learning_curves(curves: Mapping[str, np.ndarray], x: np.ndarray | None = None, *,
                         ax: plt.Axes | None = None, window: int = 1, xlabel: str = "episode",
                         ylabel: str = "return", title: str | None = None) -> plt.Axes:
    """One median line and one 10-90 percentile band per entry of ``curves``.

    ``curves`` maps a label to runs of shape (n_seeds, T); ``x`` (T,) defaults
    to 0..T-1; ``window`` smooths each run before the statistics are taken.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    for label, runs in curves.items():
        runs = smooth(np.atleast_2d(runs), window)
        med, lo, hi = percentile_band(runs)
        xs = np.arange(runs.shape[1]) if x is None else np.asarray(x)
        (line,) = ax.plot(xs, med, label=f"{label} (n={runs.shape[0]})")
        ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.25, linewidth=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    return ax


GRID_ARROWS = {0: "↑", 1: "→", 2: "↓", 3: "←"}  # course.mdp.grid_world's action order
FROZEN_LAKE_ARROWS = {0: "←", 1: "↓", 2: "→", 3: "↑"}  # FrozenLake's: left, down, right, up


def plot_value_grid(values: np.ndarray, *, ax: plt.Axes | None = None, policy: np.ndarray | None = None,
                    arrows: Mapping[int, str] = GRID_ARROWS, fmt: str = "{:.0f}", title: str | None = None,
                    labels: Sequence[Sequence[str]] | None = None, vmin=None, vmax=None) -> plt.Axes:
    """Heat map of a value grid (rows, cols), NaN cells drawn as walls.

    ``policy`` (rows, cols) of action indices adds an arrow per cell, drawn with
    ``arrows`` (an action not in ``arrows``, e.g. -1 for a terminal cell, draws
    none); ``labels`` (rows, cols) of strings overrides the printed numbers.
    """
    values = np.asarray(values, dtype=np.float64)
    if ax is None:
        _, ax = plt.subplots(figsize=(1.1 * values.shape[1] + 1, 1.1 * values.shape[0]))
    masked = np.ma.masked_invalid(values)
    cmap = plt.get_cmap("viridis").with_extremes(bad="dimgray")
    im = ax.imshow(masked, cmap=cmap, vmin=vmin, vmax=vmax)
    for (r, c), v in np.ndenumerate(values):
        if np.isnan(v):
            continue
        text = labels[r][c] if labels is not None else fmt.format(v)
        if policy is not None:
            text += "\n" + arrows.get(int(policy[r, c]), "")
        ax.text(c, r, text, ha="center", va="center", color="white", fontsize=10)
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title)
    plt.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    return ax
