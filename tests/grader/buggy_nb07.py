"""Realistic wrong answers, and correct ones written differently, for notebook 07 (TD3).

Each bug names the checks that must catch it (see test_buggy_answers.py).
"""

NOTEBOOK = "07_td3"
PRELUDE = ("import numpy as np\nimport torch\nimport torch.nn.functional as F\n\n"
           "from course.replay import Batch\n\n")


def _td3_target(noise: str = "torch.clamp(noise_std * eps, -noise_clip, noise_clip)",
                action: str = "torch.clamp(target_actor(batch.next_obs) + noise, action_low, action_high)",
                q: str = "torch.min(q1, q2)", mask: str = "(1 - batch.terminated)",
                no_grad: bool = True, critic_obs: str = "batch.next_obs") -> str:
    """The reference target with one expression replaced: one bug per case, nothing else differs."""
    body = f"""
    noise = {noise}
    next_action = {action}
    q1, q2 = target_critic({critic_obs}, next_action)
    return batch.reward + gamma * {mask} * {q}
"""
    if no_grad:
        body = "with torch.no_grad():" + body.replace("\n    ", "\n        ")
    return ("def td3_target(batch, target_actor, target_critic, gamma, eps, noise_std, noise_clip, action_low,\n"
            "               action_high):\n    " + body.strip() + "\n")


ALL = "ALL"  # in place of the checks that must fail: every check must, the exercise scores 0 (a non-answer)

