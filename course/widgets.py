"""Interactive views for the notebooks (ipywidgets)."""

from __future__ import annotations

import ipywidgets as widgets
import matplotlib.pyplot as plt
import numpy as np

from course.dp import Backup, value_iteration
from course.mdp import GridWorld
from course.plotting import plot_value_grid


def value_iteration_explorer(world: GridWorld, backup: Backup, gamma: float = 0.9,
                             max_iter: int = 60) -> widgets.VBox:
    """Step value iteration on ``world`` with the student's ``backup``.

    A gamma slider re-runs value iteration for that discount; the iteration
    slider (or the Step button) shows V_k after k backups as a heat map, with
    the sup-norm change of that sweep in the title.
    """
    gamma_slider = widgets.FloatSlider(value=gamma, min=0.0, max=0.99, step=0.01, description="gamma",
                                       continuous_update=False)
    k_slider = widgets.IntSlider(value=0, min=0, max=max_iter, description="iteration k",
                                 continuous_update=False)
    step = widgets.Button(description="Step", tooltip="one more Bellman optimality backup")
    out = widgets.Output()
    cache: dict[float, np.ndarray] = {}

    def history_for(g: float) -> np.ndarray:
        if g not in cache:
            result = value_iteration(backup, world.mdp.with_gamma(g), tol=1e-6, max_iter=max_iter)
            cache[g] = result.history
        return cache[g]

    def redraw(*_):
        history = history_for(round(gamma_slider.value, 2))
        k_slider.max = len(history) - 1  # value iteration stopped there (converged, or max_iter)
        k = min(k_slider.value, k_slider.max)
        delta = np.max(np.abs(history[k] - history[k - 1])) if k else float("nan")
        with out:
            out.clear_output(wait=True)
            fig, ax = plt.subplots(figsize=(6, 3))
            top = world.mdp.R.max()
            plot_value_grid(world.to_grid(history[k]), ax=ax, vmin=0, vmax=top,
                            title=f"V_{k}, gamma={gamma_slider.value:.2f}, change of this sweep={delta:.3g}")
            plt.show()

    def on_step(_):
        k_slider.value = min(k_slider.value + 1, k_slider.max)

    gamma_slider.observe(redraw, names="value")
    k_slider.observe(redraw, names="value")
    step.on_click(on_step)
    box = widgets.VBox([widgets.HBox([gamma_slider, k_slider, step]), out])
    redraw()
    return box  # displayed by the notebook cell that returns it
