"""Checks for ``td3_target(batch, target_actor, target_critic, gamma, eps, noise_std, noise_clip,
action_low, action_high) -> y``.

The per-dimension checks isolate one clip each. The smoothing-noise check uses noise scales and clips
that differ per dimension (one scalar clip or noise_clip[0] shows) and a wide symmetric box whose
faces a' never reaches. The action-clip check uses ``BOX`` (grader.suites.continuous): six
dimensions with different, asymmetric bounds (clipping to [-1, 1], to the first dimension's bounds
or to [-high, high] shows), an actor whose last layer is scaled up so that its actions sit on the
box's faces, and small noise with a clip far away, so that a' = mu'(s') + noise leaves the box
unless it is clipped after the noise is added.
"""

import copy

import gymnasium as gym
import numpy as np
import torch

from course.td3 import TD3Config, train_td3
from course.replay import Batch
from grader.checks import Hint, check
from grader.suites.common import as_finite, assert_close, check_float32, majority_learns
from grader.suites.continuous import (BOX, CHEETAH, HALF_WIDTH, PENDULUM, Recorder, action_space, actor, as_target,
                                     box_actions, check_follows_target_critic, pendulum_loop, real_batch, twin_critic,
                                     with_terminations)
from grader.testnets import FirstTwo, Twin, Weighted

GAMMA = 0.99
WIDE = gym.spaces.Box(low=-np.array([3.0, 4.0, 5.0, 3.0, 4.0, 5.0], dtype=np.float32),
                      high=np.array([3.0, 4.0, 5.0, 3.0, 4.0, 5.0], dtype=np.float32))


def _noise(env_space):
    """TD3Agent's noise scales: its config's fractions of the box's half-width, per dimension."""
    hw = torch.as_tensor((env_space.high - env_space.low) / 2)
    return TD3Config().policy_noise * hw, TD3Config().noise_clip * hw


def _eps(batch: Batch, seed: int) -> torch.Tensor:
    return torch.randn(batch.action.shape, generator=torch.Generator().manual_seed(seed))


