"""Realistic wrong answers, and correct ones written differently, for notebook 10 (PPO).

Each bug names the checks that must catch it (see test_buggy_answers.py).
"""

NOTEBOOK = "10_ppo"
PRELUDE = "import math\n\nimport numpy as np\nimport torch\n\n"


def _ratio(body: str = "torch.exp(new_log_probs - old_log_probs.detach())") -> str:
    return f"""
        def probability_ratio(new_log_probs, old_log_probs):
            return {body}
        """


def _surrogate(unclipped: str = "rho * advantages", clipped: str = "torch.clamp(rho, 1.0 - clip_eps, 1.0 + clip_eps) * advantages",
               combine: str = "-torch.min(unclipped, clipped).mean()", detach: bool = True) -> str:
    first = "advantages = advantages.detach()" if detach else "pass"
    return f"""
        def clipped_surrogate_loss(rho, advantages, clip_eps):
            {first}
            unclipped = {unclipped}
            clipped = {clipped}
            return {combine}
        """


def _diagnostics(kl: str = "((rho - 1.0) - log_rho).mean()", frac: str = "((rho - 1.0).abs() > clip_eps).float().mean()") -> str:
    return f"""
        def ppo_diagnostics(new_log_probs, old_log_probs, clip_eps):
            with torch.no_grad():
                log_rho = new_log_probs - old_log_probs
                rho = torch.exp(log_rho)
                return {kl}, {frac}
        """


ALL = "ALL"  # in place of the checks that must fail: every check must, the exercise scores 0 (a non-answer)

# Wrong in a detail, right in the equation: caught by property checks only, so they may keep more than
# half of their exercise. Every other bug is a wrong equation and keeps at most half (test_buggy_answers.py).
DETAILS = {
    "probabilities divided (underflow for unlikely actions)",
}

