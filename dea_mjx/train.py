"""The actor-learner loop, as jittable functions of one seed's state.

mjx path (``make_mjx_train``): one *iteration* is

    key → k_act, k_sample, k_update
    obs ─π─▶ action ─env.step─▶ Batch row (obs, action, reward, next_obs before reset, terminated)
    buffer.add ▶ buffer.sample [U·B] → [U, B] ▶ lax.scan(update) over U ▶ metrics (means)

and ``train_chunk`` loops over K iterations (a ``fori_loop`` with a traced K, so every chunk
length shares one compiled program); nothing leaves the device inside it. The host loop
(``dea_mjx/runner.py``) only logs, evaluates and checkpoints.

host path (``make_host_train``): CPU MuJoCo envs step on the host; one jitted call per env
step inserts the transition, runs the U updates and picks the next action.

Every function here is for *one* seed; the caller wraps it in ``vmap`` over seeds, so
seed i of a K-seed run is the same computation as a 1-seed run with ``seed + i``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp
from brax.training import acme
from brax.training.acme import running_statistics

from dea_mjx import buffer
from dea_mjx.config import Config
from dea_mjx.learner import Batch, LearnerSpec, LearnerState, make_learner
from dea_mjx.networks import deterministic_action, sample_action


@flax.struct.dataclass
class TrainState:
    learner: LearnerState
    replay: buffer.ReplayState
    env: Any  # the mjx env state; None on the host path
    obs: jax.Array  # [E, obs] what the policy acts on next (mjx path)
    obs_stats: Any  # running mean/std of observations (a dummy when normalisation is off)
    key: jax.Array
    env_steps: jax.Array  # env steps taken by this seed


def learner_spec(cfg: Config, obs_size: int, action_size: int, axis_name: str | None = None) -> LearnerSpec:
    return LearnerSpec(
        obs_size=obs_size, action_size=action_size, rule=cfg.rule,
        ensemble_size=cfg.ensemble_size, hidden=tuple(cfg.hidden_sizes),
        critic_layer_norm=cfg.critic_layer_norm, gamma=cfg.gamma, tau=cfg.tau,
        actor_lr=cfg.actor_lr, critic_lr=cfg.critic_lr, alpha_lr=cfg.alpha_lr,
        kappa_lr=cfg.kappa_lr, alpha_init=cfg.alpha_init, target_entropy=cfg.target_entropy,
        kappa_bar_init=cfg.kappa_bar_init, kappa_init=cfg.kappa_init, learn_kappa=cfg.learn_kappa,
        kappa_critics=cfg.kappa_critics, policy_delay=cfg.policy_delay,
        redq_subset_size=cfg.redq_subset_size, axis_name=axis_name,
    )


def _example_row(obs_size: int, action_size: int) -> Batch:
    f32 = jnp.float32
    return Batch(obs=jnp.zeros((obs_size,), f32), action=jnp.zeros((action_size,), f32),
                 reward=jnp.zeros((), f32), next_obs=jnp.zeros((obs_size,), f32),
                 terminated=jnp.zeros((), f32))


class Core(NamedTuple):
    """What both paths share: the learner, observation statistics and the update block."""

    learner: Any
    init_state: Any  # (key, env, obs) -> TrainState
    normalize: Any  # (stats, obs) -> obs
    learn: Any  # (TrainState, key) -> (TrainState, metrics): U updates on replay samples
    policy: Any  # (TrainState, obs, key) -> action
    greedy: Any  # (learner params, stats, obs) -> action


def make_core(cfg: Config, obs_size: int, action_size: int, axis_name: str | None = None) -> Core:
    """``axis_name``: the data-parallel mesh axis (see dea_mjx/parallel.py), None on one device."""
    learner = make_learner(learner_spec(cfg, obs_size, action_size, axis_name))
    updates, batch_size = cfg.updates_per_step, cfg.batch_size

    def normalize(stats, obs):
        return running_statistics.normalize(obs, stats) if cfg.normalize_obs else obs

    def init_state(key, env_state, obs) -> TrainState:
        k_learner, k_run = jax.random.split(key)
        stats = (running_statistics.init_state(acme.specs.Array((obs_size,), jnp.float32))
                 if cfg.normalize_obs else jnp.zeros(()))
        return TrainState(
            learner=learner.init(k_learner),
            replay=buffer.init(cfg.buffer_size, _example_row(obs_size, action_size)),
            env=env_state, obs=obs, obs_stats=stats, key=k_run,
            env_steps=jnp.zeros((), jnp.int32),
        )

    def learn(state: TrainState, key: jax.Array):
        k_sample, k_update = jax.random.split(key)
        rows = buffer.sample(state.replay, k_sample, updates * batch_size)
        rows = rows._replace(obs=normalize(state.obs_stats, rows.obs),
                             next_obs=normalize(state.obs_stats, rows.next_obs))
        batches = jax.tree.map(lambda x: x.reshape((updates, batch_size) + x.shape[1:]), rows)
        learner_state, metrics = jax.lax.scan(
            lambda ls, xs: learner.update(ls, *xs), state.learner,
            (batches, jax.random.split(k_update, updates)),
        )
        metrics = jax.tree.map(jnp.mean, metrics)
        return state.replace(learner=learner_state), metrics

    def policy(state: TrainState, obs, key):
        action, _ = sample_action(learner.actor, state.learner.actor_params,
                                  normalize(state.obs_stats, obs), key)
        return action

    def greedy(actor_params, stats, obs):
        return deterministic_action(learner.actor, actor_params, normalize(stats, obs))

    return Core(learner, init_state, normalize, learn, policy, greedy)


def _record(state: TrainState, obs, action, step, reward_scale: float, axis_name=None) -> TrainState:
    """Inserts one vector step's transitions and updates the observation statistics (over
    every data-parallel device's envs, so all devices normalise alike)."""
    row = Batch(obs=obs, action=action, reward=step.reward * reward_scale, next_obs=step.next_obs,
                terminated=step.terminated.astype(jnp.float32))
    stats = state.obs_stats
    if not isinstance(stats, jax.Array):  # running statistics are on
        stats = running_statistics.update(stats, obs, pmap_axis_name=axis_name)
    return state.replace(replay=buffer.add(state.replay, row), obs_stats=stats,
                         env_steps=state.env_steps + obs.shape[0])