BUGS = [
    ("td3_target", "max instead of min over the twin critics", _td3_target(q="torch.max(q1, q2)"),
     {"test_min_of_the_twin_critics", "test_hand_computed"}),
    ("td3_target", "mean of the twin critics", _td3_target(q="(q1 + q2) / 2"),
     {"test_min_of_the_twin_critics", "test_hand_computed"}),
    ("td3_target", "Q'_1 only", _td3_target(q="q1"), {"test_min_of_the_twin_critics", "test_hand_computed"}),
    ("td3_target", "smoothing noise not clipped", _td3_target(noise="noise_std * eps"),
     {"test_smoothing_noise_clipped_per_dimension", "test_hand_computed"}),
    ("td3_target", "noise clipped to noise_clip[0] in every dimension",
     _td3_target(noise="torch.clamp(noise_std * eps, -noise_clip[0].item(), noise_clip[0].item())"),
     {"test_smoothing_noise_clipped_per_dimension", "test_hand_computed"}),
    ("td3_target", "noise clipped to one scalar, 0.5",
     _td3_target(noise="torch.clamp(noise_std * eps, -0.5, 0.5)"),
     {"test_smoothing_noise_clipped_per_dimension"}),
    ("td3_target", "draws its own noise instead of using eps",
     _td3_target(noise="torch.clamp(noise_std * torch.randn_like(eps), -noise_clip, noise_clip)"),
     {"test_smoothing_noise_clipped_per_dimension", "test_matches_reference_on_halfcheetah"}),
    ("td3_target", "noise added after the bound clip",
     _td3_target(action="torch.clamp(target_actor(batch.next_obs), action_low, action_high) + noise"),
     {"test_target_action_clipped_to_the_box_per_dimension", "test_hand_computed"}),
    ("td3_target", "target action not clipped to the box", _td3_target(action="target_actor(batch.next_obs) + noise"),
     {"test_target_action_clipped_to_the_box_per_dimension", "test_hand_computed"}),
    ("td3_target", "target action clipped to [-1, 1]",
     _td3_target(action="torch.clamp(target_actor(batch.next_obs) + noise, -1.0, 1.0)"),
     {"test_target_action_clipped_to_the_box_per_dimension", "test_matches_reference_on_pendulum"}),
    ("td3_target", "target action clipped to the first dimension's bounds (CleanRL's low[0], high[0])",
     _td3_target(action="(target_actor(batch.next_obs) + noise).clamp(action_low[0].item(), action_high[0].item())"),
     {"test_target_action_clipped_to_the_box_per_dimension", "test_hand_computed"}),
    ("td3_target", "target action clipped to [-high, high]",
     _td3_target(action="torch.clamp(target_actor(batch.next_obs) + noise, -action_high, action_high)"),
     {"test_target_action_clipped_to_the_box_per_dimension"}),
    ("td3_target", "done = terminated or truncated",
     _td3_target(mask="(1 - torch.maximum(batch.terminated, batch.truncated))"),
     {"test_terminated_vs_truncated", "test_hand_computed"}),
    ("td3_target", "missing no_grad", _td3_target(no_grad=False), {"test_shape_and_no_gradient"}),
    ("td3_target", "no_grad around the target action only: the critics' values carry a gradient", """
        def td3_target(batch, target_actor, target_critic, gamma, eps, noise_std, noise_clip, action_low,
                       action_high):
            with torch.no_grad():
                noise = torch.clamp(noise_std * eps, -noise_clip, noise_clip)
                next_action = torch.clamp(target_actor(batch.next_obs) + noise, action_low, action_high)
            q1, q2 = target_critic(batch.next_obs, next_action)
            return batch.reward + gamma * (1 - batch.terminated) * torch.min(q1, q2)
        """, {"test_shape_and_no_gradient"}),
    ("td3_target", "bootstraps from the stored action",
     _td3_target(action="torch.clamp(batch.action + noise, action_low, action_high)"),
     {"test_target_networks_at_next_state", "test_matches_reference_on_halfcheetah"}),
    ("td3_target", "target actor at s instead of s'",
     _td3_target(action="torch.clamp(target_actor(batch.obs) + noise, action_low, action_high)"),
     {"test_target_networks_at_next_state", "test_matches_reference_on_halfcheetah"}),
    ("td3_target", "critics evaluated at s instead of s'", _td3_target(critic_obs="batch.obs"),
     {"test_target_networks_at_next_state", "test_matches_reference_on_halfcheetah"}),
    ("td3_target", "min over the action dimension of stacked values", """
        def td3_target(batch, target_actor, target_critic, gamma, eps, noise_std, noise_clip, action_low,
                       action_high):
            with torch.no_grad():
                noise = torch.clamp(noise_std * eps, -noise_clip, noise_clip)
                next_action = torch.clamp(target_actor(batch.next_obs) + noise, action_low, action_high)
                q = torch.stack(target_critic(batch.next_obs, next_action), dim=1)  # (B, 2)
                return batch.reward + gamma * (1 - batch.terminated) * q.min()
        """, {"test_min_of_the_twin_critics", "test_matches_reference_on_pendulum"}),
    ("twin_critic_loss", "loss on Q_1 only", """
        def twin_critic_loss(critic, batch, y):
            q1, _ = critic(batch.obs, batch.action)
            return F.mse_loss(q1, y)
        """, {"test_both_critics_regress_on_y", "test_hand_computed"}),
    ("twin_critic_loss", "loss on min(Q_1, Q_2)", """
        def twin_critic_loss(critic, batch, y):
            q1, q2 = critic(batch.obs, batch.action)
            return F.mse_loss(torch.min(q1, q2), y)
        """, {"test_both_critics_regress_on_y", "test_hand_computed"}),
    ("twin_critic_loss", "each critic regresses on its own bootstrap (y1, y2 from the critics)", """
        def twin_critic_loss(critic, batch, y):
            q1, q2 = critic(batch.obs, batch.action)
            return F.mse_loss(q1, y) + F.mse_loss(q2, q1.detach())
        """, {"test_both_critics_regress_on_y", "test_hand_computed"}),
    ("twin_critic_loss", "critics evaluated at the next observation", """
        def twin_critic_loss(critic, batch, y):
            q1, q2 = critic(batch.next_obs, batch.action)
            return F.mse_loss(q1, y) + F.mse_loss(q2, y)
        """, {"test_stored_transitions_and_no_side_effects", "test_matches_reference_on_halfcheetah"}),
    ("twin_critic_loss", "per-sample losses, not a scalar", """
        def twin_critic_loss(critic, batch, y):
            q1, q2 = critic(batch.obs, batch.action)
            return (q1 - y) ** 2 + (q2 - y) ** 2
        """, {"test_hand_computed", "test_matches_reference_on_halfcheetah"}),
    ("update_actor_now", "n % d == 1", """
        def update_actor_now(n_critic_updates, policy_delay):
            return n_critic_updates % policy_delay == 1
        """, {"test_delay_two", "test_multiples_of_the_delay", "test_delay_one_is_every_update"}),
    ("update_actor_now", "updates on the non-multiples", """
        def update_actor_now(n_critic_updates, policy_delay):
            return n_critic_updates % policy_delay != 0
        """, {"test_delay_two", "test_multiples_of_the_delay", "test_delay_one_is_every_update"}),
    ("update_actor_now", "off by one: (n + 1) % d == 0", """
        def update_actor_now(n_critic_updates, policy_delay):
            return (n_critic_updates + 1) % policy_delay == 0
        """, {"test_delay_two", "test_multiples_of_the_delay"}),
    ("update_actor_now", "a fixed delay of 2 whatever policy_delay says", """
        def update_actor_now(n_critic_updates, policy_delay):
            return n_critic_updates % 2 == 0
        """, {"test_multiples_of_the_delay", "test_delay_one_is_every_update"}),
    # -------------------------------------------------- non-answers (ALL: every check fails)
    ("td3_target", "td3_target left empty (returns None)", """
        def td3_target(batch, target_actor, target_critic, gamma, eps, noise_std, noise_clip, action_low,
                       action_high):
            pass
        """, ALL),
    ("td3_target", "td3_target returns nan", """
        def td3_target(batch, target_actor, target_critic, gamma, eps, noise_std, noise_clip, action_low,
                       action_high):
            return torch.full_like(batch.reward, float("nan"))
        """, ALL),
    ("td3_target", "td3_target returns the rewards alone", """
        def td3_target(batch, target_actor, target_critic, gamma, eps, noise_std, noise_clip, action_low,
                       action_high):
            return batch.reward
        """, ALL),
    ("twin_critic_loss", "twin_critic_loss left empty (returns None)", """
        def twin_critic_loss(critic, batch, y):
            pass
        """, ALL),
    ("twin_critic_loss", "twin_critic_loss nan times the critics' mean", """
        def twin_critic_loss(critic, batch, y):
            q1, q2 = critic(batch.obs, batch.action)
            return float("nan") * (q1.mean() + q2.mean())
        """, ALL),
    ("twin_critic_loss", "twin_critic_loss zero times the critics' mean", """
        def twin_critic_loss(critic, batch, y):
            q1, q2 = critic(batch.obs, batch.action)
            return 0 * (q1.mean() + q2.mean())
        """, ALL),
    ("update_actor_now", "update_actor_now left empty (returns None)", """
        def update_actor_now(n_critic_updates, policy_delay):
            pass
        """, ALL),
    ("update_actor_now", "update_actor_now returns n_critic_updates", """
        def update_actor_now(n_critic_updates, policy_delay):
            return n_critic_updates
        """, ALL),
    ("update_actor_now", "update_actor_now returns True always", """
        def update_actor_now(n_critic_updates, policy_delay):
            return True
        """, ALL),
]