BUGS = [
    # -------------------------------------------------- probability_ratio
    ("probability_ratio", "upside down: old over new", _ratio("torch.exp(old_log_probs - new_log_probs)"),
     {"test_hand_computed", "test_cartpole_rollout", "test_pendulum_rollout"}),
    ("probability_ratio", "probabilities divided (underflow for unlikely actions)",
     _ratio("torch.exp(new_log_probs) / torch.exp(old_log_probs.detach())"), {"test_unlikely_actions"}),
    ("probability_ratio", "the log-ratio, no exp", _ratio("new_log_probs - old_log_probs"),
     {"test_hand_computed", "test_unchanged_policy_gives_one"}),
    ("probability_ratio", "log-probabilities divided", _ratio("new_log_probs / old_log_probs"),
     {"test_hand_computed", "test_cartpole_rollout"}),
    # -------------------------------------------------- clipped_surrogate_loss
    ("probability_ratio", "new log-probabilities detached: rho carries no gradient into the policy",
     _ratio("torch.exp(new_log_probs.detach() - old_log_probs.detach())"), {"test_gradient_from_the_new_log_probs_only"}),
    ("probability_ratio", "ratio under torch.no_grad()", """
        def probability_ratio(new_log_probs, old_log_probs):
            with torch.no_grad():
                return torch.exp(new_log_probs - old_log_probs)
        """, {"test_gradient_from_the_new_log_probs_only"}),
    ("probability_ratio", "old log-probabilities not detached: a gradient flows into them",
     _ratio("torch.exp(new_log_probs - old_log_probs)"), {"test_gradient_from_the_new_log_probs_only"}),
    ("clipped_surrogate_loss", "max instead of min (optimistic bound)",
     _surrogate(combine="-torch.max(unclipped, clipped).mean()"),
     {"test_hand_computed", "test_gradient_zero_only_where_clip_binds", "test_matches_reference_on_cartpole"}),
    ("clipped_surrogate_loss", "the objective returned (ascent sign): no minus",
     _surrogate(combine="torch.min(unclipped, clipped).mean()"),
     {"test_hand_computed", "test_sign_for_descent", "test_gradient_zero_only_where_clip_binds"}),
    ("clipped_surrogate_loss", "clips the advantage instead of the ratio",
     _surrogate(clipped="rho * torch.clamp(advantages, 1.0 - clip_eps, 1.0 + clip_eps)"),
     {"test_hand_computed", "test_clips_the_ratio_not_the_advantage"}),
    ("clipped_surrogate_loss", "only the clipped term (no min): gradient zero on both sides",
     _surrogate(combine="-clipped.mean()"), {"test_hand_computed", "test_gradient_zero_only_where_clip_binds"}),
    ("clipped_surrogate_loss", "seed 002's printed formula: -log(rho) times the min of rho A and clip(rho)",
     _surrogate(combine="(-torch.log(rho) * torch.min(unclipped, torch.clamp(rho, 1.0 - clip_eps, 1.0 + clip_eps))).mean()"),
     {"test_hand_computed", "test_sign_for_descent"}),
    ("clipped_surrogate_loss", "clip range ignores clip_eps (hard-coded 0.2)",
     _surrogate(clipped="torch.clamp(rho, 0.8, 1.2) * advantages"),
     {"test_matches_reference_on_cartpole", "test_infinite_eps_is_unclipped"}),
    ("clipped_surrogate_loss", "surrogate: advantages not detached", _surrogate(detach=False),
     {"test_no_gradient_through_advantages"}),
    ("clipped_surrogate_loss", "surrogate: sum instead of mean", _surrogate(combine="-torch.min(unclipped, clipped).sum()"),
     {"test_hand_computed", "test_sign_for_descent"}),
    # -------------------------------------------------- ppo_diagnostics
    ("ppo_diagnostics", "naive KL estimator mean(old - new) (can be negative)",
     _diagnostics(kl="(-log_rho).mean()"), {"test_hand_computed"}),
    ("ppo_diagnostics", "KL terms with the wrong sign", _diagnostics(kl="(log_rho - (rho - 1.0)).mean()"),
     {"test_hand_computed"}),
    ("ppo_diagnostics", "clip fraction counts one side only", _diagnostics(frac="(rho > 1.0 + clip_eps).float().mean()"),
     {"test_hand_computed"}),
    ("ppo_diagnostics", "clip fraction on log rho", _diagnostics(frac="(log_rho.abs() > clip_eps).float().mean()"),
     {"test_hand_computed"}),
    ("ppo_diagnostics", "policies swapped: KL(new || old) from the wrong samples",
     _diagnostics(kl="((torch.exp(-log_rho) - 1.0) + log_rho).mean()"), {"test_hand_computed", "test_direction"}),
    # -------------------------------------------------- non-answers (ALL: every check fails)
    ("probability_ratio", "probability_ratio left empty (returns None)", """
        def probability_ratio(new_log_probs, old_log_probs):
            pass
        """, ALL),
    ("probability_ratio", "probability_ratio returns nan", """
        def probability_ratio(new_log_probs, old_log_probs):
            return torch.full_like(new_log_probs, float("nan"))
        """, ALL),
    ("clipped_surrogate_loss", "clipped_surrogate_loss returns zero", """
        def clipped_surrogate_loss(rho, advantages, clip_eps):
            return 0 * rho.sum()
        """, ALL),
    ("clipped_surrogate_loss", "clipped_surrogate_loss returns a vector", """
        def clipped_surrogate_loss(rho, advantages, clip_eps):
            return -torch.min(rho * advantages, torch.clamp(rho, 1 - clip_eps, 1 + clip_eps) * advantages)
        """, ALL),
    ("ppo_diagnostics", "ppo_diagnostics returns None", """
        def ppo_diagnostics(new_log_probs, old_log_probs, clip_eps):
            return None
        """, ALL),
]