def _episode_metrics(returns_before, step) -> dict:
    """Sum and count of the training episodes this step finished (for mean train return)."""
    finished = step.terminated | step.truncated
    completed = returns_before + step.reward
    return {"episodes": jnp.sum(finished), "return_sum": jnp.sum(jnp.where(finished, completed, 0.0))}


class MjxTrain(NamedTuple):
    core: Core
    init: Any  # key -> TrainState
    warmup_chunk: Any  # (TrainState, iterations) -> (TrainState, metrics); iterations may be traced
    train_chunk: Any  # (TrainState, iterations) -> (TrainState, metrics)
    evaluate: Any  # (TrainState, key) -> mean deterministic episode return


def make_mjx_train(cfg: Config, env, eval_env, axis_name: str | None = None) -> MjxTrain:
    """The mjx path for one seed.

    With ``axis_name`` (data parallel), this is one device's part of the seed: ``env`` and
    ``cfg``'s buffer and batch sizes are that device's slice; the learner starts identical on
    every device, while env resets and the RNG stream differ per device."""
    core = make_core(cfg, env.obs_size, env.action_size, axis_name)

    def per_device(key):
        return key if axis_name is None else jax.random.fold_in(key, jax.lax.axis_index(axis_name))

    def all_sum(x):
        return x if axis_name is None else jax.lax.psum(x, axis_name)

    def init(key):
        k_env, k_state = jax.random.split(key)
        env_state, obs = env.reset(per_device(k_env))
        state = core.init_state(k_state, env_state, obs)
        return state.replace(key=per_device(state.key))

    def collect(state: TrainState, key, random: bool):
        if random:
            action = jax.random.uniform(key, (env.num_envs, env.action_size), minval=-1.0, maxval=1.0)
        else:
            action = core.policy(state, state.obs, key)
        returns_before = state.env.episode_return
        env_state, step = env.step(state.env, action)
        state = _record(state, state.obs, action, step, cfg.reward_scale, axis_name)
        return state.replace(env=env_state, obs=step.obs), _episode_metrics(returns_before, step)

    def iteration(state, key, learning: bool):
        k_act, k_learn = jax.random.split(key)
        state, metrics = collect(state, k_act, random=not learning)
        if learning:
            state, learner_metrics = core.learn(state, k_learn)
            metrics |= learner_metrics
        return state, metrics

    def chunk(state: TrainState, iterations, learning: bool):
        """``iterations`` may be traced: one compiled program serves every chunk length."""
        key, k_chunk = jax.random.split(state.key)
        state = state.replace(key=key)
        shapes = jax.eval_shape(lambda s: iteration(s, k_chunk, learning)[1], state)
        zeros = jax.tree.map(lambda x: jnp.zeros(x.shape, jnp.float32), shapes)

        def body(i, carry):
            state, sums = carry
            state, metrics = iteration(state, jax.random.fold_in(k_chunk, i), learning)
            return state, jax.tree.map(lambda a, b: a + b, sums, metrics)

        state, sums = jax.lax.fori_loop(0, iterations, body, (state, zeros))
        episodes, return_sum = all_sum(sums.pop("episodes")), all_sum(sums.pop("return_sum"))
        metrics = jax.tree.map(lambda x: x / jnp.maximum(iterations, 1), sums)
        metrics["train/episodes"] = episodes
        metrics["train/return"] = jnp.where(episodes > 0, return_sum / jnp.maximum(episodes, 1), jnp.nan)
        return state, metrics

    def evaluate(state: TrainState, key):
        env_state, obs = eval_env.reset(key)
        params, stats = state.learner.actor_params, state.obs_stats

        def body(carry, _):
            env_state, obs, total, alive = carry
            env_state, step = eval_env.step(env_state, core.greedy(params, stats, obs))
            total = total + jnp.where(alive, step.reward, 0.0)
            alive = alive & ~(step.terminated | step.truncated)
            return (env_state, step.obs, total, alive), None

        zeros = jnp.zeros((eval_env.num_envs,))
        alive = jnp.ones((eval_env.num_envs,), bool)
        (_, _, total, _), _ = jax.lax.scan(body, (env_state, obs, zeros, alive), None,
                                           eval_env.episode_length)
        return jnp.mean(total)

    return MjxTrain(
        core=core, init=init,
        warmup_chunk=lambda s, n: chunk(s, n, learning=False),
        train_chunk=lambda s, n: chunk(s, n, learning=True),
        evaluate=evaluate,
    )


