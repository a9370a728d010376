"""What every backend's vector env returns from one step."""

from __future__ import annotations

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
