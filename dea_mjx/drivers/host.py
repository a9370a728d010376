"""The host backend: CPU MuJoCo envs (Gymnasium v5, dm_control) step in Python; the learner
is jitted, one call per env step for every seed (store the transition, U updates, the next
action), the paper's own protocol at one env per seed.
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import jax
import numpy as np

from dea_mjx import parallel
from dea_mjx.drivers.common import seed_keys, task_lengths
from dea_mjx.programs import Programs
from dea_mjx.train import episode_sums, eval_tally, make_core


class HostTrain(NamedTuple):
    init: Any  # key -> TrainState (without env state)
    step: Any  # (TrainState, obs, action, step, next_obs, learning) -> (TrainState, action, metrics)
    greedy: Any  # (TrainState, obs) -> action
    first_action: Any  # (TrainState, obs, learning) -> (TrainState, action)


def make_host_train(cfg, obs_size: int, action_size: int, num_envs: int) -> HostTrain:
    """The host path for one seed: envs step outside; these run once per env step.
    ``learning`` may be traced (one program for warm-up and learning steps)."""
    core = make_core(cfg, obs_size, action_size)

    def init(key):
        return core.init_state(key, None, np.zeros((num_envs, obs_size), np.float32))

    # Both branches return what learning changes, as in the mjx chunk: a replay that goes
    # through the cond comes out as a new buffer that XLA may have to copy. (Under vmap it does
    # not; run without vmap it copied the replay in and around the cond: see ``host_step``.)
    def learn_and_act(state, next_obs, k_learn, k_act):
        state, metrics = core.learn(state, k_learn)
        return core.changed(state), core.policy(state, next_obs, k_act), metrics

    def store_and_act(state, next_obs, k_learn, k_act):
        return core.changed(state), core.warmup_action(state, next_obs, k_act), core.no_metrics(state, k_learn)

    def step(state, obs, action, env_step, next_obs, learning):
        state = core.record(state, obs, action, env_step)
        key, k_act, k_learn = jax.random.split(state.key, 3)
        state = state.replace(key=key)
        parts, action, metrics = jax.lax.cond(learning, learn_and_act, store_and_act,
                                              state, next_obs, k_learn, k_act)
        return core.with_changed(state, parts), action, metrics

    def first_action(state, obs, learning):
        key, k_act = jax.random.split(state.key)
        action = jax.lax.cond(learning, core.policy, core.warmup_action, state, obs, k_act)
        return state.replace(key=key), action

    def greedy(state, obs):
        return core.greedy(state.learner.actor_params, state.obs_stats, obs)

    return HostTrain(init=init, step=step, greedy=greedy, first_action=first_action)


def host_step(spread: parallel.Spread, trainer: HostTrain):
    """The host path's per-env-step program over every seed. Always under ``vmap``, one seed
    too: without it, XLA on CPU copied the whole replay around the step's learning ``cond``
    on every call (a 1M-row replay made the update many times slower)."""
    return spread.per_seed(trainer.step, seeded=5, shared=1, squeeze=False)


def host_evaluate(env, greedy, state, seeds: int, episode_seeds=None) -> np.ndarray:
    """One episode per eval env with the action tanh(mean); returns the mean return per seed.

    ``env`` holds ``seeds × episodes`` host envs (seed-major); ``greedy(state, obs[S, k, obs])``
    is the jitted, seed-vmapped deterministic policy; ``episode_seeds`` fix each episode's
    initial state (``episode_seeds``: the evaluation's own, so that it can be played again).
    """
    return episode_returns(env, greedy, state, seeds, episode_seeds).reshape(seeds, -1).mean(axis=1)


def episode_returns(env, greedy, state, seeds: int, episode_seeds=None, on_step=None) -> np.ndarray:
    """Each eval env's return [seeds × episodes] of one episode (see ``host_evaluate``);
    ``on_step(env, alive)``, if given, is called after the reset and after every step with
    which episodes still run (a finished env has already restarted: its state is a new one)."""
    per_seed = env.num_envs // seeds
    obs = env.reset(episode_seeds)
    total = np.zeros(env.num_envs)
    alive = np.ones(env.num_envs, bool)
    if on_step is not None:
        on_step(env, alive)
    for _ in range(env.episode_length):
        action = np.asarray(greedy(state, obs.reshape(seeds, per_seed, -1)))
        step = env.step(action.reshape(env.num_envs, -1))
        total, alive = eval_tally(total, alive, step)
        if on_step is not None:
            on_step(env, alive)
        if not alive.any():
            break
        obs = step.obs
    return total


class HostDriver:
    """CPU MuJoCo envs in Python; the learner jitted, one call per env step for every seed."""

    @staticmethod
    def updates_per_seed(cfg) -> int:
        """U updates per vector step from the warm-up's last one (its transition is in the
        replay when the step's program runs)."""
        learning = cfg.vector_steps - cfg.warmup_vector_steps + (cfg.warmup_vector_steps > 0)
        return max(0, learning) * cfg.updates_per_step

    @staticmethod
    def make_env(task, seeds: list[int], workers: int, **lengths):
        """The vector env of ``seeds`` (one env each): CPU MuJoCo, in this process or in
        ``workers`` processes. A backend whose envs are other Python objects overrides this."""
        from envs import host_vec_env

        return host_vec_env(task, seeds, workers=workers, **lengths)

    def __init__(self, cfg, spread: parallel.Spread, programs: Programs):
        from envs import get_task

        task = get_task(cfg.env)
        S, E = cfg.seeds, cfg.parallel_envs
        # Env j of seed i: a seed of its own, disjoint from every eval env's.
        self.env = self.make_env(task, [(cfg.seed + i) * 1000 + j for i in range(S) for j in range(E)],
                                 cfg.env_workers, **task_lengths(cfg))
        self.eval_env = self.make_env(task, eval_seeds(cfg), cfg.eval_workers, **task_lengths(cfg))
        trainer = make_host_train(cfg, task.obs_size, task.action_size, E)
        self.cfg, self.S, self.E = cfg, S, E
        keys = spread.place_seeds(seed_keys(cfg))
        # Every program through the cache of lowered programs: a warm start traces no learner.
        self.state = programs.compile_flat("init", spread.per_seed(trainer.init), keys)(keys)
        self._step = programs.lazy_flat("step", host_step(spread, trainer), donate_state=True)
        self._first = programs.lazy_flat("first_action", spread.per_seed(trainer.first_action, seeded=2, shared=1))
        self._greedy = programs.lazy_flat("evaluate", spread.per_seed(trainer.greedy, seeded=2))
        self.obs = self._shaped(self.env.reset())
        self.action = None  # the first action is drawn by the first advance (or restored)
        self.returns = np.zeros((S, E))
        # This process's vector steps, apart for warm-up and learning: [steps, env, launch, wait].
        self.seconds = {"warmup": [0, 0.0, 0.0, 0.0], "learning": [0, 0.0, 0.0, 0.0]}
        self._compiled = False

    def _shaped(self, x) -> np.ndarray:
        return np.asarray(x).reshape((self.S, self.E) + np.shape(x)[1:])

    def _learning(self, t: int) -> bool:
        """Step t learns once the warm-up transitions are in the replay (t + 1 >= warm-up)."""
        return t + 1 >= self.cfg.warmup_vector_steps

    def advance(self, first: int, n: int, learning: bool) -> dict:
        S, E = self.S, self.E
        if self.action is None:
            self.state, action = self._first(self.state, self.obs, np.bool_(self._learning(-1)))
            self.action = np.asarray(action)
        finished_sum, finished_n, metrics = np.zeros(S), np.zeros(S), {}
        for t in range(first, first + n):
            start = time.perf_counter()
            step = self.env.step(self.action.reshape(S * E, -1))
            batch_step = type(step)(*(self._shaped(x) for x in step))
            done = batch_step.terminated | batch_step.truncated
            sums = episode_sums(self.returns, batch_step.reward, done)
            finished_sum += sums["return_sum"]
            finished_n += sums["episodes"]
            self.returns = np.where(done, 0.0, self.returns + batch_step.reward)
            next_obs = batch_step.obs
            stepped, learns = time.perf_counter(), self._learning(t)
            # A numpy flag, not a jnp one: a jnp scalar is one more dispatch and transfer per step.
            self.state, action, metrics = self._step(self.state, self.obs, self.action, batch_step,
                                                     next_obs, np.bool_(learns))
            launched = time.perf_counter()
            self.action = np.asarray(action)  # the env needs it now: the one sync per step
            self.obs = next_obs
            if not self._compiled:  # this process's first step compiled the program: not a step's time
                self._compiled = True
                continue
            split = self.seconds["learning" if learns else "warmup"]
            split[0] += 1
            split[1] += stepped - start
            split[2] += launched - stepped
            split[3] += time.perf_counter() - launched
        learned = self._learning(first + n - 1)
        metrics = jax.device_get(metrics) if learned else {}
        return metrics | {"train/episodes": finished_n,
                          "train/return": np.where(finished_n > 0, finished_sum / np.maximum(finished_n, 1), np.nan)}

    def step_split(self) -> dict:
        """Milliseconds per vector step in this process, warm-up and learning steps apart:
        stepping the envs (and shaping their output), launching the jitted step, and waiting
        for its action (the device's work, transfers included), over the ``steps`` it ran
        after its first (which compiles the step program)."""
        def per_step(steps, *seconds):
            ms = [round(1e3 * x / max(steps, 1), 4) for x in seconds]
            return {"steps": steps, **dict(zip(("env_ms", "launch_ms", "wait_ms"), ms))}
        return {phase: per_step(*split) for phase, split in self.seconds.items()}

    def evaluate(self, at: int) -> np.ndarray:
        return host_evaluate(self.eval_env, self._greedy, self.state, self.S, episode_seeds(self.cfg, at))

    def save(self, ckpt, step: int, meta: dict) -> None:
        host = {"env": self.env.get_state(), "obs": self.obs, "action": self.action,
                "returns": self.returns.reshape(-1).copy()}
        ckpt.save(step, self.state, meta, host)

    def restore(self, ckpt, step: int) -> dict:
        self.state, meta, host = ckpt.restore(step, self.state)
        self.env.set_state(host["env"])
        self.obs, self.action = host["obs"], host["action"]
        self.returns = np.asarray(host["returns"]).reshape(self.S, self.E)
        return meta

    def run_state(self):
        return self.state

    def updates(self) -> int:
        return int(np.asarray(self.state.learner.step).reshape(-1)[0])

    def close(self) -> None:
        """Stops the env worker processes, if any (after the last checkpoint read their envs)."""
        self.env.close()
        self.eval_env.close()


def eval_seeds(cfg) -> list[int]:
    """The seeds of the evaluation envs, seed-major: env j of seed i, disjoint from every
    training env's."""
    return [10**6 + (cfg.seed + i) * 1000 + j for i in range(cfg.seeds) for j in range(cfg.eval_episodes)]


def episode_seeds(cfg, at: int) -> list[int]:
    """The initial-state seeds of the episodes of the evaluation at env step ``at`` (one per
    eval env): a function of ``at`` alone, like the mjx backend's keys, so that a step is
    evaluated on the same episodes however the run was cut, and can be played again
    (``dea_mjx.play``)."""
    return [(s * 1_000_003 + at) % (2**31 - 1) for s in eval_seeds(cfg)]
