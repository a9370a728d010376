"""What every backend's vector env returns from one step, and what a task is."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import numpy as np


class EnvStep(NamedTuple):
    """What one vector step returns, leading axis E (envs)."""

    obs: np.ndarray | jax.Array  # [E, obs] observation to act on next (after auto-reset)
    next_obs: np.ndarray | jax.Array  # [E, obs] the true s' of this transition (before auto-reset)
    reward: np.ndarray | jax.Array  # [E]
    terminated: np.ndarray | jax.Array  # [E] bool: episode ended by the task (no bootstrap)
    truncated: np.ndarray | jax.Array  # [E] bool: episode cut by the time limit (bootstrap from next_obs)


@dataclass(frozen=True)
class Task:
    name: str
    backends: tuple[str, ...]  # the first one is the default
    obs_size: int
    action_size: int
    source: str
    episode_length: int = 1000
    action_repeat: int = 1
    brax_name: str | None = None  # Brax env (backend="mjx")
    playground_name: str | None = None  # MuJoCo Playground dm_control_suite port
    gymnasium_id: str | None = None  # Gymnasium MuJoCo v5
    dm_control: tuple[str, str] | None = None  # (domain, task) of the dm_control suite
    mjx_port: str | None = None  # our MJX port of a host task (envs/ports.py)

    @property
    def default_backend(self) -> str:
        return self.backends[0]
