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


def gae_explorer(trajectory, gae, gamma: float = 0.99, lam: float = 0.95, t0: int = 0) -> widgets.VBox:
    """Sliders for lambda and gamma over one recorded trajectory, with the student's ``gae``.

    ``trajectory`` holds ``(rewards, values, next_values, terminated, truncated)``, each a (T,) tensor
    of one worker's steps. Left: the GAE advantages of every step for the sliders' lambda and gamma,
    beside lambda = 0 (one-step TD) and lambda = 1 (Monte Carlo to the end of the data). Right: the
    weight (1 - lambda) lambda^(k-1) that GAE(lambda) gives the k-step advantage A^(k) of step ``t0``
    (the longest window available gets the remaining weight, lambda^(K-1)).
    """
    lam_slider = widgets.FloatSlider(value=lam, min=0.0, max=1.0, step=0.01, description="lambda",
                                     continuous_update=False)
    gamma_slider = widgets.FloatSlider(value=gamma, min=0.8, max=1.0, step=0.005, description="gamma",
                                       continuous_update=False)
    out = widgets.Output()
    columns = [x.reshape(-1, 1) for x in trajectory]  # (T,) -> (T, 1): one worker
    T = columns[0].shape[0]
    ended = (columns[3] + columns[4])[:, 0] > 0  # (T,) the steps at which an episode ended
    # the longest window from t0 stops at the first episode end at or after t0, or at the data's end
    stops = [t for t in range(t0, T) if ended[t]]
    K = (stops[0] if stops else T - 1) - t0 + 1

    def redraw(*_):
        g, lam_ = gamma_slider.value, lam_slider.value
        curves = {f"lambda = {lam_:.2f}": gae(*columns, g, lam_)[0][:, 0]}
        curves["lambda = 0 (TD)"] = gae(*columns, g, 0.0)[0][:, 0]
        curves["lambda = 1 (Monte Carlo)"] = gae(*columns, g, 1.0)[0][:, 0]
        weights = np.array([(1 - lam_) * lam_ ** (k - 1) for k in range(1, K)] + [lam_ ** (K - 1)])
        with out:
            out.clear_output(wait=True)
            fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 3.6))
            for label, adv in curves.items():
                ax1.plot(np.arange(T), adv.numpy(), marker=".", label=label,
                         linewidth=2.5 if label.startswith("lambda = ") and "(" not in label else 1)
            for t in np.flatnonzero(ended):
                ax1.axvline(t + 0.5, color="gray", linestyle=":", linewidth=1)
            ax1.set(xlabel="step t (dotted: an episode ends)", ylabel="advantage estimate",
                    title=f"GAE over one worker's {T} steps, gamma = {g:.3f}")
            ax1.legend(fontsize=8)
            ax2.bar(np.arange(1, K + 1), weights)
            ax2.set(xlabel=f"k (A^(k) of step t = {t0})", ylabel="weight",
                    title=f"weights of the k-step advantages (sum {weights.sum():.3f})")
            plt.show()

    lam_slider.observe(redraw, names="value")
    gamma_slider.observe(redraw, names="value")
    box = widgets.VBox([widgets.HBox([lam_slider, gamma_slider]), out])
    redraw()
    return box


def boltzmann_fit(q_values: np.ndarray, actions: np.ndarray, alpha: float, sample, low: float = -1.0,
                  high: float = 1.0, means: np.ndarray | None = None, log_stds: np.ndarray | None = None):
    """The Boltzmann target exp(Q(a) / alpha) / Z over a 1-D action box and the squashed Gaussian that fits it.

    ``q_values``: (K,) Q at the grid ``actions`` (K,) in [low, high]. ``sample``: the student's
    ``squashed_gaussian_sample``. The fit minimises SAC's actor objective, KL(pi || target) = E_pi[log pi(a)
    - Q(a) / alpha] + log Z, over a grid of (mean, log_std), the expectation by quadrature over eps.
    Returns (target density (K,), (mean, log_std) of the best fit, its KL).
    """
    import torch

    z = q_values / alpha
    density = np.exp(z - z.max())
    density /= np.trapezoid(density, actions)  # (K,) integrates to 1 over the box
    means = np.linspace(-4, 4, 41) if means is None else means
    log_stds = np.linspace(-4, 1.5, 23) if log_stds is None else log_stds
    eps = np.linspace(-3.5, 3.5, 81)
    weights = np.exp(-eps ** 2 / 2)
    weights /= weights.sum()  # quadrature weights of the standard normal
    m, s, e = np.meshgrid(means, log_stds, eps, indexing="ij")  # (M, S, E)
    t = lambda x: torch.as_tensor(x.reshape(-1, 1), dtype=torch.float32)  # noqa: E731 -- (M S E, 1)
    with torch.no_grad():
        a, log_prob = sample(t(m), t(s), t(e), torch.tensor([low]), torch.tensor([high]))
    a, log_prob = a.numpy().reshape(m.shape), log_prob.numpy().reshape(m.shape)
    log_z = np.log(np.trapezoid(np.exp(z - z.max()), actions)) + z.max()
    kl = ((log_prob - np.interp(a, actions, q_values) / alpha) * weights).sum(-1) + log_z  # (M, S)
    i, j = np.unravel_index(np.argmin(kl), kl.shape)
    return density, (float(means[i]), float(log_stds[j])), float(kl[i, j])


def boltzmann_explorer(q_fn, sample, alpha: float = 0.3, low: float = -1.0, high: float = 1.0) -> widgets.VBox:
    """An alpha slider over a 1-D action with a fixed Q-curve ``q_fn(actions) -> Q``: the Boltzmann target
    exp(Q / alpha) / Z from nearly greedy (small alpha) to nearly uniform (large alpha), and the squashed
    Gaussian, drawn with the student's ``sample``, that minimises the KL to it (:func:`boltzmann_fit`)."""
    import torch

    slider = widgets.FloatLogSlider(value=alpha, base=10, min=-2.5, max=2, step=0.05, description="alpha",
                                    continuous_update=False)
    out = widgets.Output()
    actions = np.linspace(low, high, 401)
    q = q_fn(actions)
    eps = torch.linspace(-4, 4, 801)[:, None]

    def redraw(*_):
        a_ = slider.value
        target, (mean, log_std), kl = boltzmann_fit(q, actions, a_, sample, low, high)
        with torch.no_grad():
            fit_a, fit_lp = sample(torch.full_like(eps, mean), torch.full_like(eps, log_std), eps,
                                   torch.tensor([low]), torch.tensor([high]))
        with out:
            out.clear_output(wait=True)
            fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 3.6))
            ax1.plot(actions, q, color="black")
            ax1.set(xlabel="action a", ylabel="Q(s, a)", title="a fixed Q-curve")
            ax2.plot(actions, target, label="Boltzmann target exp(Q / alpha) / Z", linewidth=2)
            ax2.plot(fit_a[:, 0].numpy(), fit_lp.exp().numpy(), "--",
                     label=f"best squashed Gaussian (mean {mean:.1f}, log std {log_std:.1f}; KL {kl:.2f})")
            ax2.axhline(1 / (high - low), color="gray", linestyle=":", label="uniform")
            ax2.set(xlabel="action a", ylabel="density", title=f"alpha = {a_:.3g}",
                    ylim=(0, min(1.1 * max(target.max(), 1 / (high - low)), 12)))
            ax2.legend(fontsize=8)
            plt.show()

    slider.observe(redraw, names="value")
    box = widgets.VBox([slider, out])
    redraw()
    return box
