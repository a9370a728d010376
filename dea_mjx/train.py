"""The actor-learner loop, as jittable functions of one seed's state.

mjx path (``make_mjx_train``): one *iteration* is

    key → k_act, k_sample, k_update
    obs ─π─▶ action ─env.step─▶ Batch row (obs, action, reward, next_obs before reset, terminated)
    buffer.add ▶ buffer.sample [U·B] → [U, B] ▶ lax.scan(update) over U ▶ metrics (means)

and ``chunk`` loops over K iterations (a ``fori_loop`` with a traced K and a traced warm-up /
learning switch, so warm-up and learning chunks of every length share one compiled program);
nothing leaves the device inside it. Iteration i's key is ``fold_in(key, i)``: a run's result
does not depend on how it is cut into chunks. The host loop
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

from dea_mjx import buffer
from dea_mjx.config import Config
from dea_mjx.learner import Batch, LearnerState, make_learner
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


def example_row(obs_size: int, action_size: int) -> Batch:
    f32 = jnp.float32
    return Batch(obs=jnp.zeros((obs_size,), f32), action=jnp.zeros((action_size,), f32),
                 reward=jnp.zeros((), f32), next_obs=jnp.zeros((obs_size,), f32),
                 terminated=jnp.zeros((), f32))


class Core(NamedTuple):
    """What both paths share: the state, observation statistics and the update block."""

    init_state: Any  # (key, env, obs) -> TrainState
    learn: Any  # (TrainState, key) -> (TrainState, metrics): U updates on replay samples
    no_metrics: Any  # (TrainState, key) -> zeros shaped like learn's metrics (a skipped update)
    policy: Any  # (TrainState, obs, key) -> action
    greedy: Any  # (learner params, stats, obs) -> action


def running_statistics():
    """Brax's running observation statistics, imported at first use: importing brax loads the
    whole MJX stack (~2 s on a CPU), which a host-backend run without normalisation never needs."""
    from brax.training.acme import running_statistics as module

    return module


def make_core(cfg: Config, obs_size: int, action_size: int, axis_name: str | None = None) -> Core:
    """``axis_name``: the data-parallel mesh axis (see dea_mjx/parallel.py), None on one device."""
    learner = make_learner(cfg, obs_size, action_size, axis_name)
    updates, batch_size = cfg.updates_per_step, cfg.batch_size

    def normalize(stats, obs):
        return running_statistics().normalize(obs, stats) if cfg.normalize_obs else obs

    def init_state(key, env_state, obs) -> TrainState:
        k_learner, k_run = jax.random.split(key)
        stats = (running_statistics().init_state(jax.ShapeDtypeStruct((obs_size,), jnp.float32))
                 if cfg.normalize_obs else jnp.zeros(()))
        return TrainState(
            learner=learner.init(k_learner),
            replay=buffer.init(cfg.buffer_size, example_row(obs_size, action_size)),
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

    return Core(init_state, learn, no_metrics, policy, greedy)


def _record(state: TrainState, obs, action, step, reward_scale: float, axis_name=None) -> TrainState:
    """Inserts one vector step's transitions and updates the observation statistics (over
    every data-parallel device's envs, so all devices normalise alike)."""
    row = Batch(obs=obs, action=action, reward=step.reward * reward_scale, next_obs=step.next_obs,
                terminated=step.terminated.astype(jnp.float32))
    stats = state.obs_stats
    if not isinstance(stats, jax.Array):  # running statistics are on
        stats = running_statistics().update(stats, obs, pmap_axis_name=axis_name)
    return state.replace(replay=buffer.add(state.replay, row), obs_stats=stats,
                         env_steps=state.env_steps + obs.shape[0])


def _episode_metrics(returns_before, step) -> dict:
    """Sum and count of the training episodes this step finished (for mean train return)."""
    finished = step.terminated | step.truncated
    completed = returns_before + step.reward
    return {"episodes": jnp.sum(finished), "return_sum": jnp.sum(jnp.where(finished, completed, 0.0))}


