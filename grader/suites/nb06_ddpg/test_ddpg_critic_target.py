"""Checks for ``ddpg_critic_target(batch, target_actor, target_critic, gamma) -> y``."""

import copy

import torch

from course.ddpg import train_ddpg
from course.replay import Batch
from grader.checks import Hint, check
from grader.suites.common import as_finite, assert_close, check_float32, majority_learns
from grader.suites.continuous import (CHEETAH, PENDULUM, Recorder, action_space, actor, as_target,
                                     check_follows_target_critic, critic, pendulum_loop, real_batch, with_terminations)
from grader.testnets import FirstPlusThreeA, TwiceFirst

GAMMA = 0.99


def _case(env_id: str, seed: int = 0):
    """A real batch with hand-set terminated rows and a target actor and critic (trainable, so that a
    target computed with autograd on shows)."""
    batch = with_terminations(real_batch(env_id))
    obs_dim, act_dim = batch.obs.shape[1], batch.action.shape[1]
    return batch, actor(obs_dim, action_space(env_id), seed), critic(obs_dim, act_dim, seed + 1)


def _both(submission, reference, batch, target_actor, target_critic):
    ref = reference.ddpg_critic_target(batch, copy.deepcopy(target_actor), copy.deepcopy(target_critic), GAMMA)
    y = as_target(submission.ddpg_critic_target(batch, target_actor, target_critic, GAMMA), batch)
    return y.detach(), ref


@check(exercise="ddpg_critic_target", points=2, visibility="public",
       message="y = r + gamma * (1 - terminated) * Q'(s', mu'(s')). With mu'(s') = 2 s'_0, Q'(s', a) = s'_0 + 3a "
               "and gamma = 0.9: from s' = (0.5, 1) with r = 1, y = 1 + 0.9 * (0.5 + 3 * 1) = 4.15; a truncated "
               "row still bootstraps (s' = (-1, 0), r = 0: y = -6.3); a terminated row is just r (2).")
def test_hand_computed(submission):
    batch = Batch(obs=torch.full((3, 2), 9.0), action=torch.zeros(3, 1), reward=torch.tensor([1.0, 0.0, 2.0]),
                  next_obs=torch.tensor([[0.5, 1.0], [-1.0, 0.0], [0.3, 0.3]]),
                  terminated=torch.tensor([0.0, 0.0, 1.0]), truncated=torch.tensor([0.0, 1.0, 0.0]))
    y = as_target(submission.ddpg_critic_target(batch, TwiceFirst(), FirstPlusThreeA(), 0.9), batch)
    assert_close(y.detach(), torch.tensor([4.15, -6.3, 2.0]))


@check(exercise="ddpg_critic_target", points=1, visibility="public",
       message="Return one target per transition: a (B,) float32 tensor, that does not require grad. "
               "Compute it under torch.no_grad() (or detach it): y is a fixed regression target, and no "
               "gradient may reach the target networks. (This check counts once y is a finite target that "
               "follows the target networks.)")
def test_shape_and_no_gradient(submission):
    batch, target_actor, target_critic = _case(PENDULUM)
    y = as_finite(as_target(submission.ddpg_critic_target(batch, target_actor, target_critic, GAMMA), batch), "y")
    assert not y.requires_grad, "y requires grad"
    online = critic(3, 1, seed=5)
    torch.nn.functional.mse_loss(online(batch.obs, batch.action), y).backward()
    assert all(p.grad is None for net in (target_actor, target_critic) for p in net.parameters())
    # a y without gradient counts only if it is a target: it must follow the target critic
    other = as_target(submission.ddpg_critic_target(batch, target_actor, critic(3, 1, seed=11), GAMMA), batch)
    check_follows_target_critic(y, other.detach(), batch)


@check(exercise="ddpg_critic_target", points=2, visibility="hidden",
       message="Your target differs from y = r + gamma * (1 - terminated) * Q'(s', mu'(s')) on a batch of real "
               "Pendulum transitions (course networks).")
def test_matches_reference_on_pendulum(submission, reference):
    y, ref = _both(submission, reference, *_case(PENDULUM))
    assert_close(y, ref, rtol=1e-5, atol=1e-5)


