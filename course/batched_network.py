"""S actor-critics of one architecture as one network with a leading seed dimension (:mod:`course.batched`).

Every parameter of the course's on-policy actor-critic (:mod:`course.networks`) is stacked over the
seeds: a layer's weight is ``(S, out, in)`` and its forward pass one ``torch.baddbmm`` for all seeds
(:class:`BatchedActorCritic`). Each seed's network is first built by the unbatched agents' rule
(:func:`seed_networks`, through :func:`course.actor_critic.actor_critic_network`), and handed back
unbatched at the end (:meth:`BatchedActorCritic.seed_network`, :class:`SeedAgent`). The gradient-norm clip
is taken per seed, over that seed's slices only (:func:`clip_grad_norm_per_seed`).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import gymnasium as gym
import torch
from torch import nn
from torch.nn import functional as F

from course.actor_critic import ActorCriticAgent, actor_critic_network
from course.networks import CategoricalActorCritic


def seed_networks(observation_space: gym.Space, action_space: gym.Space, config,
                  seeds: Sequence[int]) -> list[nn.Module]:
    """Each seed's actor-critic, initialised as the unbatched agents do
    (:func:`course.actor_critic.actor_critic_network` with ``config.hidden`` and ``config.log_std_init``);
    the caller's global random state is left as it was."""
    with torch.random.fork_rng(devices=[]):
        return [actor_critic_network(observation_space, action_space, config.hidden, config.log_std_init, seed)
                for seed in seeds]


class BatchedActorCritic(nn.Module):
    """S actor-critics of one architecture as one module: each parameter stacked over a leading seed
    dimension (``(S, *shape)``), in the unbatched network's parameter order. The same calls as the
    unbatched networks, on ``(S, B, obs_dim)`` observations: ``dist`` (batch shape ``(S, B)``),
    ``value`` ``(S, B)``, ``mode``; :meth:`seed_network` gives seed k's own unbatched copy back."""

    def __init__(self, nets: Sequence[nn.Module]):
        super().__init__()
        template = nets[0]
        self._template = [copy.deepcopy(template)]  # in a list: not a submodule, its parameters not ours
        self.names = [name for name, _ in template.named_parameters()]
        per_net = [dict(net.named_parameters()) for net in nets]
        self.stacked = nn.ParameterList([nn.Parameter(torch.stack([p[name].detach() for p in per_net]))
                                         for name in self.names])
        self.discrete = isinstance(template, CategoricalActorCritic)
        if not self.discrete:
            self.register_buffer("center", template.center.clone())
            self.register_buffer("half_width", template.half_width.clone())
        self.layers = {part: [(f"{part}.{i}", m) for i, m in enumerate(getattr(template, part))]
                       for part in ("actor", "critic")}

    @property
    def n_seeds(self) -> int:
        return self.stacked[0].shape[0]

    def param(self, name: str) -> torch.Tensor:
        return self.stacked[self.names.index(name)]

    def _mlp(self, part: str, x: torch.Tensor) -> torch.Tensor:
        for name, module in self.layers[part]:
            if not isinstance(module, nn.Linear):
                x = module(x)  # the activation, elementwise
                continue
            weight, bias = self.param(f"{name}.weight"), self.param(f"{name}.bias")  # (S, out, in), (S, out)
            if weight.shape[0] == 1:
                # one seed: nn.Linear's own kernel, so that S = 1 is the unbatched run bit for bit (torch's
                # baddbmm takes a naive loop below about 400 multiply-adds, which rounds differently)
                x = F.linear(x[0], weight[0], bias[0])[None]
            else:  # x @ W^T + b for every seed at once, bias (S, out) -> (S, 1, out)
                x = torch.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))
        return x  # (S, B, out)

    def dist(self, obs: torch.Tensor) -> torch.distributions.Distribution:
        """pi_theta(. | s) of every seed; obs (S, B, obs_dim); ``log_prob`` and ``entropy`` are (S, B)."""
        if self.discrete:
            return torch.distributions.Categorical(logits=self._mlp("actor", obs), validate_args=False)
        mean = self.center + self.half_width * self._mlp("actor", obs)  # (S, B, act_dim)
        std = (self.half_width * self.param("log_std").exp()).unsqueeze(1)  # (S, act_dim) -> (S, 1, act_dim)
        return torch.distributions.Independent(torch.distributions.Normal(mean, std, validate_args=False), 1,
                                               validate_args=False)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self._mlp("critic", obs).squeeze(-1)  # (S, B, 1) -> (S, B)

    def seed_network(self, k: int) -> nn.Module:
        """Seed k's parameters in an unbatched network of the template's class (a copy)."""
        net = copy.deepcopy(self._template[0])
        with torch.no_grad():
            for name, p in net.named_parameters():
                p.copy_(self.param(name)[k])
        return net


def clip_grad_norm_per_seed(params: Sequence[torch.Tensor], max_norm: float) -> torch.Tensor:
    """``torch.nn.utils.clip_grad_norm_`` for each seed apart: seed k's global norm is over the k-th slices
    of all gradients, and only those slices are scaled. Returns the norms before clipping, (S,)."""
    grads = [p.grad for p in params if p.grad is not None]
    n_seeds = grads[0].shape[0]
    norms = torch.stack([torch.linalg.vector_norm(g.reshape(n_seeds, -1), 2, dim=1) for g in grads], dim=1)  # (S, P)
    total = torch.linalg.vector_norm(norms, 2, dim=1)  # (S,)
    coef = torch.clamp(max_norm / (total + 1e-6), max=1.0)  # as torch's: max_norm / (norm + 1e-6), at most 1
    for g in grads:
        g.mul_(coef.view(n_seeds, *[1] * (g.dim() - 1)))
    return total


class SeedAgent:
    """One seed of a batched run, unbatched again: its trained network and the policy evaluation plays
    (the most likely action, clipped to the box): the unbatched agents' ``net`` and ``policy``."""

    policy = ActorCriticAgent.policy  # it reads only net, discrete and the box

    def __init__(self, net: nn.Module, action_space: gym.Space):
        self.net = net
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        if not self.discrete:
            self.low, self.high = action_space.low, action_space.high
