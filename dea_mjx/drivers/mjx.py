"""The mjx backend: MJX envs step inside one compiled chunk with the replay and the updates.

One *iteration* of the chunk is

    key → k_act, k_learn
    obs ─π─▶ action ─env.step─▶ Batch row (obs, action, reward, next_obs before reset, flags)
    replay.add ▶ replay.sample [U·B] → [U, B] ▶ lax.scan(update) over U ▶ metrics (means)

and ``chunk`` loops over K iterations (a ``fori_loop`` with a traced K and a traced warm-up /
learning switch, so warm-up and learning chunks of every length share one compiled program);
nothing leaves the device inside it. Iteration i's key is ``fold_in(key, i)``: a run's result
does not depend on how it is cut into chunks. The host loop (``dea_mjx/runner.py``) only
logs, evaluates and checkpoints.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dea_mjx import parallel
from dea_mjx.drivers.common import abstract, eval_key, seed_keys, task_lengths, warmup_only
from dea_mjx.programs import Programs
from dea_mjx.train import episode_sums, eval_tally, make_core


class MjxTrain(NamedTuple):
    init: Any  # key -> TrainState
    chunk: Any  # (TrainState, iterations, learning) -> (TrainState, metrics); both may be traced
    evaluate: Any  # (TrainState, key) -> mean deterministic episode return
    core: Any  # the shared parts (dea_mjx/train.py: Core)


def make_mjx_train(cfg, env, eval_env, axis_name: str | None = None) -> MjxTrain:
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

    def collect(state, key, learning):
        """One vector step: warm-up actions before learning, the policy's after; the
        transitions go into the replay. Returns the episode sums of the step."""
        action = jax.lax.cond(learning, core.policy, core.warmup_action, state, state.obs, key)
        returns_before = state.env.episode_return
        env_state, step = env.step(state.env, action)
        state = core.record(state, state.obs, action, step)
        sums = episode_sums(returns_before, step.reward, step.terminated | step.truncated)
        return state.replace(env=env_state, obs=step.obs), sums

    def learned(state, key):  # the branch returns what learning changes: the env state and
        state, metrics = core.learn(state, key)  # (most often) the replay pass around it
        return core.changed(state), metrics

    def no_learning(state, key):
        return core.changed(state), core.no_metrics(state, key)

    def iteration(state, index, learning):
        """Vector step ``index`` of the run: its key depends on the index alone, so a run
        ends in the same state however it is cut into chunks (resume, another log_every)."""
        k_act, k_learn = jax.random.split(jax.random.fold_in(state.key, index))
        state, metrics = collect(state, k_act, learning)
        # `learning` is the same for every seed (an unbatched argument), so under vmap this
        # stays a real branch: warm-up iterations skip the update instead of computing it.
        parts, learner_metrics = jax.lax.cond(learning, learned, no_learning, state, k_learn)
        return core.with_changed(state, parts), metrics | learner_metrics

    def chunk(state, iterations, learning):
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

    return MjxTrain(init=init, chunk=chunk, evaluate=make_evaluate(core.greedy, eval_env), core=core)


def episode_returns(eval_env, act, key, observe=None):
    """One episode per env of ``eval_env`` from the reset ``key`` gives, acting with
    ``act(obs, t) -> action`` at step t: (each episode's return [E], what ``observe(env_state,
    alive)`` saw before each step, stacked over the steps; None without it). Jittable."""
    env_state, obs = eval_env.reset(key)

    def body(carry, t):
        env_state, obs, total, alive = carry
        seen = None if observe is None else observe(env_state, alive)
        env_state, step = eval_env.step(env_state, act(obs, t))
        total, alive = eval_tally(total, alive, step)
        return (env_state, step.obs, total, alive), seen

    zeros = jnp.zeros((eval_env.num_envs,))
    alive = jnp.ones((eval_env.num_envs,), bool)
    (_, _, total, _), seen = jax.lax.scan(body, (env_state, obs, zeros, alive), jnp.arange(eval_env.episode_length))
    return total, seen


def make_evaluate(greedy, eval_env):
    """Deterministic episodes on ``eval_env``: the mean return of tanh(mean) actions, where
    ``greedy(actor_params, obs_stats, obs)`` acts."""

    def evaluate(state, key):
        params, stats = state.learner.actor_params, state.obs_stats
        return jnp.mean(episode_returns(eval_env, lambda obs, t: greedy(params, stats, obs), key)[0])

    return evaluate


class MjxDriver:
    """Every seed's envs, replay and learner on the device; a chunk is one compiled call."""

    @staticmethod
    def updates_per_seed(cfg) -> int:
        """Every vector step after the warm-up makes U updates."""
        return max(0, cfg.vector_steps - cfg.warmup_vector_steps) * cfg.updates_per_step

    def __init__(self, cfg, spread: parallel.Spread, programs: Programs):
        from envs import MjxVecEnv, get_task

        task = get_task(cfg.env)
        local = parallel.local_config(cfg, spread.devices)  # one device's slice under "data"
        lengths = task_lengths(cfg) | {"seeds_axis": spread.seeds_axis}
        env = MjxVecEnv(task, local.parallel_envs, autoreset=cfg.autoreset, **lengths)
        eval_env = MjxVecEnv(task, cfg.eval_episodes, **lengths)
        trainer = make_mjx_train(local, env, eval_env, spread.axis_name)
        self.cfg, self.spread = cfg, spread
        keys = spread.init_keys(seed_keys(cfg))
        # Init traces the MJX reset: a lowered program from the cache skips that (seconds on a GPU).
        self.state = programs.compile_flat("init", spread.per_seed(trainer.init), keys)(keys)
        self._chunk = programs.compile_flat("chunk", spread.per_seed(trainer.chunk, shared=2), self.state,
                                            jnp.int32(1), jnp.bool_(False), donate_state=True)
        evaluate = spread.per_seed(trainer.evaluate, seeded=2)
        if spread.data:  # the parameters are replicated: evaluate device 0's copy
            self._evaluate = programs.lazy("evaluate", jax.jit(parallel.map_seeds(
                trainer.evaluate, spread.local_seeds, seeded=2)))
        elif jax.default_backend() == "cpu":  # the cores that would compile it also train
            self._evaluate = programs.lazy_flat("evaluate", evaluate)
        else:  # traced and compiled on the idle host while the first chunks train on the device
            self._evaluate = programs.in_background("evaluate", evaluate, abstract(self.state),
                                                    spread.place_seeds(eval_key(cfg, 0)))

    def advance(self, first: int, n: int, learning: bool) -> dict:
        self.state, metrics = self._chunk(self.state, jnp.int32(n), jnp.bool_(learning))
        metrics = jax.device_get(self.spread.first_device(metrics))  # data: the same on every device
        return metrics if learning else warmup_only(metrics)

    def evaluate(self, at: int) -> np.ndarray:
        state = self.spread.first_device(self.state) if self.spread.data else self.state
        return np.asarray(self._evaluate(state, self.spread.place_seeds(eval_key(self.cfg, at))))

    def save(self, ckpt, step: int, meta: dict) -> None:
        ckpt.save(step, self.state, meta)

    def restore(self, ckpt, step: int) -> dict:
        self.state, meta, _ = ckpt.restore(step, self.state)
        return meta

    def run_state(self):
        """Every seed's state as the run holds it (the replicated view under data parallel)."""
        return self.spread.first_device(self.state)

    def updates(self) -> int:
        return int(np.asarray(self.state.learner.step).reshape(-1)[0])

    def step_split(self) -> dict | None:
        return None  # one compiled chunk: no host-side split of a vector step

    def close(self) -> None:
        pass  # nothing outside the device to stop
