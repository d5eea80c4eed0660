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
