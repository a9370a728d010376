"""What every backend's actor-learner loop shares, as jittable functions of one seed's state.

``make_core(cfg, obs_size, action_size)`` gives the training state, the update block (U
updates on replay samples), the acting policy and the deterministic one; the backends
(``dea_mjx/drivers/``) wrap it in their loops: mjx steps its envs inside one compiled chunk,
host steps CPU MuJoCo envs in Python and calls a jitted step per env step.

Every function here is for *one* seed; the caller wraps it in ``vmap`` over seeds, so
seed i of a K-seed run is the same computation as a 1-seed run with ``seed + i``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from dea_mjx.learner import Batch, LearnerState, make_learner
from dea_mjx.networks import deterministic_action, sample_action
from dea_mjx.replay import REPLAYS


@flax.struct.dataclass
class TrainState:
    learner: LearnerState
    replay: Any  # the replay's state (dea_mjx/replay.py)
    env: Any  # the mjx env state; None on the host path
    obs: jax.Array  # [E, obs] what the policy acts on next (mjx path)
    obs_stats: Any  # running mean/std of observations (a dummy when normalisation is off)
    key: jax.Array
    env_steps: jax.Array  # env steps taken by this seed


def example_row(obs_size: int, action_size: int) -> Batch:
    f32 = jnp.float32
    return Batch(obs=jnp.zeros((obs_size,), f32), action=jnp.zeros((action_size,), f32),
                 reward=jnp.zeros((), f32), next_obs=jnp.zeros((obs_size,), f32),
                 terminated=jnp.zeros((), f32), truncated=jnp.zeros((), f32))


def estimate_bytes(cfg, obs_size: int, action_size: int) -> dict:
    """Replay and learner-state bytes for the whole run (all seeds), read from the shapes the
    replay and the learner would allocate (``jax.eval_shape``: nothing is allocated)."""
    replay = cfg.seeds * REPLAYS[cfg.replay].nbytes(cfg.buffer_size, example_row(obs_size, action_size))
    learner = jax.eval_shape(make_learner(cfg, obs_size, action_size).init, jax.random.PRNGKey(0))
    model = cfg.seeds * sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(learner))
    return {"replay": replay, "model": model, "total": replay + model}


def uniform_actions(key: jax.Array, num_envs: int, action_size: int) -> jax.Array:
    """Warm-up actions: uniform in [−1, 1] (every env's action box, rescaled by the env)."""
    return jax.random.uniform(key, (num_envs, action_size), minval=-1.0, maxval=1.0)


def episode_sums(returns_before, reward, finished) -> dict:
    """Sum and count, over the last (env) axis, of the training episodes a step finished (for
    the mean train return); ``returns_before`` is each env's return before this ``reward``.
    NumPy or JAX arrays alike (the host driver tallies in NumPy, the mjx chunk in JAX)."""
    completed = returns_before + reward
    return {"episodes": finished.sum(axis=-1), "return_sum": (completed * finished).sum(axis=-1)}


def eval_tally(total, alive, step):
    """One step of a deterministic evaluation: each episode's return adds this step's reward
    while it is alive, and an episode stops at its first end. NumPy or JAX arrays alike."""
    return total + step.reward * alive, alive & ~(step.terminated | step.truncated)


class Core(NamedTuple):
    """What both paths share: the state, observation statistics and the update block."""

    init_state: Any  # (key, env, obs) -> TrainState
    learn: Any  # (TrainState, key) -> (TrainState, metrics): U updates on replay samples
    no_metrics: Any  # (TrainState, key) -> zeros shaped like learn's metrics (a skipped update)
    policy: Any  # (TrainState, obs, key) -> action
    greedy: Any  # (learner params, stats, obs) -> action
    warmup_action: Any  # (TrainState, obs, key) -> action: uniform or the policy's (warmup_actions)
    record: Any  # (TrainState, obs, action, EnvStep) -> TrainState: into the replay and the statistics
    changed: Any  # TrainState -> what ``learn`` changes, to pass through a learning ``cond``
    with_changed: Any  # (TrainState, changed) -> TrainState


def running_statistics():
    """Brax's running observation statistics, imported at first use: importing brax loads the
    whole MJX stack (seconds on a CPU), which a host-backend run without normalisation never needs."""
    from brax.training.acme import running_statistics as module

    return module


def normalizer(cfg):
    """``(stats, obs) -> obs`` as the learner sees it: normalised by the running statistics
    when ``normalize_obs``, else as it is."""
    if not cfg.normalize_obs:
        return lambda stats, obs: obs
    return lambda stats, obs: running_statistics().normalize(obs, stats)


def make_core(cfg, obs_size: int, action_size: int, axis_name: str | None = None) -> Core:
    """``axis_name``: the data-parallel mesh axis (see dea_mjx/parallel.py), None on one device."""
    learner = make_learner(cfg, obs_size, action_size, axis_name)
    replay = REPLAYS[cfg.replay]
    updates, batch_size = cfg.updates_per_step, cfg.batch_size
    normalize = normalizer(cfg)

    def init_state(key, env_state, obs) -> TrainState:
        k_learner, k_run = jax.random.split(key)
        stats = (running_statistics().init_state(jax.ShapeDtypeStruct((obs_size,), jnp.float32))
                 if cfg.normalize_obs else jnp.zeros(()))
        return TrainState(
            learner=learner.init(k_learner),
            replay=replay.init(cfg.buffer_size, example_row(obs_size, action_size)),
            env=env_state, obs=obs, obs_stats=stats, key=k_run,
            env_steps=jnp.zeros((), jnp.int32),
        )

    def learn(state: TrainState, key: jax.Array):
        k_sample, k_update = jax.random.split(key)
        rows, picked = replay.sample(state.replay, k_sample, updates * batch_size)
        rows = rows._replace(obs=normalize(state.obs_stats, rows.obs),
                             next_obs=normalize(state.obs_stats, rows.next_obs))
        batches = jax.tree.map(lambda x: x.reshape((updates, batch_size) + x.shape[1:]), rows)

        # The metrics are summed in the loop's carry rather than stacked per update and
        # averaged after it: the same means without writing U rows of every metric. The scalar
        # ones are summed as one flat vector (one addition per update, where a sum per metric is
        # a kernel of its own on a GPU), the per-row ones (``batch_means``) as one [metrics, B]
        # array, each reduced to its mean once, after the loop, not once per update.
        keys = jax.random.split(k_update, updates)
        shapes = jax.eval_shape(lambda s, xs: learner.update_rows(s, *xs)[1], state.learner,
                                jax.tree.map(lambda x: x[0], (batches, keys)))
        per_row = sorted(key for key, shape in shapes.items() if shape.ndim)
        scalars = {key: jnp.zeros(shape.shape, shape.dtype) for key, shape in shapes.items() if key not in per_row}
        zeros, unflatten = ravel_pytree(scalars)

        def one_update(carry, inputs):
            learner_state, sums, row_sums = carry
            learner_state, metrics, td = learner.update_rows(learner_state, *inputs)
            flat = ravel_pytree({key: metrics[key] for key in scalars})[0]
            row_sums = row_sums + jnp.stack([metrics[key] for key in per_row])
            return (learner_state, sums + flat, row_sums), td if replay.uses_td else None  # else not collected

        # ``update_unroll``: on a GPU each iteration of a loop copies its predicate to the host and
        # waits for it; unrolled, the U updates are one straight-line program. The default, 1,
        # keeps the loop at every U (U = 1 included).
        unroll = True if 1 < updates <= cfg.update_unroll else cfg.update_unroll
        start = (state.learner, zeros, jnp.zeros((len(per_row), batch_size)))
        (learner_state, sums, row_sums), td = jax.lax.scan(one_update, start, (batches, keys), unroll=unroll)
        row_means = dict(zip(per_row, jnp.mean(row_sums, axis=1) / updates))
        metrics = learner.parts.all_mean(unflatten(sums / updates) | row_means)
        replay_state = state.replay
        if replay.uses_td:
            replay_state = replay.observe(state.replay, picked, td.reshape(-1))
        return state.replace(learner=learner_state, replay=replay_state), metrics

    shapes = {}  # learn's metric shapes depend on the config alone: trace them once

    def no_metrics(state: TrainState, key: jax.Array):
        if "learn" not in shapes:
            shapes["learn"] = jax.eval_shape(lambda s, k: learn(s, k)[1], state, key)
        return jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes["learn"])

    def policy(state: TrainState, obs, key):
        action, _ = sample_action(learner.actor, state.learner.actor_params,
                                  normalize(state.obs_stats, obs), key)
        return action

    def greedy(actor_params, stats, obs):
        return deterministic_action(learner.actor, actor_params, normalize(stats, obs))

    def warmup_action(state: TrainState, obs, key):
        """Before learning: uniform random actions, or (``warmup_actions=policy``, as Brax's
        prefill) samples of the untrained policy."""
        if cfg.warmup_actions == "policy":
            return policy(state, obs, key)
        return uniform_actions(key, obs.shape[0], action_size)

    def record(state: TrainState, obs, action, step, axis_name=axis_name) -> TrainState:
        """Inserts one vector step's transitions and updates the observation statistics (over
        every data-parallel device's envs, so all devices normalise alike)."""
        row = Batch(obs=obs, action=action, reward=step.reward * cfg.reward_scale, next_obs=step.next_obs,
                    terminated=step.terminated.astype(jnp.float32),
                    truncated=step.truncated.astype(jnp.float32))
        stats = state.obs_stats
        if cfg.normalize_obs:
            stats = running_statistics().update(stats, obs, pmap_axis_name=axis_name)
        return state.replace(replay=replay.add(state.replay, row), obs_stats=stats,
                             env_steps=state.env_steps + obs.shape[0])

    # A learning branch returns only what learning changes: the learner, and the replay only
    # where it learns from the update (``uses_td``). A replay that goes through a ``cond``
    # comes out as a new buffer that XLA may have to copy (the whole replay, every step).
    def changed(state: TrainState):
        return (state.learner, state.replay) if replay.uses_td else (state.learner,)

    def with_changed(state: TrainState, parts) -> TrainState:
        return state.replace(learner=parts[0], **({"replay": parts[1]} if replay.uses_td else {}))

    return Core(init_state, learn, no_metrics, policy, greedy, warmup_action, record, changed, with_changed)
