"""MJX backend: a batch of Brax / Playground envs (or our ports, ``envs/ports.py``) as pure, jittable functions.

``reset(key) -> (state, obs)`` and ``step(state, action) -> (state, EnvStep)`` run inside the
trainer's ``lax.scan``. Auto-reset happens here rather than in Brax's or Playground's
wrappers because both lose what off-policy learning needs: Playground's auto-reset drops the
final observation (its issue #305) and Brax's episode wrapper folds truncation into ``done``.
We keep the observation *before* the reset and separate ``terminated`` from ``truncated``.

``autoreset``: a finished env restarts from a ``fresh`` random reset (a new initial state each
episode), or from its own ``first_state`` again, as Brax's and Playground's training wrappers
do (they cache each env's first state and return to it).
"""

from __future__ import annotations

import functools
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp

from envs.tasks import Task
from envs.types import EnvStep


@flax.struct.dataclass
class MjxState:
    inner: Any  # the upstream env state (Brax or Playground), batched over envs
    key: jax.Array  # [E] one key per env, for its next reset
    t: jax.Array  # [E] steps taken in the current episode (agent steps)
    episode_return: jax.Array  # [E] return so far in the current episode
    first: Any = None  # autoreset="first_state": each env's first upstream state, to restart from


@functools.cache
def upstream_programs(task: Task):
    """(env, jit(step), jit(reset)) for one env of ``task``, shared by every MjxVecEnv of it:
    jitted single-env functions are traced by Python once per process; every batch size (the
    training envs, the evaluation envs) and every program reuses that trace through vmap."""
    env = load_upstream(task)
    return env, jax.jit(env.step), jax.jit(env.reset)


def load_upstream(task: Task):
    """The upstream single env of a task: a Brax env, a Playground env with the JAX impl, or
    our own port of a host task."""
    if task.mjx_port is not None:
        from envs import ports

        return ports.load(task.mjx_port)
    if task.brax_name is not None:
        from brax import envs as brax_envs

        return brax_envs.get_environment(task.brax_name, backend="mjx")
    if task.playground_name is not None:
        from envs.optional import playground_registry

        registry = playground_registry()
        # Playground defaults to the Warp implementation on GPU; we run its pure-JAX one.
        return registry.load(task.playground_name, config_overrides={"impl": "jax"})
    raise ValueError(f"env {task.name!r} has no mjx implementation")


def _strongly_typed(tree):
    """Upstream envs leave some leaves weakly typed after reset but not after step
    (Playground's ``data.time``) or the other way round (Brax's ``done``); a state from
    ``reset`` would then make every jitted program that takes it compile twice, once per
    type (a 1.5-minute compile per program on a GPU). Strong types on both sides."""
    return jax.tree.map(lambda x: jax.lax.convert_element_type(x, x.dtype), tree)


class MjxVecEnv:
    """``num_envs`` copies of one MJX task, stepped together with ``vmap``.

    ``seeds_axis``: the name of the ``vmap`` axis the caller maps seeds over, if any (one env
    batch per seed). A step then resets when an env of *any* seed finished: one predicate for
    all seeds keeps the reset a real branch, where a per-seed (batched) predicate would turn
    ``lax.cond`` into a select that computes a full reset on every step."""

    AUTORESETS = ("fresh", "first_state")

    def __init__(self, task: Task, num_envs: int, episode_length: int | None = None,
                 action_repeat: int | None = None, seeds_axis: str | None = None,
                 autoreset: str = "fresh"):
        if autoreset not in self.AUTORESETS:
            raise ValueError(f"autoreset must be one of {', '.join(self.AUTORESETS)}, got {autoreset!r}")
        self.task = task
        self.seeds_axis = seeds_axis
        self.autoreset = autoreset
        self.env, step_one, reset_one = upstream_programs(task)
        self.num_envs = num_envs
        self.episode_length = episode_length or task.episode_length
        self.action_repeat = action_repeat or task.action_repeat
        self.obs_size = task.obs_size
        self.action_size = task.action_size
        self._step_all = jax.vmap(step_one)
        self._reset_batch = jax.vmap(reset_one)

    def _reset_all(self, keys: jax.Array):
        return _strongly_typed(self._reset_batch(keys))

    def reset(self, key: jax.Array) -> tuple[MjxState, jax.Array]:
        k_envs, k_next = jax.random.split(key)
        inner = self._reset_all(jax.random.split(k_envs, self.num_envs))
        state = MjxState(
            inner=inner,
            key=jax.random.split(k_next, self.num_envs),
            t=jnp.zeros((self.num_envs,), jnp.int32),
            episode_return=jnp.zeros((self.num_envs,)),
            first=inner if self.autoreset == "first_state" else None,
        )
        return state, inner.obs

    def _physics_step(self, inner, action):
        """One agent step: ``action_repeat`` physics steps, rewards summed, stop at termination."""

        def repeat(carry, _):
            inner, reward, done = carry
            nxt = self._step_all(inner, action)
            # An env that terminated inside the repeat keeps its terminal state.
            keep = done.astype(bool)
            nxt = jax.tree.map(
                lambda a, b: jnp.where(keep.reshape((-1,) + (1,) * (a.ndim - 1)), a, b), inner, nxt
            )
            return (nxt, reward + jnp.where(keep, 0.0, nxt.reward), jnp.maximum(done, nxt.done)), None

        if self.action_repeat == 1:
            nxt = self._step_all(inner, action)
            return nxt, nxt.reward, nxt.done
        zeros = jnp.zeros((self.num_envs,))
        (nxt, reward, done), _ = jax.lax.scan(repeat, (inner, zeros, zeros), None, self.action_repeat)
        return nxt, reward, done

    def step(self, state: MjxState, action: jax.Array) -> tuple[MjxState, EnvStep]:
        assert action.shape == (self.num_envs, self.action_size), action.shape
        inner, reward, done = self._physics_step(state.inner, jnp.clip(action, -1.0, 1.0))
        t = state.t + 1
        terminated = done.astype(bool)
        truncated = (t >= self.episode_length) & ~terminated
        finished = terminated | truncated
        next_obs = inner.obs

        split = jax.vmap(jax.random.split)(state.key)
        reset_keys, keys = split[:, 0], split[:, 1]

        # Resetting costs about a step; skip it when no env finished (most steps).
        def with_reset(inner):
            fresh = state.first if self.autoreset == "first_state" else self._reset_all(reset_keys)
            pick = lambda f, o: jnp.where(finished.reshape((-1,) + (1,) * (o.ndim - 1)), f, o)
            return jax.tree.map(pick, fresh, inner)

        any_finished = jnp.any(finished)
        if self.seeds_axis is not None:  # the same for every seed: the cond stays a branch
            any_finished = jax.lax.psum(any_finished.astype(jnp.int32), self.seeds_axis) > 0
        inner = _strongly_typed(jax.lax.cond(any_finished, with_reset, lambda inner: inner, inner))
        new_state = MjxState(
            inner=inner,
            key=jnp.where(finished[:, None], keys, state.key),
            t=jnp.where(finished, 0, t),
            episode_return=jnp.where(finished, 0.0, state.episode_return + reward),
            first=state.first,
        )
        return new_state, EnvStep(inner.obs, next_obs, reward, terminated, truncated)
