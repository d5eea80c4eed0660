"""Realistic wrong answers, and correct ones written differently, for notebook 06 (DDPG).

Each bug names the checks that must catch it (see test_buggy_answers.py).
"""

NOTEBOOK = "06_ddpg"
PRELUDE = ("import numpy as np\nimport torch\nimport torch.nn.functional as F\n\n"
           "from course.replay import Batch\n\n")

ALL = "ALL"  # in place of the checks that must fail: every check must, the exercise scores 0 (a non-answer)

# Wrong in a detail, right in the equation: caught by property checks only, so they may keep more than
# half of their exercise. Every other bug is a wrong equation and keeps at most half (test_buggy_answers.py).
DETAILS = {
    "OU noise from the global np.random",
}

BUGS = [
    ("ou_noise_step", "OU noise without sqrt(dt)", """
        def ou_noise_step(x, kappa, x_bar, sigma, dt, rng):
            return x + kappa * (x_bar - x) * dt + sigma * rng.standard_normal(x.shape)
        """, {"test_noise_scale_is_sigma_sqrt_dt", "test_one_step_mean_and_variance"}),
    ("ou_noise_step", "OU noise scaled by dt instead of sqrt(dt)", """
        def ou_noise_step(x, kappa, x_bar, sigma, dt, rng):
            return x + kappa * (x_bar - x) * dt + sigma * dt * rng.standard_normal(x.shape)
        """, {"test_noise_scale_is_sigma_sqrt_dt", "test_one_step_mean_and_variance"}),
    ("ou_noise_step", "mean reversion without dt", """
        def ou_noise_step(x, kappa, x_bar, sigma, dt, rng):
            return x + kappa * (x_bar - x) + sigma * np.sqrt(dt) * rng.standard_normal(x.shape)
        """, {"test_mean_reversion_without_noise", "test_one_step_mean_and_variance"}),
    ("ou_noise_step", "OU noise from the global np.random", """
        def ou_noise_step(x, kappa, x_bar, sigma, dt, rng):
            return x + kappa * (x_bar - x) * dt + sigma * np.sqrt(dt) * np.random.randn(*x.shape)
        """, {"test_uses_the_given_rng"}),
    ("ou_noise_step", "OU step modifies x in place", """
        def ou_noise_step(x, kappa, x_bar, sigma, dt, rng):
            x += kappa * (x_bar - x) * dt + sigma * np.sqrt(dt) * rng.standard_normal(x.shape)
            return x
        """, {"test_x_is_left_unchanged"}),
    ("ou_noise_step", "one noise draw shared by all dimensions", """
        def ou_noise_step(x, kappa, x_bar, sigma, dt, rng):
            return x + kappa * (x_bar - x) * dt + sigma * np.sqrt(dt) * rng.standard_normal()
        """, {"test_independent_noise_per_dimension"}),
    ("soft_update", "tau applied the wrong way round", """
        def soft_update(target, online, tau):
            with torch.no_grad():
                for p_target, p in zip(target.parameters(), online.parameters()):
                    p_target.copy_((1 - tau) * p + tau * p_target)
        """, {"test_hand_computed", "test_polyak_average_on_course_networks"}),
    ("soft_update", "assigns to the loop variable (updates nothing)", """
        def soft_update(target, online, tau):
            with torch.no_grad():
                for p_target, p in zip(target.parameters(), online.parameters()):
                    p_target = tau * p + (1 - tau) * p_target
        """, {"test_hand_computed", "test_polyak_average_on_course_networks", "test_in_place"}),
    ("soft_update", "returns a new network instead of updating target", """
        import copy

        def soft_update(target, online, tau):
            new = copy.deepcopy(target)
            with torch.no_grad():
                for p_new, p in zip(new.parameters(), online.parameters()):
                    p_new.mul_(1 - tau).add_(tau * p)
            return new
        """, {"test_in_place"}),
    ("soft_update", "soft update without torch.no_grad", """
        def soft_update(target, online, tau):
            for p_target, p in zip(target.parameters(), online.parameters()):
                p_target.mul_(1 - tau).add_(tau * p)
        """, {"test_no_gradient_recorded"}),
    ("soft_update", "moves the online network too", """
        def soft_update(target, online, tau):
            with torch.no_grad():
                for p_target, p in zip(target.parameters(), online.parameters()):
                    new = tau * p + (1 - tau) * p_target
                    p_target.copy_(new)
                    p.copy_(new)
        """, {"test_online_network_untouched"}),
    ("ddpg_critic_target", "done = terminated or truncated", """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            with torch.no_grad():
                done = torch.clamp(batch.terminated + batch.truncated, max=1.0)
                return batch.reward + gamma * (1 - done) * target_critic(batch.next_obs, target_actor(batch.next_obs))
        """, {"test_terminated_vs_truncated", "test_matches_reference_on_pendulum", "test_hand_computed"}),
    ("ddpg_critic_target", "never stops the bootstrap", """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            with torch.no_grad():
                return batch.reward + gamma * target_critic(batch.next_obs, target_actor(batch.next_obs))
        """, {"test_terminated_vs_truncated", "test_hand_computed"}),
    ("ddpg_critic_target", "missing no_grad", """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            next_q = target_critic(batch.next_obs, target_actor(batch.next_obs))
            return batch.reward + gamma * (1 - batch.terminated) * next_q
        """, {"test_shape_and_no_gradient"}),
    ("ddpg_critic_target", "no_grad around the target action only: Q' carries a gradient", """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            with torch.no_grad():
                next_action = target_actor(batch.next_obs)
            return batch.reward + gamma * (1 - batch.terminated) * target_critic(batch.next_obs, next_action)
        """, {"test_shape_and_no_gradient"}),
    ("ddpg_critic_target", "bootstraps from the stored action", """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            with torch.no_grad():
                return batch.reward + gamma * (1 - batch.terminated) * target_critic(batch.next_obs, batch.action)
        """, {"test_target_networks_at_next_state", "test_matches_reference_on_halfcheetah"}),
    ("ddpg_critic_target", "target actor at s instead of s'", """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            with torch.no_grad():
                next_q = target_critic(batch.next_obs, target_actor(batch.obs))
                return batch.reward + gamma * (1 - batch.terminated) * next_q
        """, {"test_target_networks_at_next_state", "test_matches_reference_on_halfcheetah"}),
    ("ddpg_critic_target", "(B, 1) values broadcast into a (B, B) target", """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            with torch.no_grad():
                next_q = target_critic(batch.next_obs, target_actor(batch.next_obs)).unsqueeze(-1)
                return batch.reward + gamma * (1 - batch.terminated) * next_q
        """, {"test_hand_computed", "test_shape_and_no_gradient"}),
    ("ddpg_actor_loss", "+Q instead of -Q", """
        def ddpg_actor_loss(batch, actor, critic):
            return critic(batch.obs, actor(batch.obs)).mean()
        """, {"test_hand_computed", "test_value_and_actor_gradient_match_reference"}),
    ("ddpg_actor_loss", "detached actions", """
        def ddpg_actor_loss(batch, actor, critic):
            return -critic(batch.obs, actor(batch.obs).detach()).mean()
        """, {"test_hand_computed", "test_gradient_flows_through_the_actor"}),
    ("ddpg_actor_loss", "the stored action instead of the actor's", """
        def ddpg_actor_loss(batch, actor, critic):
            return -critic(batch.obs, batch.action).mean()
        """, {"test_gradient_flows_through_the_actor", "test_value_and_actor_gradient_match_reference"}),
    ("ddpg_actor_loss", "backward inside the loss", """
        def ddpg_actor_loss(batch, actor, critic):
            loss = -critic(batch.obs, actor(batch.obs)).mean()
            loss.backward(retain_graph=True)
            return loss
        """, {"test_returns_the_loss_only"}),
    ("ddpg_actor_loss", "sum instead of mean", """
        def ddpg_actor_loss(batch, actor, critic):
            return -critic(batch.obs, actor(batch.obs)).sum()
        """, {"test_hand_computed", "test_value_and_actor_gradient_match_reference"}),
    # -------------------------------------------------- non-answers (ALL: every check fails)
    ("ou_noise_step", "ou_noise_step left empty (returns None)", """
        def ou_noise_step(x, kappa, x_bar, sigma, dt, rng):
            pass
        """, ALL),
    ("ou_noise_step", "ou_noise_step returns nan", """
        def ou_noise_step(x, kappa, x_bar, sigma, dt, rng):
            return np.full(x.shape, np.nan)
        """, ALL),
    ("ou_noise_step", "ou_noise_step returns a copy of x", """
        def ou_noise_step(x, kappa, x_bar, sigma, dt, rng):
            return x.copy()
        """, ALL),
    ("soft_update", "soft_update left empty (updates nothing)", """
        def soft_update(target, online, tau):
            pass
        """, ALL),
    ("soft_update", "soft_update fills the target with nan", """
        def soft_update(target, online, tau):
            with torch.no_grad():
                for p in target.parameters():
                    p.fill_(float("nan"))
        """, ALL),
    ("soft_update", "soft_update zeroes the target", """
        def soft_update(target, online, tau):
            with torch.no_grad():
                for p in target.parameters():
                    p.zero_()
        """, ALL),
    ("ddpg_critic_target", "ddpg_critic_target left empty (returns None)", """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            pass
        """, ALL),
    ("ddpg_critic_target", "ddpg_critic_target returns nan", """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            return torch.full_like(batch.reward, float("nan"))
        """, ALL),
    ("ddpg_critic_target", "ddpg_critic_target returns the rewards alone", """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            return batch.reward
        """, ALL),
    ("ddpg_actor_loss", "ddpg_actor_loss left empty (returns None)", """
        def ddpg_actor_loss(batch, actor, critic):
            pass
        """, ALL),
    ("ddpg_actor_loss", "ddpg_actor_loss returns a nan scalar", """
        def ddpg_actor_loss(batch, actor, critic):
            return torch.tensor(float("nan"), requires_grad=True)
        """, ALL),
    ("ddpg_actor_loss", "ddpg_actor_loss returns a zero scalar", """
        def ddpg_actor_loss(batch, actor, critic):
            return torch.zeros((), requires_grad=True)
        """, ALL),
]

