"""Checks for ``sac_actor_loss(batch, action, log_prob, critic, alpha) -> loss``.

``action`` and ``log_prob`` come in as tensors that require grad (in the real cases they are computed from a
course SquashedGaussianActor, so the loss's gradient reaches its parameters through them, as in SACAgent);
``alpha`` requires grad too, and must receive none.
"""

import copy

import torch

from grader.checks import Hint, check
from grader.suites.common import assert_close
from grader.suites.continuous import CHEETAH, PENDULUM, action_space, real_batch, twin_critic
from grader.suites.nb08_sac.cases import grad_of, policy_case, sac_actor, scalar
from course.replay import Batch
from grader.testnets import Twin


def _hand():
    batch = Batch(obs=torch.zeros(2, 2), action=torch.full((2, 2), 7.0), reward=torch.zeros(2),
                  next_obs=torch.zeros(2, 2), terminated=torch.zeros(2), truncated=torch.zeros(2))
    t = dict(action=torch.tensor([[1.0, -1.0], [0.5, 1.0]], requires_grad=True),
             log_prob=torch.tensor([-1.0, 0.2], requires_grad=True), alpha=torch.tensor(0.5, requires_grad=True))
    return batch, t


@check(exercise="sac_actor_loss", points=3, visibility="public",
       message="L = mean_i (alpha * log pi(a_i | s_i) - min(Q_1, Q_2)(s_i, a_i)) with the policy's fresh sample "
               "a_i (the `action` argument, not batch.action) and alpha held constant. Here Q_1 = 2 a_0 + a_1, "
               "Q_2 = a_0 + 2 a_1, alpha = 0.5. Row 1: a = (1, -1), log pi = -1: 0.5 * -1 - min(1, -1) = 0.5. Row 2: "
               "a = (0.5, 1), log pi = 0.2: 0.1 - min(2, 2.5) = -1.9. L = -0.7, with dL/dlog pi = alpha / B = "
               "(0.25, 0.25), dL/da = (-0.5, -1) and (-1, -0.5) (minus the gradient of the smaller critic, over "
               "B), and dL/dalpha = 0: alpha is trained by the temperature loss, not by this one (detach it).")
def test_hand_computed(submission):
    batch, t = _hand()
    loss = scalar(submission.sac_actor_loss(batch, t["action"], t["log_prob"], Twin(), t["alpha"]))
    loss.backward()
    assert abs(loss.item() + 0.7) < 1e-5, f"L = {loss.item():.4f}, expected -0.7"
    if grad_of(t["alpha"]).abs().item() > 1e-7:
        raise Hint(f"alpha received the gradient {grad_of(t['alpha']).item():.3f}: use alpha.detach() (or a float) "
                   "in the actor loss, or minimising it would also move the temperature")
    assert torch.allclose(grad_of(t["log_prob"]), torch.tensor([0.25, 0.25]), atol=1e-6), \
        f"dL/dlog pi = {grad_of(t['log_prob']).tolist()}, expected [0.25, 0.25]"
    assert torch.allclose(grad_of(t["action"]), torch.tensor([[-0.5, -1.0], [-1.0, -0.5]]), atol=1e-6), \
        f"dL/da = {grad_of(t['action']).tolist()}, expected [[-0.5, -1.0], [-1.0, -0.5]]"


class _Case:
    """Real observations, a reparameterised sample from a course actor (with gradient into it), twin critics."""

    def __init__(self, env_id: str, seed: int, alpha: float = 0.2):
        self.batch, self.space = real_batch(env_id), action_space(env_id)
        self.seed, self.alpha = seed, alpha
        self.critic = twin_critic(self.batch.obs.shape[1], self.space.shape[0], seed + 1)

    def run(self, fn):
        """(loss, gradient on each actor parameter, gradient on alpha) of ``fn`` on fresh copies."""
        actor = sac_actor(self.batch.obs.shape[1], self.space, self.seed)
        mean, log_std = actor(self.batch.obs)
        eps = policy_case(self.batch.obs, self.space, self.seed).eps
        u = mean + log_std.exp() * eps  # the squashed Gaussian (cases.squash_reference, with gradient)
        hw, center = actor.half_width, actor.center
        action = center + hw * torch.tanh(u)
        log_prob = (-0.5 * eps ** 2 - log_std - 0.9189385 - torch.log(hw)
                    - 2 * (0.6931472 - u - torch.nn.functional.softplus(-2 * u))).sum(-1)
        alpha = torch.tensor(self.alpha, requires_grad=True)
        loss = scalar(fn(self.batch, action, log_prob, copy.deepcopy(self.critic), alpha))
        loss.backward()
        return loss.detach(), [grad_of(p) for p in actor.parameters()], grad_of(alpha)


