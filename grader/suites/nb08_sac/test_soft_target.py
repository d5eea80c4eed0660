"""Checks for ``soft_target(batch, next_action, next_log_prob, critic_target, alpha, gamma) -> y``.

Real cases: the course's SquashedGaussianActor samples a' ~ pi(. | s') at a batch's next observations (as
SACAgent does, with the squashed Gaussian of :func:`cases.squash_reference`), and course twin critics are
the targets. The learning checks train the course's SAC with the reference's other functions.
"""

import copy

import torch

from course.replay import OffPolicyConfig
from course.replay import Batch
from course.sac import SACConfig, train_sac
from grader.checks import Hint, check
from grader.suites.common import HALFCHEETAH_RANDOM_RETURN, as_finite, assert_close, check_float32, majority_learns
from grader.suites.continuous import (CHEETAH, PENDULUM, Recorder, action_space, as_target,
                                     check_follows_target_critic, real_batch, twin_critic, with_terminations)
from grader.suites.nb08_sac.cases import policy_case, require_pendulum_learning, squash_reference
from grader.testnets import Twin

GAMMA = 0.99


def _hand_batch() -> Batch:
    return Batch(obs=torch.full((3, 2), 9.0), action=torch.full((3, 2), 9.0), reward=torch.tensor([1.0, -0.5, 2.0]),
                 next_obs=torch.zeros(3, 2), terminated=torch.tensor([0.0, 0.0, 1.0]),
                 truncated=torch.tensor([0.0, 1.0, 0.0]))


HAND_NEXT_ACTION = torch.tensor([[1.0, -1.0], [1.0, 0.5], [3.0, 3.0]])
HAND_NEXT_LOG_PROB = torch.tensor([-1.0, 0.4, 5.0])


@check(exercise="soft_target", points=3, visibility="public",
       message="y = r + gamma * (1 - terminated) * (min(Q'_1, Q'_2)(s', a') - alpha * log pi(a' | s')): the soft "
               "value of s' is the smaller target critic MINUS alpha log pi (the entropy bonus -log pi is added). "
               "Here Q'_1 = 2 a_0 + a_1, Q'_2 = a_0 + 2 a_1, alpha = 0.5, gamma = 0.9. Row 1: a' = (1, -1), log pi "
               "= -1, r = 1: min(1, -1) = -1, soft value -1 + 0.5 = -0.5, y = 1 - 0.45 = 0.55. Row 2 (truncated: "
               "it still bootstraps): a' = (1, 0.5), log pi = 0.4, r = -0.5: min(2.5, 2) - 0.2 = 1.8, y = 1.12. "
               "Row 3 (terminated): y = r = 2.")
def test_hand_computed(submission):
    batch = _hand_batch()
    y = submission.soft_target(batch, HAND_NEXT_ACTION.clone(), HAND_NEXT_LOG_PROB.clone(), Twin(),
                               torch.tensor(0.5), 0.9)
    assert_close(as_finite(as_target(y, batch), "y"), torch.tensor([0.55, 1.12, 2.0]), rtol=1e-5, atol=1e-5)


class _Case:
    """A batch with terminated rows, a' ~ pi(. | s') from a course actor, target twin critics, alpha."""

    def __init__(self, env_id: str, seed: int, alpha: float = 0.3):
        self.batch = with_terminations(real_batch(env_id))
        space = action_space(env_id)
        self.next_action, self.next_log_prob = squash_reference(policy_case(self.batch.next_obs, space, seed))
        self.critic = twin_critic(self.batch.obs.shape[1], space.shape[0], seed + 1)
        self.alpha = alpha

    def args(self, critic=None, grad: bool = False, batch=None, next_log_prob=None):
        lp = self.next_log_prob if next_log_prob is None else next_log_prob
        return (self.batch if batch is None else batch, self.next_action.clone().requires_grad_(grad),
                lp.clone().requires_grad_(grad), copy.deepcopy(self.critic) if critic is None else critic,
                torch.tensor(self.alpha, requires_grad=grad), GAMMA)

    def run(self, fn, **kw) -> torch.Tensor:
        args = self.args(**kw)
        return as_finite(as_target(fn(*args), args[0]), "y").detach()