CORRECT = [
    ("td3_target", """
        def td3_target(batch, target_actor, target_critic, gamma, eps, noise_std, noise_clip, action_low,
                       action_high):
            mu = target_actor(batch.next_obs).detach()
            a = torch.empty_like(mu)
            for j in range(mu.shape[1]):  # one action dimension at a time
                n = (noise_std[j] * eps[:, j]).clamp(-noise_clip[j].item(), noise_clip[j].item())
                a[:, j] = (mu[:, j] + n).clamp(action_low[j].item(), action_high[j].item())
            q1 = target_critic.q1(batch.next_obs, a).detach()
            q2 = target_critic.q2(batch.next_obs, a).detach()
            return batch.reward + gamma * torch.where(batch.terminated > 0, 0.0, torch.minimum(q1, q2))
        """),
    ("twin_critic_loss", """
        def twin_critic_loss(critic, batch, y):
            return sum(((q - y) ** 2).mean() for q in critic(batch.obs, batch.action))
        """),
    ("update_actor_now", """
        def update_actor_now(n_critic_updates, policy_delay):
            return not n_critic_updates % policy_delay
        """),
]

# -------------------------------------------------- the float32 rule (a check of its own; the values still count)
DETAILS = {"the target in float64"}
BUGS += [
    ("td3_target", "the target in float64", _td3_target(q="torch.min(q1, q2).double()"), {"test_float32"}),
]
