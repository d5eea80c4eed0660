"""Realistic wrong answers, and correct ones written differently, for notebook 08 (SAC).

Each bug names the checks that must catch it (see test_buggy_answers.py); the public checks among them
are what a student sees in the notebook's ``check()``.
"""

NOTEBOOK = "08_sac"
PRELUDE = ("import math\n\nimport numpy as np\nimport torch\nimport torch.nn.functional as F\n\n"
           "from course.replay import Batch\n\n")


def _sample(u: str = "mean + log_std.exp() * eps", log_det: str = "torch.log(hw) + 2 * (math.log(2) - u - F.softplus(-2 * u))",
            action: str = "center + hw * torch.tanh(u)", reduce: str = "(gaussian - log_det).sum(dim=-1)",
            center: str = "(action_high + action_low) / 2", hw: str = "(action_high - action_low) / 2") -> str:
    """The reference sampler with one expression replaced."""
    return f"""
def squashed_gaussian_sample(mean, log_std, eps, action_low, action_high):
    u = {u}
    center, hw = {center}, {hw}
    action = {action}
    gaussian = -0.5 * eps ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    log_det = {log_det}
    return action, {reduce}
"""


def _target(soft: str = "torch.min(q1, q2) - alpha * next_log_prob", mask: str = "(1.0 - batch.terminated)",
            no_grad: bool = True, critic_args: str = "batch.next_obs, next_action") -> str:
    body = f"""
    q1, q2 = critic_target({critic_args})
    return batch.reward + gamma * {mask} * ({soft})
"""
    if no_grad:
        body = "with torch.no_grad():" + body.replace("\n    ", "\n        ")
    return ("def soft_target(batch, next_action, next_log_prob, critic_target, alpha, gamma):\n    "
            + body.strip() + "\n")


def _actor(q: str = "torch.min(q1, q2)", alpha: str = "alpha.detach()", action: str = "action",
           log_prob: str = "log_prob") -> str:
    return f"""
def sac_actor_loss(batch, action, log_prob, critic, alpha):
    q1, q2 = critic(batch.obs, {action})
    return ({alpha} * {log_prob} - {q}).mean()
"""


def _temperature(expr: str = "-(log_alpha * (log_prob.detach() + target_entropy)).mean()") -> str:
    return f"""
def temperature_loss(log_alpha, log_prob, target_entropy):
    return {expr}
"""


ALL = "ALL"

SAMPLE_MATCH = {"test_matches_torch_on_pendulum", "test_matches_torch_on_halfcheetah"}