@check(exercise="soft_target", points=2, visibility="public",
       message="Return one target per transition, a (B,) float32 tensor, computed under torch.no_grad() (or "
               "detached): y is a fixed regression target. No gradient may reach the target critics, the "
               "sampled a' and log pi(a' | s'), or alpha (the temperature is trained by its own loss only). Here "
               "all of them require grad. (This check counts once y is a finite target that follows the target "
               "critics.)")
def test_shape_and_no_gradient(submission):
    case = _Case(PENDULUM, seed=0)
    args = case.args(critic=case.critic, grad=True)
    y = as_finite(as_target(submission.soft_target(*args), case.batch), "y")
    if y.requires_grad:
        raise Hint("y requires grad: compute it under torch.no_grad() (alpha and log pi included)")
    other = as_target(submission.soft_target(*case.args(critic=twin_critic(3, 1, seed=12))), case.batch)
    check_follows_target_critic(y, other.detach(), case.batch)


@check(exercise="soft_target", points=2, visibility="hidden",
       message="Your target differs from SAC's on a batch of real Pendulum transitions (a' and log pi(a' | s') "
               "from a course SquashedGaussianActor, course target twin critics, alpha = 0.3).")
def test_matches_reference_on_pendulum(submission, reference):
    case = _Case(PENDULUM, seed=1)
    assert_close(case.run(submission.soft_target), case.run(reference.soft_target))


@check(exercise="soft_target", points=2, visibility="hidden",
       message="Your target differs from SAC's on a batch of real HalfCheetah transitions (17-dim observations, "
               "6-dim actions, alpha = 0.3).")
def test_matches_reference_on_halfcheetah(submission, reference):
    case = _Case(CHEETAH, seed=2)
    assert_close(case.run(submission.soft_target), case.run(reference.soft_target), rtol=1e-5, atol=1e-4)


@check(exercise="soft_target", points=2, visibility="hidden",
       message="Clipped double Q: bootstrap from the SMALLER target critic, min(Q'_1(s', a'), Q'_2(s', a')), per "
               "transition. The max, the mean or one critic alone brings back the overestimation the twins remove.")
def test_min_of_the_twin_critics(submission):
    case = _Case(CHEETAH, seed=8, alpha=0.0)  # a seed whose critics' order varies about half the rows
    batch = case.batch._replace(terminated=torch.zeros_like(case.batch.terminated))
    y = case.run(submission.soft_target, batch=batch)
    with torch.no_grad():
        q1, q2 = case.critic(batch.next_obs, case.next_action)
    assert 0.2 < float((q1 < q2).float().mean()) < 0.8, "the check needs critics whose order varies"
    wrong = {"max(Q'_1, Q'_2)": torch.max(q1, q2), "the mean of Q'_1 and Q'_2": (q1 + q2) / 2,
             "Q'_1 only": q1, "Q'_2 only": q2}
    for name, q in wrong.items():
        if torch.allclose(y, batch.reward + GAMMA * q, atol=1e-5):
            raise Hint(f"your target bootstraps from {name}")
    assert_close(y, batch.reward + GAMMA * torch.min(q1, q2), atol=1e-5)


@check(exercise="soft_target", points=2, visibility="hidden",
       message="The entropy term: the soft value is min Q' - alpha * log pi(a' | s'), so y falls by gamma * alpha "
               "per unit of log pi on every row that did not terminate (a likelier a' means less entropy, less "
               "bonus). Adding alpha log pi, forgetting alpha, or dropping the term shows here.")
def test_entropy_term_sign_and_scale(submission):
    case = _Case(PENDULUM, seed=4, alpha=0.3)
    y = case.run(submission.soft_target)
    y_up = case.run(submission.soft_target, next_log_prob=case.next_log_prob + 1.0)
    alive = case.batch.terminated == 0
    slope = (y_up - y)[alive]
    assert_close(slope, torch.full_like(slope, -GAMMA * 0.3), rtol=1e-3, atol=1e-4)


@check(exercise="soft_target", points=2, visibility="hidden",
       message="Bootstrap at the NEXT state with the sampled next action: the target critics are evaluated at "
               "(batch.next_obs, next_action), where next_action ~ pi(. | s') from the current policy (SAC has no "
               "target actor). Not the stored batch.action, not batch.obs.")