@check(exercise="ddpg_critic_target", points=2, visibility="hidden",
       message="Your target differs from y = r + gamma * (1 - terminated) * Q'(s', mu'(s')) on a batch of real "
               "HalfCheetah transitions (17-dim observations, 6-dim actions; course networks).")
def test_matches_reference_on_halfcheetah(submission, reference):
    y, ref = _both(submission, reference, *_case(CHEETAH, seed=3))
    assert_close(y, ref, rtol=1e-5, atol=1e-5)


@check(exercise="ddpg_critic_target", points=1, visibility="hidden",
       message="Bootstrap from the target networks at the NEXT state: a' = mu'(s') with the target actor on "
               "batch.next_obs, then Q'(s', a') with the target critic. Not the stored action batch.action "
               "(taken by the exploring online policy at s), not mu'(s) on batch.obs.")
def test_target_networks_at_next_state(submission):
    batch, target_actor, target_critic = _case(CHEETAH, seed=6)
    calls = Recorder(target_actor, target_critic)
    y = submission.ddpg_critic_target(batch, target_actor, target_critic, GAMMA)
    seen_obs = calls.inputs(target_actor, 0)
    if seen_obs is None:
        raise Hint("target_actor was never called: a' is the target actor's action at s'")
    assert torch.equal(seen_obs, batch.next_obs), "the target actor was not applied to batch.next_obs"
    critic_obs, critic_action = calls.inputs(target_critic, 0), calls.inputs(target_critic, 1)
    if critic_obs is None:
        raise Hint("target_critic was never called")
    assert torch.equal(critic_obs, batch.next_obs), "the target critic was not evaluated at s'"
    with torch.no_grad():
        assert_close(critic_action, target_actor(batch.next_obs))
    as_finite(as_target(y, batch), "y")  # and the call returned a target


@check(exercise="ddpg_critic_target", points=2, visibility="hidden",
       message="Only batch.terminated stops the bootstrap: a terminated row's target is just r, while a "
               "truncated row (the time limit cut the episode) must still bootstrap from Q'(s', mu'(s')). "
               "Masking with terminated or truncated (a `done` flag) is the bug.")
def test_terminated_vs_truncated(submission):
    batch, target_actor, target_critic = _case(PENDULUM, seed=7)
    y = as_target(submission.ddpg_critic_target(batch, target_actor, target_critic, GAMMA), batch).detach()
    term = batch.terminated == 1
    assert_close(y[term], batch.reward[term])
    # the time limit is not part of the MDP: clearing the truncated flags must change nothing
    untruncated = batch._replace(truncated=torch.zeros_like(batch.truncated))
    assert_close(y, submission.ddpg_critic_target(untruncated, target_actor, target_critic, GAMMA).detach(),
                 rtol=0, atol=0)
    assert not torch.allclose(y[~term], batch.reward[~term]), "no row bootstraps"


@check(exercise="ddpg_critic_target", points=4, visibility="hidden", timeout=60, after_others=True,
       message="Inside the course's DDPG (Pendulum-v1, the course's default networks and hyper-parameters, "
               "the reference OU noise, actor loss and soft update), your target should make the greedy "
               "policy reach a mean evaluation return of -250 (5 episodes) within 5,000 environment steps "
               "for a majority of 3 seeds.")
def test_ddpg_learns_pendulum(submission, reference):
    def train(seed):
        return train_ddpg(PENDULUM, ou_step=reference.ou_noise_step, soft_update=reference.soft_update,
                          critic_target=submission.ddpg_critic_target, actor_loss=reference.ddpg_actor_loss,
                          loop=pendulum_loop(total_steps=5_000), seed=seed, show_progress=False)

    wins, lines = majority_learns(train, seeds=(0, 1, 2))
    if wins < 2:
        raise Hint("; ".join(lines))


@check(exercise="ddpg_critic_target", points=1, visibility="public",
       message="y is a float32 tensor, as the docstring says (the batch's rewards are float32): a float64 target "
               "(a NumPy array, a float64 constant) is not, and the loss against a float32 critic would mix dtypes.")
def test_float32(submission):
    batch, target_actor, target_critic = _case(PENDULUM)
    y = submission.ddpg_critic_target(batch, target_actor, target_critic, GAMMA)
    as_target(y, batch)
    check_float32(y, "y")