BUGS = [
    # -------------------------------------------------- squashed_gaussian_sample
    ("squashed_gaussian_sample", "no tanh correction (the Gaussian's log-density of u)",
     _sample(log_det="torch.log(hw) + 0 * u"), {"test_density_integrates_to_one", "test_hand_computed", *SAMPLE_MATCH}),
    ("squashed_gaussian_sample", "no correction at all (neither tanh nor the half-width)",
     _sample(log_det="0 * u"), {"test_density_integrates_to_one", "test_hand_computed", *SAMPLE_MATCH}),
    ("squashed_gaussian_sample", "half-width left out of the log-density",
     _sample(log_det="2 * (math.log(2) - u - F.softplus(-2 * u))"),  # the hand case's log 2 + log 0.5 cancel
     {"test_density_integrates_to_one", "test_matches_torch_on_pendulum", "test_asymmetric_box_per_dimension"}),
    ("squashed_gaussian_sample", "tanh correction added instead of subtracted",
     _sample(reduce="(gaussian + log_det).sum(dim=-1)"),
     {"test_density_integrates_to_one", "test_hand_computed", *SAMPLE_MATCH}),
    ("squashed_gaussian_sample", "log-probability summed over the batch too (a scalar)",
     _sample(reduce="(gaussian - log_det).sum()"), ALL),
    ("squashed_gaussian_sample", "log-probability not summed over dimensions ((B, act_dim))",
     _sample(reduce="gaussian - log_det"), ALL),
    ("squashed_gaussian_sample", "mean over dimensions instead of the sum",
     _sample(reduce="(gaussian - log_det).mean(dim=-1)"),
     {"test_sum_over_dimensions", "test_hand_computed", "test_matches_torch_on_halfcheetah"}),
    ("squashed_gaussian_sample", "naive log(1 - tanh(u)^2): -inf where tanh saturates",
     _sample(log_det="torch.log(hw) + torch.log(1 - torch.tanh(u) ** 2)"), {"test_stable_when_saturated"}),
    ("squashed_gaussian_sample", "log(1 - tanh^2 + 1e-6): finite but wrong where tanh saturates",
     _sample(log_det="torch.log(hw) + torch.log(1 - torch.tanh(u) ** 2 + 1e-6)"), {"test_stable_when_saturated"}),
    ("squashed_gaussian_sample", "sample detached (no reparameterisation)",
     _sample(u="(mean + log_std.exp() * eps).detach()"), {"test_reparameterised"}),
    ("squashed_gaussian_sample", "torch.distributions sample() instead of rsample()", """
def squashed_gaussian_sample(mean, log_std, eps, action_low, action_high):
    dist = torch.distributions.Normal(mean, log_std.exp())
    u = mean.detach() + log_std.exp().detach() * eps  # the same numbers as dist.sample() with this eps
    center, hw = (action_high + action_low) / 2, (action_high - action_low) / 2
    log_prob = dist.log_prob(u) - torch.log(hw) - 2 * (math.log(2) - u - F.softplus(-2 * u))
    return center + hw * torch.tanh(u), log_prob.sum(-1)
""", {"test_reparameterised"}),
    ("squashed_gaussian_sample", "std = log_std (forgot the exp)", _sample(u="mean + log_std * eps"),
     {"test_hand_computed", "test_density_integrates_to_one", *SAMPLE_MATCH}),
    ("squashed_gaussian_sample", "tanh without scaling to the box", _sample(action="torch.tanh(u)"),
     {"test_hand_computed", "test_density_integrates_to_one", "test_matches_torch_on_pendulum",
      "test_asymmetric_box_per_dimension"}),
    ("squashed_gaussian_sample", "scaled by high only ([-high, high], no center)",
     _sample(center="0 * action_high", hw="action_high"),
     {"test_hand_computed", "test_asymmetric_box_per_dimension"}),
    ("squashed_gaussian_sample", "the first dimension's bounds for all dimensions",
     _sample(center="(action_high[0] + action_low[0]) / 2", hw="(action_high[0] - action_low[0]) / 2"),
     {"test_hand_computed", "test_asymmetric_box_per_dimension"}),
    # -------------------------------------------------- soft_target
    ("soft_target", "entropy term with the wrong sign (+ alpha log pi)",
     _target(soft="torch.min(q1, q2) + alpha * next_log_prob"),
     {"test_hand_computed", "test_entropy_term_sign_and_scale", "test_matches_reference_on_pendulum"}),
    ("soft_target", "no entropy term (TD3's target without smoothing)", _target(soft="torch.min(q1, q2)"),
     {"test_hand_computed", "test_entropy_term_sign_and_scale"}),
    ("soft_target", "log pi without alpha", _target(soft="torch.min(q1, q2) - next_log_prob"),
     {"test_hand_computed", "test_entropy_term_sign_and_scale"}),
    ("soft_target", "max over the twin critics", _target(soft="torch.max(q1, q2) - alpha * next_log_prob"),
     {"test_hand_computed", "test_min_of_the_twin_critics"}),
    ("soft_target", "mean of the twin critics", _target(soft="(q1 + q2) / 2 - alpha * next_log_prob"),
     {"test_hand_computed", "test_min_of_the_twin_critics"}),
    ("soft_target", "Q'_1 only", _target(soft="q1 - alpha * next_log_prob"),
     {"test_hand_computed", "test_min_of_the_twin_critics"}),
    ("soft_target", "done = terminated or truncated",
     _target(mask="(1.0 - torch.maximum(batch.terminated, batch.truncated))"),
     {"test_hand_computed", "test_terminated_vs_truncated"}),
    ("soft_target", "alpha and the critics not detached (no torch.no_grad)", _target(no_grad=False),
     {"test_shape_and_no_gradient"}),
    ("soft_target", "critics evaluated at the stored action", _target(critic_args="batch.next_obs, batch.action"),
     {"test_hand_computed", "test_critics_at_next_state_and_sampled_action", "test_matches_reference_on_halfcheetah"}),
    ("soft_target", "critics evaluated at s instead of s'", _target(critic_args="batch.obs, next_action"),
     {"test_critics_at_next_state_and_sampled_action", "test_matches_reference_on_halfcheetah"}),
    ("soft_target", "entropy bonus outside the discount", """
def soft_target(batch, next_action, next_log_prob, critic_target, alpha, gamma):
    with torch.no_grad():
        q1, q2 = critic_target(batch.next_obs, next_action)
        return batch.reward - alpha * next_log_prob + gamma * (1 - batch.terminated) * torch.min(q1, q2)
""", {"test_hand_computed", "test_entropy_term_sign_and_scale", "test_terminated_vs_truncated"}),
    # -------------------------------------------------- sac_actor_loss
    ("sac_actor_loss", "alpha not detached", _actor(alpha="alpha"), {"test_hand_computed", "test_alpha_detached"}),
    ("sac_actor_loss", "entropy term with the wrong sign", _actor(log_prob="-log_prob"),
     {"test_hand_computed", "test_matches_reference_on_halfcheetah"}),
    ("sac_actor_loss", "maximises the loss (signs of both terms flipped)", """
def sac_actor_loss(batch, action, log_prob, critic, alpha):
    q1, q2 = critic(batch.obs, action)
    return (torch.min(q1, q2) - alpha.detach() * log_prob).mean()
""", {"test_hand_computed", "test_matches_reference_on_halfcheetah"}),
    ("sac_actor_loss", "critics at the stored batch.action", _actor(action="batch.action"),
     {"test_hand_computed", "test_gradient_reaches_the_actor", "test_uses_the_sampled_action"}),
    ("sac_actor_loss", "action detached (no gradient through Q)", _actor(action="action.detach()"),
     {"test_hand_computed", "test_gradient_reaches_the_actor"}),
    ("sac_actor_loss", "max of the twin critics", _actor(q="torch.max(q1, q2)"),
     {"test_hand_computed", "test_min_of_the_twin_critics"}),
    ("sac_actor_loss", "sum over the batch instead of the mean", """
def sac_actor_loss(batch, action, log_prob, critic, alpha):
    q1, q2 = critic(batch.obs, action)
    return (alpha.detach() * log_prob - torch.min(q1, q2)).sum()
""", {"test_hand_computed", "test_matches_reference_on_halfcheetah"}),
    # -------------------------------------------------- temperature_loss
    ("temperature_loss", "gradient sign flipped (the slide's intuition taken literally)",
     _temperature("(log_alpha * (log_prob.detach() + target_entropy)).mean()"),
     {"test_gradient_sign", "test_gradient_on_real_samples"}),
    ("temperature_loss", "log pi not detached (moves the policy)",
     _temperature("-(log_alpha * (log_prob + target_entropy)).mean()"), {"test_does_not_move_the_policy"}),
    ("temperature_loss", "entropy and target subtracted the wrong way round",
     _temperature("-(log_alpha * (-log_prob.detach() - target_entropy)).mean()"),
     {"test_gradient_sign", "test_gradient_on_real_samples"}),
    ("temperature_loss", "target entropy with the wrong sign (+dim(A))",
     _temperature("-(log_alpha * (log_prob.detach() - target_entropy)).mean()"),
     {"test_gradient_sign", "test_gradient_on_real_samples", "test_zero_gradient_at_the_target"}),
    ("temperature_loss", "sum over the batch instead of the mean",
     _temperature("-(log_alpha * (log_prob.detach() + target_entropy)).sum()"),
     {"test_gradient_sign", "test_gradient_on_real_samples"}),
    ("temperature_loss", "a fixed target of -1 whatever target_entropy says",
     _temperature("-(log_alpha * (log_prob.detach() - 1.0)).mean()"),
     {"test_gradient_on_real_samples", "test_zero_gradient_at_the_target"}),
    # -------------------------------------------------- non-answers (ALL: every check fails)
    ("squashed_gaussian_sample", "returns None", "def squashed_gaussian_sample(mean, log_std, eps, action_low, "
     "action_high):\n    pass\n", ALL),
    ("squashed_gaussian_sample", "returns nan", """
def squashed_gaussian_sample(mean, log_std, eps, action_low, action_high):
    return mean * float("nan"), (mean * float("nan")).sum(-1)
""", ALL),
    ("soft_target", "returns None", "def soft_target(batch, next_action, next_log_prob, critic_target, alpha, "
     "gamma):\n    pass\n", ALL),
    ("soft_target", "returns the rewards alone", "def soft_target(batch, next_action, next_log_prob, "
     "critic_target, alpha, gamma):\n    return batch.reward\n", ALL),
    ("sac_actor_loss", "returns None", "def sac_actor_loss(batch, action, log_prob, critic, alpha):\n    pass\n", ALL),
    ("sac_actor_loss", "returns nan", """
def sac_actor_loss(batch, action, log_prob, critic, alpha):
    return float("nan") * log_prob.mean()
""", ALL),
    ("temperature_loss", "returns None", "def temperature_loss(log_alpha, log_prob, target_entropy):\n    pass\n",
     ALL),
    ("temperature_loss", "returns zero times log_alpha",
     _temperature("0 * log_alpha"), ALL),
]