class MjxTrain(NamedTuple):
    init: Any  # key -> TrainState
    chunk: Any  # (TrainState, iterations, learning) -> (TrainState, metrics); both may be traced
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

    collect = _make_collect(cfg, core, env, axis_name)

    def learned(state, key):  # the branch returns the learner alone: the replay and the env
        state, metrics = core.learn(state, key)  # state pass around it, not through it
        return state.learner, metrics

    def no_learning(state, key):
        return state.learner, core.no_metrics(state, key)

    def iteration(state, index, learning):
        """Vector step ``index`` of the run: its key depends on the index alone, so a run
        ends in the same state however it is cut into chunks (resume, another log_every)."""
        k_act, k_learn = jax.random.split(jax.random.fold_in(state.key, index))
        state, metrics = collect(state, k_act, learning)
        # `learning` is the same for every seed (an unbatched argument), so under vmap this
        # stays a real branch: warm-up iterations skip the update instead of computing it.
        learner, learner_metrics = jax.lax.cond(learning, learned, no_learning, state, k_learn)
        return state.replace(learner=learner), metrics | learner_metrics

    def chunk(state: TrainState, iterations, learning):
        """``iterations`` and ``learning`` may be traced: one compiled program serves warm-up
        and learning chunks of every length. A chunk never straddles the end of warm-up."""
        first = state.env_steps // env.num_envs
        # The sums' structure without tracing an iteration (and the MJX step) once more.
        zeros = {"episodes": jnp.zeros(()), "return_sum": jnp.zeros(())} | core.no_metrics(state, state.key)

        def body(i, carry):
            state, sums = carry
            state, metrics = iteration(state, first + i, learning)
            return state, jax.tree.map(lambda a, b: a + b, sums, metrics)

        state, sums = jax.lax.fori_loop(0, iterations, body, (state, zeros))
        episodes, return_sum = all_sum(sums.pop("episodes")), all_sum(sums.pop("return_sum"))
        metrics = jax.tree.map(lambda x: x / jnp.maximum(iterations, 1), sums)
        metrics["train/episodes"] = episodes
        metrics["train/return"] = jnp.where(episodes > 0, return_sum / jnp.maximum(episodes, 1), jnp.nan)
        return state, metrics

    return MjxTrain(init=init, chunk=chunk, evaluate=_make_evaluate(core, eval_env))


def _make_evaluate(core: Core, eval_env):
    """Deterministic episodes on ``eval_env``: the mean return of tanh(mean) actions."""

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

    return evaluate


def _make_collect(cfg: Config, core: Core, env, axis_name):
    """One vector step: uniform random actions in warm-up, the policy's after; the transitions
    go into the replay. Returns the episode sums of the step."""

    def random_action(state, key):
        return jax.random.uniform(key, (env.num_envs, env.action_size), minval=-1.0, maxval=1.0)

    def policy_action(state, key):
        return core.policy(state, state.obs, key)

    def collect(state: TrainState, key, learning):
        action = jax.lax.cond(learning, policy_action, random_action, state, key)
        returns_before = state.env.episode_return
        env_state, step = env.step(state.env, action)
        state = _record(state, state.obs, action, step, cfg.reward_scale, axis_name)
        return state.replace(env=env_state, obs=step.obs), _episode_metrics(returns_before, step)

    return collect


class HostTrain(NamedTuple):
    init: Any  # key -> TrainState (without env state)
    step: Any  # (TrainState, obs, action, step, next_obs, learning) -> (TrainState, action, metrics)
    greedy: Any  # (TrainState, obs) -> action
    first_action: Any  # (TrainState, obs, learning) -> (TrainState, action)


def make_host_train(cfg: Config, obs_size: int, action_size: int, num_envs: int) -> HostTrain:
    """The host path for one seed: envs step outside; these run once per env step.
    ``learning`` may be traced (one program for warm-up and learning steps)."""
    core = make_core(cfg, obs_size, action_size)

    def init(key):
        return core.init_state(key, None, jnp.zeros((num_envs, obs_size), jnp.float32))

    def random_action(state, obs, key):
        return jax.random.uniform(key, (num_envs, action_size), minval=-1.0, maxval=1.0)

    # Both branches return the learner alone, as in the mjx chunk: a replay that goes through
    # the cond comes out as a new buffer that XLA may have to copy. (Under vmap it does not; run
    # without vmap it copied the replay in and around the cond: see drivers.host_step.)
    def learn_and_act(state, next_obs, k_learn, k_act):
        state, metrics = core.learn(state, k_learn)
        return state.learner, core.policy(state, next_obs, k_act), metrics

    def store_and_act(state, next_obs, k_learn, k_act):
        return state.learner, random_action(state, next_obs, k_act), core.no_metrics(state, k_learn)

    def step(state: TrainState, obs, action, env_step, next_obs, learning):
        state = _record(state, obs, action, env_step, cfg.reward_scale)
        key, k_act, k_learn = jax.random.split(state.key, 3)
        state = state.replace(key=key)
        learner, action, metrics = jax.lax.cond(learning, learn_and_act, store_and_act,
                                                state, next_obs, k_learn, k_act)
        return state.replace(learner=learner), action, metrics

    def first_action(state: TrainState, obs, learning):
        key, k_act = jax.random.split(state.key)
        action = jax.lax.cond(learning, core.policy, random_action, state, obs, k_act)
        return state.replace(key=key), action

    def greedy(state: TrainState, obs):
        return core.greedy(state.learner.actor_params, state.obs_stats, obs)

    return HostTrain(init=init, step=step, greedy=greedy, first_action=first_action)