CORRECT = [
    ("ou_noise_step", """
        def ou_noise_step(x, kappa, x_bar, sigma, dt, rng):
            out = np.empty_like(x, dtype=float)
            for i in range(len(x)):
                out[i] = x[i] + kappa * (x_bar - x[i]) * dt + rng.normal(0.0, sigma * dt ** 0.5)
            return out
        """),
    ("soft_update", """
        def soft_update(target, online, tau):
            with torch.no_grad():
                for p_target, p in zip(target.parameters(), online.parameters()):
                    p_target.lerp_(p, tau)
        """),
    ("soft_update", """
        def soft_update(target, online, tau):
            online_state = online.state_dict()
            new = {k: tau * online_state[k] + (1 - tau) * v for k, v in target.state_dict().items()}
            target.load_state_dict(new)
        """),
    ("ddpg_critic_target", """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            a2 = target_actor(batch.next_obs)
            q2 = target_critic(batch.next_obs, a2).detach()
            not_terminal = 1 - batch.terminated
            return (batch.reward + gamma * not_terminal * q2).detach()
        """),
    ("ddpg_actor_loss", """
        def ddpg_actor_loss(batch, actor, critic):
            q = critic(batch.obs, actor(batch.obs))
            return -(q.sum() / q.numel())
        """),
]

# -------------------------------------------------- the float32 rule (a check of its own; the values still count)
DETAILS |= {"the target in float64 (a NumPy gamma array)"}
BUGS += [
    ("ddpg_critic_target", "the target in float64 (a NumPy gamma array)", """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            with torch.no_grad():
                q = target_critic(batch.next_obs, target_actor(batch.next_obs))
                return batch.reward + torch.from_numpy(np.full(len(q), gamma)) * (1 - batch.terminated) * q
        """, {"test_float32"}),
]