class HostTrain(NamedTuple):
    core: Core
    init: Any  # key -> TrainState (without env state)
    warmup_step: Any  # (TrainState, obs, action, step, next_obs) -> (TrainState, action, metrics)
    train_step: Any  # same signature, with U updates
    greedy: Any  # (TrainState, obs) -> action
    first_action: Any  # (TrainState, obs, learning) -> (TrainState, action), static learning


def make_host_train(cfg: Config, obs_size: int, action_size: int, num_envs: int) -> HostTrain:
    """The host path for one seed: envs step outside; these run once per env step."""
    core = make_core(cfg, obs_size, action_size)

    def init(key):
        return core.init_state(key, None, jnp.zeros((num_envs, obs_size), jnp.float32))

    def step_fn(learning: bool):
        def fn(state: TrainState, obs, action, step, next_obs):
            state = _record(state, obs, action, step, cfg.reward_scale)
            key, k_act, k_learn = jax.random.split(state.key, 3)
            state = state.replace(key=key)
            metrics = {}
            if learning:
                state, metrics = core.learn(state, k_learn)
                next_action = core.policy(state, next_obs, k_act)
            else:
                next_action = jax.random.uniform(k_act, (num_envs, action_size), minval=-1.0, maxval=1.0)
            return state, next_action, metrics

        return fn

    def first_action(state: TrainState, obs, learning: bool):
        key, k_act = jax.random.split(state.key)
        if learning:
            return state.replace(key=key), core.policy(state, obs, k_act)
        return state.replace(key=key), jax.random.uniform(k_act, (num_envs, action_size), minval=-1.0, maxval=1.0)

    def greedy(state: TrainState, obs):
        return core.greedy(state.learner.actor_params, state.obs_stats, obs)

    return HostTrain(core=core, init=init, warmup_step=step_fn(False), train_step=step_fn(True),
                     greedy=greedy, first_action=first_action)
