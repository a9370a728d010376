"""Host backend: N CPU MuJoCo envs (Gymnasium v5 or dm_control) stepped from numpy actions.

The faithful protocol steps one env per seed, so N = seeds × envs per seed is small and a
plain loop over envs is the cheapest thing there is: each adapter below calls the
upstream env directly and only copies observations into preallocated arrays.
Actions arrive in [−1, 1] and are rescaled to each env's bounds.
"""

from __future__ import annotations

import os
import pickle

import numpy as np

from envs.types import EnvStep
from envs.tasks import Task

# dm_control imports a renderer at import; we never render, and neither CI nor an accelerator
# machine need have a display or the EGL library.
os.environ.setdefault("MUJOCO_GL", "disable")


def rescale(action: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Maps [−1, 1] to [low, high] affinely (clipping first)."""
    action = np.clip(action, -1.0, 1.0)
    return low + 0.5 * (action + 1.0) * (high - low)


class GymnasiumEnv:
    """One Gymnasium MuJoCo v5 env; the time limit comes from our episode length."""

    def __init__(self, task: Task, seed: int, episode_length: int):
        import gymnasium as gym

        # disable_env_checker: the checker re-validates every step; the task is known-good.
        self.env = gym.make(task.gymnasium_id, max_episode_steps=episode_length,
                            disable_env_checker=True)
        self.low = self.env.action_space.low.astype(np.float64)
        self.high = self.env.action_space.high.astype(np.float64)
        self.seed = seed

    def reset(self, first: bool, seed: int | None = None) -> np.ndarray:
        """A new episode: from ``seed`` when given, else the env's own seed on its first
        reset and its running RNG after."""
        obs, _ = self.env.reset(seed=seed if seed is not None else (self.seed if first else None))
        return obs

    def step(self, action: np.ndarray):
        obs, reward, terminated, truncated, _ = self.env.step(rescale(action, self.low, self.high))
        return obs, float(reward), bool(terminated), bool(truncated and not terminated)

    def get_state(self):
        """The whole MjData, the env's RNG and its time-limit counter (for checkpoints).

        Whole MjData rather than mj_getState: Gymnasium's rewards read positions that the
        last mj_step left one step stale, and only a full copy reproduces them exactly.
        """
        base = self.env.unwrapped
        return {"data": pickle.dumps(base.data), "rng": base.np_random.bit_generator.state,
                "elapsed": self.env._elapsed_steps}

    def set_state(self, state) -> None:
        base = self.env.unwrapped
        base.data = pickle.loads(state["data"])
        base.np_random.bit_generator.state = state["rng"]
        self.env._elapsed_steps = state["elapsed"]


def flatten_observation(observation) -> np.ndarray:
    """dm_control's ordered observation dict as one flat vector (spec order)."""
    return np.concatenate([np.asarray(v, np.float64).ravel() for v in observation.values()])


class DmControlEnv:
    """One dm_control suite env. ``last()`` with discount 0 is termination, else truncation."""

    def __init__(self, task: Task, seed: int, episode_length: int):
        from dm_control import suite

        domain, name = task.dm_control
        self.env = suite.load(domain, name, task_kwargs={"random": seed, "time_limit": float("inf")})
        spec = self.env.action_spec()
        self.low, self.high = spec.minimum.astype(np.float64), spec.maximum.astype(np.float64)
        self.episode_length = episode_length
        self.t = 0

    def reset(self, first: bool, seed: int | None = None) -> np.ndarray:
        """A new episode: the task's RNG reseeded with ``seed`` when given, else running on."""
        self.t = 0
        if seed is not None:
            self.env.task.random.seed(seed)
        return flatten_observation(self.env.reset().observation)

    def step(self, action: np.ndarray):
        ts = self.env.step(rescale(action, self.low, self.high))
        self.t += 1
        terminated = ts.last() and ts.discount == 0.0
        truncated = not terminated and self.t >= self.episode_length
        return flatten_observation(ts.observation), float(ts.reward or 0.0), terminated, truncated

    def get_state(self):
        # dm_control envs pickle whole (physics and task RNG), exactly.
        return {"env": pickle.dumps(self.env), "t": self.t}

    def set_state(self, state) -> None:
        self.env = pickle.loads(state["env"])
        self.t = state["t"]


class HostVecEnv:
    """``num_envs`` host envs with auto-reset; env i is seeded with ``seeds[i]``."""

    def __init__(self, task: Task, seeds: list[int], episode_length: int | None = None,
                 action_repeat: int | None = None):
        self.task = task
        self.num_envs = len(seeds)
        self.episode_length = episode_length or task.episode_length
        self.action_repeat = action_repeat or task.action_repeat
        make = GymnasiumEnv if task.gymnasium_id is not None else DmControlEnv
        # The time limit counts agent steps; the upstream env sees physics steps.
        limit = self.episode_length * self.action_repeat
        self.envs = [make(task, s, limit) for s in seeds]
        self.obs_size, self.action_size = task.obs_size, task.action_size
        self._obs = np.zeros((self.num_envs, self.obs_size), np.float32)
        self._t = np.zeros(self.num_envs, np.int64)

    def reset(self, seeds=None) -> np.ndarray:
        """Every env's new episode; ``seeds`` (one per env) fix each one's initial state."""
        for i, env in enumerate(self.envs):
            self._obs[i] = env.reset(first=True, seed=None if seeds is None else int(seeds[i]))
        self._t[:] = 0
        return self._obs.copy()

    def get_state(self) -> dict:
        """Everything needed to continue exactly where we are (picklable)."""
        return {"envs": [env.get_state() for env in self.envs], "obs": self._obs.copy(), "t": self._t.copy()}

    def set_state(self, state: dict) -> None:
        for env, s in zip(self.envs, state["envs"]):
            env.set_state(s)
        self._obs, self._t = state["obs"].copy(), state["t"].copy()

    @staticmethod
    def merge_states(states: list[dict]) -> dict:
        """The state of one vector env of all the envs of ``states`` (shards, in order)."""
        return {"envs": [env for s in states for env in s["envs"]],
                "obs": np.concatenate([s["obs"] for s in states]),
                "t": np.concatenate([s["t"] for s in states])}

    @staticmethod
    def split_state(state: dict, shards: list[slice]) -> list[dict]:
        """``state`` cut into the states of the vector envs of ``shards`` (merge_states' inverse)."""
        return [{"envs": state["envs"][s], "obs": state["obs"][s], "t": state["t"][s]} for s in shards]

    def step(self, action: np.ndarray) -> EnvStep:
        action = np.asarray(action, np.float64)
        n = self.num_envs
        obs, next_obs = np.empty((n, self.obs_size), np.float32), np.empty((n, self.obs_size), np.float32)
        reward = np.zeros(n, np.float32)
        terminated, truncated = np.zeros(n, bool), np.zeros(n, bool)
        for i, env in enumerate(self.envs):
            r_sum, term, trunc = 0.0, False, False
            for _ in range(self.action_repeat):
                o, r, term, trunc = env.step(action[i])
                r_sum += r
                if term or trunc:
                    break
            self._t[i] += 1
            if not term and self._t[i] >= self.episode_length:
                trunc = True
            next_obs[i], reward[i], terminated[i], truncated[i] = o, r_sum, term, trunc
            if term or trunc:
                o = env.reset(first=False)
                self._t[i] = 0
            obs[i] = o
        self._obs = obs
        return EnvStep(obs, next_obs, reward, terminated, truncated)

    def close(self) -> None:
        pass  # nothing to stop: the envs live in this process (``envs.workers`` has processes)