CORRECT = [
    ("probability_ratio", """
        def probability_ratio(new_log_probs, old_log_probs):
            log_rho = new_log_probs - old_log_probs.detach()
            return log_rho.exp()
        """),
    ("clipped_surrogate_loss", """
        def clipped_surrogate_loss(rho, advantages, clip_eps):
            # the piecewise form: where the advantage is positive the objective is capped at (1 + eps) A,
            # where it is negative at (1 - eps) A
            a = advantages.detach()
            bound = torch.where(a >= 0, (1 + clip_eps) * a, (1 - clip_eps) * a)
            return -torch.minimum(rho * a, bound).mean()
        """),
    ("ppo_diagnostics", """
        def ppo_diagnostics(new_log_probs, old_log_probs, clip_eps):
            log_rho = (new_log_probs - old_log_probs).detach()
            kl = torch.mean(torch.expm1(log_rho) - log_rho)
            outside = (log_rho.exp() < 1 - clip_eps) | (log_rho.exp() > 1 + clip_eps)
            return kl, outside.double().mean().float()
        """),
]

# -------------------------------------------------- diagnostics without a graph; the float32 rule; named surrogate mistakes
DETAILS |= {"the ratio in float64", "diagnostics as Python floats (.item())"}
BUGS += [
    ("probability_ratio", "the ratio in float64", _ratio("torch.exp(new_log_probs.double() - old_log_probs.detach().double())"),
     {"test_float32"}),
    ("ppo_diagnostics", "diagnostics computed with the policy's graph (no torch.no_grad, no detach)", """
        def ppo_diagnostics(new_log_probs, old_log_probs, clip_eps):
            log_rho = new_log_probs - old_log_probs
            rho = torch.exp(log_rho)
            return ((rho - 1.0) - log_rho).mean(), ((rho - 1.0).abs() > clip_eps).float().mean()
        """, {"test_no_graph"}),
    ("ppo_diagnostics", "diagnostics as Python floats (.item())",
     _diagnostics(kl="((rho - 1.0) - log_rho).mean().item()", frac="((rho - 1.0).abs() > clip_eps).float().mean().item()"),
     {"test_float32"}),
    ("clipped_surrogate_loss", "the log-ratio clipped to [-eps, eps]",
     _surrogate(clipped="torch.exp(torch.clamp(torch.log(rho), -clip_eps, clip_eps)) * advantages"),
     {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    ("clipped_surrogate_loss", "a one-sided clip (upper bound only)",
     _surrogate(clipped="torch.clamp(rho, max=1.0 + clip_eps) * advantages"),
     {"test_hand_computed", "test_gradient_zero_only_where_clip_binds"}),
    ("clipped_surrogate_loss", "the min taken after the mean",
     _surrogate(combine="-torch.min(unclipped.mean(), clipped.mean())"), {"test_hand_computed"}),
]
# What the feedback must say about these (test_buggy_answers.py: test_feedback_names_the_mistake).
MUST_SAY = {
    "the log-ratio clipped to [-eps, eps]": "the log-ratio clipped to [-eps, eps]",
    "a one-sided clip (upper bound only)": "a one-sided clip",
    "the min taken after the mean": "the min taken after the mean",
    "diagnostics computed with the policy's graph (no torch.no_grad, no detach)": "requires grad",
}
CORRECT += [
    ("ppo_diagnostics", """
        def ppo_diagnostics(new_log_probs, old_log_probs, clip_eps):
            # CleanRL-like: the statistics detached after the fact
            logratio = new_log_probs - old_log_probs
            ratio = logratio.exp()
            approx_kl = ((ratio - 1) - logratio).mean().detach()
            clipfrac = ((ratio - 1.0).abs() > clip_eps).float().mean().detach()
            return approx_kl, clipfrac
        """),
    ("probability_ratio", """
        def probability_ratio(new_log_probs, old_log_probs):
            # float64 arithmetic, cast back to float32
            return torch.exp(new_log_probs.double() - old_log_probs.detach().double()).to(torch.float32)
        """),
]