def test_critics_at_next_state_and_sampled_action(submission):
    case = _Case(CHEETAH, seed=5)
    critic = copy.deepcopy(case.critic)
    calls = Recorder(critic.q1, critic.q2)
    submission.soft_target(*case.args(critic=critic))
    for q in (critic.q1, critic.q2):
        obs, action = calls.inputs(q, 0), calls.inputs(q, 1)
        if obs is None:
            raise Hint("one of the target critics was never called: y takes the min of Q'_1 and Q'_2")
        n = len(case.batch.reward)
        assert torch.equal(obs[:n], case.batch.next_obs), "the target critics were not evaluated at batch.next_obs"
        assert torch.allclose(action[:n], case.next_action), "the target critics were not evaluated at next_action"


@check(exercise="soft_target", points=2, visibility="hidden",
       message="Only batch.terminated stops the bootstrap: a terminated row's target is just r, while a truncated "
               "row (the time limit cut the episode) still bootstraps from the soft value of s'. Masking with "
               "terminated or truncated (a `done` flag) is the bug.")
def test_terminated_vs_truncated(submission):
    case = _Case(PENDULUM, seed=6)
    y = case.run(submission.soft_target)
    term = case.batch.terminated == 1
    assert_close(y[term], case.batch.reward[term])
    untruncated = case.batch._replace(truncated=torch.zeros_like(case.batch.truncated))
    assert_close(y, case.run(submission.soft_target, batch=untruncated), rtol=0, atol=0)
    assert not torch.allclose(y[~term], case.batch.reward[~term]), "no row bootstraps"


@check(exercise="soft_target", points=4, visibility="hidden", timeout=60, after_others=True,
       message="Inside the course's SAC (Pendulum-v1, the course's default networks and hyper-parameters, the "
               "reference sampler, actor loss, temperature loss and soft update), your target should make the "
               "policy's squashed mean reach a mean evaluation return of -250 (5 episodes) within 8,000 "
               "environment steps for a majority of 3 seeds.")
def test_sac_learns_pendulum(submission, reference):
    """Budget: cases.pendulum_loop (the reference reached -250 at 3000-4500 steps on seeds 0-9)."""
    require_pendulum_learning(reference, 8_000, target=submission.soft_target)


@check(exercise="soft_target", points=3, visibility="hidden", timeout=400, after_others=True, tier="extended",
       message="[extended tier] Inside the course's SAC on HalfCheetah-v5 (default networks, tau = 0.005, the "
               "reference sampler, actor loss, temperature loss and soft update), your target should beat a random "
               "policy's return by 600 (one 1000-step evaluation episode) within 30,000 environment steps for a "
               "majority of 3 seeds.")
def test_sac_learns_halfcheetah(submission, reference):
    """Budget: measured with the reference on seed 0 only (one run of 20k steps, 144 s of CPU at load 5-7):
    one-episode evaluations every 2k steps -8, -194, 16, -12, 123, 54, 85, 479, so random + 600 = 300 came at 16k.
    Seeds 1 and 2 were not measured; the check gives every seed 30k steps for that reason."""
    def train(seed):
        loop = OffPolicyConfig(total_steps=30_000, stop_at=HALFCHEETAH_RANDOM_RETURN + 600, eval_every=2_000,
                          eval_episodes=1)
        return train_sac(CHEETAH, sample=reference.squashed_gaussian_sample, target=submission.soft_target,
                         actor_loss=reference.sac_actor_loss, temperature_loss=reference.temperature_loss,
                         soft_update=reference.soft_update, config=SACConfig(hidden=(128, 128), tau=0.005),
                         loop=loop, seed=seed, show_progress=False)

    wins, lines = majority_learns(train, seeds=(0, 1, 2))
    if wins < 2:
        raise Hint("; ".join(lines))


@check(exercise="soft_target", points=1, visibility="public",
       message="y is a float32 tensor, as the docstring says (the batch's rewards are float32): a float64 target "
               "(a NumPy array, a float64 constant) is not, and the loss against a float32 critic would mix dtypes.")
def test_float32(submission):
    case = _Case(PENDULUM, seed=0)
    y = submission.soft_target(*case.args())
    as_target(y, case.batch)
    check_float32(y, "y")
