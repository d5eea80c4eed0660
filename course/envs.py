"""Environment factory: Gymnasium 1.4 environments, seeded, and quiet.

``make_env(env_id, seed)`` returns an environment whose first ``reset`` and
whose action-space sampler are both seeded, so that a run is reproducible from
one integer. Every environment keeps Gymnasium's five-tuple
``(obs, reward, terminated, truncated, info)``: the course never merges the two
flags into a single ``done``.

MuJoCo 4 prints a deprecation warning on every HalfCheetah ``make`` and appends
it to ``MUJOCO_LOG.TXT`` in the working directory; both go through MuJoCo's
user-warning callback, which this module replaces (once, at import) by a no-op.
Offscreen rendering uses EGL unless ``MUJOCO_GL`` is already set.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")


def silence_mujoco() -> None:
    """Drop MuJoCo's user warnings (stderr spam and the MUJOCO_LOG.TXT file)."""
    try:
        import mujoco
    except ImportError:  # MuJoCo is optional for the tabular notebooks
        return
    mujoco.set_mju_user_warning(lambda message: None)


silence_mujoco()


class SeededEnv(gym.Wrapper):
    """Seeds the first ``reset`` (and the action space) with ``seed``; later
    resets continue the same random stream, as Gymnasium intends."""

    def __init__(self, env: gym.Env, seed: int | None):
        super().__init__(env)
        self._pending_seed = seed
        if seed is not None:
            env.action_space.seed(seed)
            env.observation_space.seed(seed)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is None and self._pending_seed is not None:
            seed = self._pending_seed
        self._pending_seed = None
        return self.env.reset(seed=seed, options=options)


def make_env(env_id: str, seed: int | None = None, **kwargs: Any) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)``, seeded with ``seed``.

    >>> env = make_env("CliffWalking-v1", seed=0, max_episode_steps=200)
    """
    return SeededEnv(gym.make(env_id, **kwargs), seed)


def get_sim_state(env: gym.Env):
    """The simulator state behind the current observation, as a flat float64 array:
    Pendulum's ``(theta, theta_dot)``, a MuJoCo model's ``qpos`` then ``qvel``."""
    inner = env.unwrapped
    if hasattr(inner, "data") and hasattr(inner.data, "qpos"):  # MuJoCo
        return np.concatenate([inner.data.qpos, inner.data.qvel])
    if hasattr(inner, "state"):
        return np.array(inner.state, dtype=np.float64)
    raise TypeError(f"no simulator state to save for {inner.spec.id if inner.spec else inner}")


def set_sim_state(env: gym.Env, state) -> np.ndarray:
    """Restore a state saved by :func:`get_sim_state` and return the matching observation.

    Only the physics is restored; step it through ``env.unwrapped`` so that no
    wrapper (a time limit, say) mistakes the restart for a continuation.
    """
    inner = env.unwrapped
    state = np.asarray(state, dtype=np.float64)
    if hasattr(inner, "data") and hasattr(inner.data, "qpos"):
        nq = inner.data.qpos.size
        inner.set_state(state[:nq], state[nq:])
    else:
        inner.state = state.copy()
        inner.last_u = None
    return inner._get_obs()


def spaces(env_id: str, **env_kwargs: Any) -> tuple[gym.Space, gym.Space]:
    """``(observation_space, action_space)`` of an environment, without keeping it."""
    env = make_env(env_id, **env_kwargs)
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()