CORRECT = [
    ("squashed_gaussian_sample", """
def squashed_gaussian_sample(mean, log_std, eps, action_low, action_high):
    # torch's own distributions; cache_size=1 keeps u, so that log_prob never inverts a saturated tanh
    D = torch.distributions
    tanh = D.TanhTransform(cache_size=1)
    affine = D.AffineTransform((action_high + action_low) / 2, (action_high - action_low) / 2, event_dim=1,
                               cache_size=1)
    dist = D.TransformedDistribution(D.Independent(D.Normal(mean, log_std.exp()), 1), [tanh, affine])
    action = affine(tanh(mean + log_std.exp() * eps))
    return action, dist.log_prob(action)
"""),
    ("squashed_gaussian_sample", """
def squashed_gaussian_sample(mean, log_std, eps, action_low, action_high):
    std = torch.exp(log_std)
    u = mean + std * eps
    scale = (action_high - action_low) / 2
    log_normal = torch.distributions.Normal(mean, std).log_prob(u)
    # log(1 - tanh(u)^2) = log(4) - 2 |u| - 2 log(1 + exp(-2 |u|)), stable for large |u|
    log_one_minus_tanh2 = math.log(4.0) - 2 * u.abs() - 2 * torch.log1p(torch.exp(-2 * u.abs()))
    log_prob = (log_normal - torch.log(scale) - log_one_minus_tanh2).sum(dim=1)
    return action_low + scale * (torch.tanh(u) + 1), log_prob
"""),
    ("soft_target", """
def soft_target(batch, next_action, next_log_prob, critic_target, alpha, gamma):
    q = torch.minimum(*critic_target(batch.next_obs, next_action)).detach()
    v = q - alpha.item() * next_log_prob.detach()
    return batch.reward + gamma * torch.where(batch.terminated > 0, 0.0, v)
"""),
    ("sac_actor_loss", """
def sac_actor_loss(batch, action, log_prob, critic, alpha):
    q = torch.stack(critic(batch.obs, action)).min(dim=0).values  # (2, B) -> (B,)
    return alpha.item() * log_prob.mean() - q.mean()
"""),
    ("temperature_loss", """
def temperature_loss(log_alpha, log_prob, target_entropy):
    # CleanRL's form, on alpha = exp(log_alpha): the same sign of gradient, scaled by alpha
    return (-log_alpha.exp() * (log_prob + target_entropy).detach()).mean()
"""),
    ("temperature_loss", """
def temperature_loss(log_alpha, log_prob, target_entropy):
    entropy = -log_prob.detach().mean()
    return log_alpha * (entropy - target_entropy)
"""),
]

# -------------------------------------------------- the float32 rule (a check of its own; the values still count)
DETAILS = {"the soft target in float64"}
BUGS += [
    ("soft_target", "the soft target in float64", _target(soft="(torch.min(q1, q2) - alpha * next_log_prob).double()"),
     {"test_float32"}),
]
