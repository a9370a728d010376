"""Deterministic-policy rollouts on the host backend (the mjx one lives in train.py, jitted)."""

from __future__ import annotations

import numpy as np


def host_evaluate(env, greedy, state, seeds: int) -> np.ndarray:
    """One episode per eval env with the action tanh(mean); returns the mean return per seed.

    ``env`` holds ``seeds × episodes`` host envs (seed-major); ``greedy(state, obs[S, k, obs])``
    is the jitted, seed-vmapped deterministic policy.
    """
    per_seed = env.num_envs // seeds
    obs = env.reset()
    total = np.zeros(env.num_envs)
    alive = np.ones(env.num_envs, bool)
    for _ in range(env.episode_length):
        action = np.asarray(greedy(state, obs.reshape(seeds, per_seed, -1)))
        step = env.step(action.reshape(env.num_envs, -1))
        total += np.where(alive, step.reward, 0.0)
        alive &= ~(step.terminated | step.truncated)
        if not alive.any():
            break
        obs = step.obs
    return total.reshape(seeds, per_seed).mean(axis=1)