@check(exercise="sac_actor_loss", points=2, visibility="public",
       message="The gradient must reach the actor through BOTH the sampled action (via Q) and log pi (via the "
               "entropy term): use the `action` and `log_prob` you are given, without detach() or "
               "torch.no_grad(), and evaluate the critics at (batch.obs, action). Here they come from a course "
               "actor on real Pendulum observations, and its parameters must receive a gradient from each term.")
def test_gradient_reaches_the_actor(submission):
    case = _Case(PENDULUM, seed=0)
    _, grads, _ = case.run(submission.sac_actor_loss)
    if sum(float(g.abs().sum()) for g in grads) == 0:
        raise Hint("no gradient reached the actor's parameters: the loss must use `action` and `log_prob` as given")
    # with alpha = 0 only the critic term remains: the gradient through the action must exist on its own
    _, grads_q, _ = _Case(PENDULUM, seed=0, alpha=0.0).run(submission.sac_actor_loss)
    if sum(float(g.abs().sum()) for g in grads_q) == 0:
        raise Hint("with alpha = 0 no gradient reached the actor: evaluate the critics at the sampled `action` "
                   "(not batch.action, not action.detach())")


@check(exercise="sac_actor_loss", points=3, visibility="hidden",
       message="On real HalfCheetah observations (a course SquashedGaussianActor and twin critics, alpha = 0.2) "
               "your loss, or the gradient it sends into the actor, differs from SAC's: mean over the batch of "
               "alpha log pi - min(Q_1, Q_2) at the sampled actions.")
def test_matches_reference_on_halfcheetah(submission, reference):
    case = _Case(CHEETAH, seed=2)
    loss, grads, _ = case.run(submission.sac_actor_loss)
    ref_loss, ref_grads, _ = case.run(reference.sac_actor_loss)
    assert_close(loss, ref_loss, rtol=1e-5, atol=1e-5)
    for g, r in zip(grads, ref_grads):
        assert_close(g, r, rtol=1e-4, atol=1e-6)


@check(exercise="sac_actor_loss", points=2, visibility="hidden",
       message="Ascend the SMALLER of the two critics, min(Q_1, Q_2)(s, a), per row, as in the critic's target "
               "(Haarnoja et al. 2018b; Spinning Up): the max or the mean would let the actor exploit the critic "
               "that overestimates.")
def test_min_of_the_twin_critics(submission, reference):
    case = _Case(CHEETAH, seed=3, alpha=0.0)
    loss, _, _ = case.run(submission.sac_actor_loss)
    ref_loss, _, _ = case.run(reference.sac_actor_loss)
    assert_close(loss, ref_loss, rtol=1e-5, atol=1e-5)


@check(exercise="sac_actor_loss", points=2, visibility="hidden",
       message="alpha is a constant in the actor's loss: detach it (alpha.detach(), or alpha.item()). Without it "
               "the actor's backward also sends mean(log pi) into the temperature, which its own loss should set.")
def test_alpha_detached(submission):
    _, _, g_alpha = _Case(CHEETAH, seed=4, alpha=0.5).run(submission.sac_actor_loss)
    assert float(g_alpha.abs()) < 1e-7, f"alpha received the gradient {float(g_alpha):.4f}"


@check(exercise="sac_actor_loss", points=1, visibility="hidden",
       message="The critics must be evaluated at the policy's own sampled action on batch.obs: the stored "
               "batch.action was taken by an older policy and carries no gradient into the actor.")
def test_uses_the_sampled_action(submission, reference):
    batch = real_batch(PENDULUM)
    critic = twin_critic(3, 1, seed=5)
    action = torch.rand(len(batch.reward), 1) * 4 - 2
    log_prob = torch.randn(len(batch.reward))
    loss = scalar(submission.sac_actor_loss(batch, action, log_prob, copy.deepcopy(critic), torch.tensor(0.1)))
    ref = reference.sac_actor_loss(batch, action, log_prob, copy.deepcopy(critic), torch.tensor(0.1))
    assert_close(loss.detach(), ref.detach(), rtol=1e-5, atol=1e-5)