class _Case:
    """A batch, target networks and noise; ``run`` calls a td3_target on fresh copies of the networks."""

    def __init__(self, batch, space, seed, noise_std, noise_clip, output_scale=1.0, eps=None):
        self.batch, self.space = batch, space
        obs_dim, act_dim = batch.obs.shape[1], space.shape[0]
        self.actor = actor(obs_dim, space, seed, output_scale)
        self.critic = twin_critic(obs_dim, act_dim, seed + 1)
        self.eps = _eps(batch, seed + 2) if eps is None else eps
        self.noise_std, self.noise_clip = noise_std, noise_clip
        self.low, self.high = torch.as_tensor(space.low), torch.as_tensor(space.high)

    def args(self, target_actor, target_critic):
        return (self.batch, target_actor, target_critic, GAMMA, self.eps.clone(), self.noise_std.clone(),
                self.noise_clip.clone(), self.low.clone(), self.high.clone())

    def run(self, fn, batch: Batch | None = None) -> torch.Tensor:
        """``fn``'s target on fresh copies of the networks (and on ``batch``, if given)."""
        batch = self.batch if batch is None else batch
        args = self.args(copy.deepcopy(self.actor), copy.deepcopy(self.critic))
        return as_finite(as_target(fn(batch, *args[1:]), batch), "y").detach()

    def target_action(self, fn) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(mu'(s'), the actions ``fn`` evaluated the target critics at, the observations it evaluated them
        at), each (B, .), recorded on fresh copies of the networks."""
        target_actor, target_critic = copy.deepcopy(self.actor), copy.deepcopy(self.critic)
        calls = Recorder(target_actor, target_critic.q1, target_critic.q2)
        as_finite(as_target(fn(*self.args(target_actor, target_critic)), self.batch), "y")
        with torch.no_grad():
            mu = target_actor(self.batch.next_obs)
        for q in (target_critic.q1, target_critic.q2):
            actions = calls.inputs(q, 1)
            if actions is not None:
                n = len(self.batch.reward)
                return mu, actions[:n], calls.inputs(q, 0)[:n]
        raise Hint("target_critic was never called: y bootstraps from the target critics at (s', a')")

    def actor_inputs(self, fn) -> torch.Tensor | None:
        target_actor = copy.deepcopy(self.actor)
        calls = Recorder(target_actor)
        fn(*self.args(target_actor, copy.deepcopy(self.critic)))
        return calls.inputs(target_actor, 0)


def _real(env_id: str, seed: int) -> _Case:
    space = action_space(env_id)
    return _Case(with_terminations(real_batch(env_id)), space, seed, *_noise(space))


def _box(seed: int, **kw) -> _Case:
    return _Case(box_actions(with_terminations(real_batch(CHEETAH)), seed), BOX, seed, **kw)


@check(exercise="td3_target", points=2, visibility="public",
       message="noise = clip(noise_std * eps, -noise_clip, noise_clip), a' = clip(mu'(s') + noise, low, high), "
               "both per dimension, and y = r + gamma * (1 - terminated) * min(Q'_1, Q'_2)(s', a'). Here "
               "mu'(s') = s'[:2], Q'_1 = 2 a_0 + a_1, Q'_2 = a_0 + 2 a_1, low = (-1, -2), high = (1, 2), "
               "noise_std = (0.2, 0.5), noise_clip = (0.1, 0.4), gamma = 0.9. From s' = (0.95, -1.8), "
               "eps = (1, -1), r = 1: noise = (0.1, -0.4), a' = (1, -2), min(0, -3) = -3, y = -1.7. The other "
               "rows: y = 0.22 (noise (-0.05, 0.5) clipped to (-0.05, 0.4); truncated: still bootstraps) and 2 "
               "(terminated: just r).")
def test_hand_computed(submission):
    batch = Batch(obs=torch.full((3, 2), 9.0), action=torch.zeros(3, 2), reward=torch.tensor([1.0, -0.5, 2.0]),
                  next_obs=torch.tensor([[0.95, -1.8], [0.0, 0.5], [0.3, 0.3]]),
                  terminated=torch.tensor([0.0, 0.0, 1.0]), truncated=torch.tensor([0.0, 1.0, 0.0]))
    eps = torch.tensor([[1.0, -1.0], [-0.25, 1.0], [0.0, 0.0]])
    y = submission.td3_target(batch, FirstTwo(), Twin(), 0.9, eps, torch.tensor([0.2, 0.5]),
                              torch.tensor([0.1, 0.4]), torch.tensor([-1.0, -2.0]), torch.tensor([1.0, 2.0]))
    assert_close(as_target(y, batch), torch.tensor([-1.7, 0.22, 2.0]))


@check(exercise="td3_target", points=1, visibility="public",
       message="Return one target per transition, a (B,) float32 tensor, computed under torch.no_grad() (or "
               "detached): y is a fixed regression target, and no gradient may reach the target networks. (This "
               "check counts once y is a finite target that follows the target networks.)")
def test_shape_and_no_gradient(submission):
    case = _real(PENDULUM, seed=0)
    target_actor, target_critic = case.actor, case.critic  # trainable, so that autograd would record
    y = as_finite(as_target(submission.td3_target(*case.args(target_actor, target_critic)), case.batch), "y")
    assert not y.requires_grad, "y requires grad"
    online = twin_critic(3, 1, seed=9)
    q1, q2 = online(case.batch.obs, case.batch.action)
    (((q1 - y) ** 2).mean() + ((q2 - y) ** 2).mean()).backward()
    assert all(p.grad is None for net in (target_actor, target_critic) for p in net.parameters())
    # a y without gradient counts only if it is a target: it must follow the target critics
    other = as_target(submission.td3_target(*case.args(target_actor, twin_critic(3, 1, seed=12))), case.batch)
    check_follows_target_critic(y, other.detach(), case.batch)


@check(exercise="td3_target", points=2, visibility="hidden",
       message="Your target differs from TD3's on a batch of real Pendulum transitions (course networks; "
               "noise_std and noise_clip as the course's agent sets them, fractions of the half-width).")
def test_matches_reference_on_pendulum(submission, reference):
    case = _real(PENDULUM, seed=1)
    assert_close(case.run(submission.td3_target), case.run(reference.td3_target),
                               rtol=1e-5, atol=1e-5)


@check(exercise="td3_target", points=2, visibility="hidden",
       message="Your target differs from TD3's on a batch of real HalfCheetah transitions (17-dim "
               "observations, 6-dim actions; course networks and the agent's noise).")
def test_matches_reference_on_halfcheetah(submission, reference):
    case = _real(CHEETAH, seed=2)
    assert_close(case.run(submission.td3_target), case.run(reference.td3_target),
                               rtol=1e-5, atol=1e-5)


@check(exercise="td3_target", points=2, visibility="hidden",
       message="Clip the smoothing noise per dimension: noise = clamp(noise_std * eps, -noise_clip, noise_clip) "
               "with the tensors themselves (each dimension has its own clip; not one number, not "
               "noise_clip[0]), before adding it to mu'(s'). Use the eps you are given (drawing your own noise "
               "makes the target impossible to reproduce).")
def test_smoothing_noise_clipped_per_dimension(submission, reference):
    # a wide symmetric box and actions near its centre: a' stays inside [-1, 1], so that no clip to the box
    # (right or wrong) is active and only the noise clip matters
    case = _Case(real_batch(CHEETAH), WIDE, 3, noise_std=torch.tensor([0.6, 0.3, 0.8, 0.4, 0.9, 0.7]),
                 noise_clip=torch.tensor([0.3, 0.1, 0.5, 0.2, 0.6, 0.4]), output_scale=0.02)
    ref_mu, ref_actions, _ = case.target_action(reference.td3_target)
    clipped = ((ref_actions - ref_mu).abs() > case.noise_clip - 1e-6).float().mean(dim=0)
    assert ref_actions.abs().max() < 1 and (clipped > 0.3).all(), "the check's set-up"
    mu, actions, _ = case.target_action(submission.td3_target)
    over = ((actions - mu).abs() > case.noise_clip + 1e-5).any(dim=0)
    if over.any():
        j = int(over.nonzero()[0, 0])
        raise Hint(f"in action dimension {j} the noise added to mu'(s') exceeds noise_clip[{j}]")
    assert_close(actions, ref_actions, rtol=1e-5, atol=1e-6)


@check(exercise="td3_target", points=2, visibility="hidden",
       message="Clip the target action to the box, per dimension, AFTER adding the noise: a' = clamp(mu'(s') + "
               "noise, action_low, action_high) with the bound tensors (not -1 and 1, not the first "
               "dimension's bounds, not [-high, high]). Clipping mu'(s') and then adding the noise lets a' "
               "leave the box.")
def test_target_action_clipped_to_the_box_per_dimension(submission, reference):
    # saturated actions on the box's faces: the noise pushes about half of them out of the box; the noise
    # is small and its clip far away, so that only the clip to the box matters
    case = _box(seed=4, noise_std=torch.full((6,), 0.1), noise_clip=5 * HALF_WIDTH, output_scale=20.0)
    ref_mu, ref_actions, _ = case.target_action(reference.td3_target)
    on_face = ((ref_actions == case.low) | (ref_actions == case.high)).float().mean(dim=0)
    assert (on_face > 0.3).all(), "the check's set-up"
    _, actions, _ = case.target_action(submission.td3_target)
    outside = ((actions < case.low - 1e-6) | (actions > case.high + 1e-6)).any(dim=0)
    if outside.any():
        j = int(outside.nonzero()[0, 0])
        raise Hint(f"the target critics were evaluated at actions outside [action_low, action_high] in "
                   f"dimension {j}")
    assert_close(actions, ref_actions, rtol=1e-5, atol=1e-6)


def _min_case() -> _Case:
    """Two target critics whose order changes from row to row; no smoothing noise (eps = 0)."""
    batch = real_batch(CHEETAH)
    batch = batch._replace(truncated=torch.zeros_like(batch.truncated))  # masking is another check's business
    space = action_space(CHEETAH)
    case = _Case(batch, space, 5, *_noise(space), eps=torch.zeros(batch.action.shape))
    with torch.no_grad():
        q1, q2 = case.critic(batch.next_obs, case.actor(batch.next_obs))
    first_lower = (q1 < q2).float().mean()
    assert 0.2 < first_lower < 0.8, "the check needs critics whose order varies"
    return case


@check(exercise="td3_target", points=2, visibility="hidden",
       message="Clipped double Q-learning: bootstrap from the smaller of the two target critics, "
               "min(Q'_1(s', a'), Q'_2(s', a')), per transition (torch.min(q1, q2) or torch.minimum). The "
               "max, the mean or Q'_1 alone brings back the overestimation TD3 is designed to remove.")
def test_min_of_the_twin_critics(submission, reference):
    case = _min_case()
    y = case.run(submission.td3_target)
    with torch.no_grad():
        a = case.actor(case.batch.next_obs)
        q1, q2 = case.critic(case.batch.next_obs, a)
    mask = GAMMA * (1 - case.batch.terminated)
    wrong = {"max(Q'_1, Q'_2)": torch.max(q1, q2), "the mean of Q'_1 and Q'_2": (q1 + q2) / 2, "Q'_1 only": q1,
             "Q'_2 only": q2}
    for name, q in wrong.items():
        if torch.allclose(y, case.batch.reward + mask * q, rtol=1e-5, atol=1e-5):
            raise Hint(f"your target bootstraps from {name}")
    assert_close(y, case.run(reference.td3_target), rtol=1e-5, atol=1e-5)


@check(exercise="td3_target", points=1, visibility="hidden",
       message="Bootstrap from the target networks at the NEXT state: a' comes from the target actor on "
               "batch.next_obs (plus the clipped noise), and the target critics are evaluated at (s', a'). "
               "Not the stored action batch.action (taken by the exploring online policy at s), not mu'(s).")
def test_target_networks_at_next_state(submission):
    case = _real(CHEETAH, seed=6)
    seen = case.actor_inputs(submission.td3_target)
    if seen is None:
        raise Hint("target_actor was never called: a' starts from the target actor's action at s'")
    assert torch.equal(seen, case.batch.next_obs), "the target actor was not applied to batch.next_obs"
    mu, actions, obs = case.target_action(submission.td3_target)
    assert torch.equal(obs, case.batch.next_obs), "the target critics were not evaluated at s'"
    # whatever the clips, a' is mu'(s') moved by at most the raw smoothing noise
    assert ((actions - mu).abs() <= (case.noise_std * case.eps).abs() + 1e-5).all(), "a' is not mu'(s') + noise"


@check(exercise="td3_target", points=2, visibility="hidden",
       message="Only batch.terminated stops the bootstrap: a terminated row's target is just r, while a "
               "truncated row (the time limit cut the episode) must still bootstrap from min Q'(s', a'). "
               "Masking with terminated or truncated (a `done` flag) is the bug.")
def test_terminated_vs_truncated(submission):
    case = _real(PENDULUM, seed=7)
    y = case.run(submission.td3_target)
    term = case.batch.terminated == 1
    assert_close(y[term], case.batch.reward[term])
    # the time limit is not part of the MDP: clearing the truncated flags must change nothing
    untruncated = case.batch._replace(truncated=torch.zeros_like(case.batch.truncated))
    assert_close(y, case.run(submission.td3_target, untruncated), rtol=0, atol=0)
    assert not torch.allclose(y[~term], case.batch.reward[~term]), "no row bootstraps"


@check(exercise="td3_target", points=4, visibility="hidden", timeout=60, after_others=True,
       message="Inside the course's TD3 (Pendulum-v1, the course's default networks and hyper-parameters, the "
               "reference twin-critic loss, delay rule, actor loss and soft update), your target should make "
               "the greedy policy reach a mean evaluation return of -250 (5 episodes) within 6,000 environment "
               "steps for a majority of 3 seeds.")
def test_td3_learns_pendulum(submission, reference):
    def train(seed):
        return train_td3(PENDULUM, target=submission.td3_target, critic_loss=reference.twin_critic_loss,
                         delay_rule=reference.update_actor_now, actor_loss=reference.ddpg_actor_loss,
                         soft_update=reference.soft_update, config=TD3Config(), loop=pendulum_loop(total_steps=6_000),
                         seed=seed, show_progress=False)

    wins, lines = majority_learns(train, seeds=(0, 1, 2))
    if wins < 2:
        raise Hint("; ".join(lines))


@check(exercise="td3_target", points=1, visibility="public",
       message="y is a float32 tensor, as the docstring says (the batch's rewards are float32): a float64 target "
               "(a NumPy array, a float64 constant) is not, and the loss against a float32 critic would mix dtypes.")
def test_float32(submission):
    case = _real(PENDULUM, seed=0)
    y = submission.td3_target(*case.args(case.actor, case.critic))
    as_target(y, case.batch)
    check_float32(y, "y")
