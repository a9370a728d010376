"""Backend drivers: what the one host loop (``dea_mjx/runner.py``) needs from a backend.

A driver owns the training state of every seed and offers five things:

    advance(first, n, learning) -> metrics   n vector steps from vector step ``first``
    evaluate(index) -> [seeds] returns       deterministic episodes (evaluation ``index``)
    save(ckpt, step, meta) / restore(ckpt, step) -> meta     the complete state, host envs too
    learner() -> LearnerState                the learner of seed 0's first device (for checks)
    updates() -> int                         gradient updates applied so far (per seed)

and may offer ``step_split() -> dict``: where a vector step's wall time went in this process
(the host driver: the envs, launching the jitted call, waiting for its action), which a run's
summary then carries.

``mjx``: envs step inside one jitted chunk program on the device. ``host``: CPU MuJoCo envs
step in Python, one jitted call per env step. ``DRIVERS`` maps a backend name to its driver:
a new backend is a new class here (or a module) plus one entry in that table.
"""

from __future__ import annotations

import time
from typing import Protocol

import jax
import jax.numpy as jnp
import numpy as np

from dea_mjx import parallel
from dea_mjx.config import Config
from dea_mjx.programs import Programs

TRAIN_KEYS = ("train/episodes", "train/return")  # the only metrics a warm-up chunk has


def seed_keys(cfg: Config) -> jax.Array:
    """Seed i of the run uses PRNGKey(seed + i): the same key a 1-seed run with that seed uses."""
    return jnp.stack([jax.random.PRNGKey(cfg.seed + i) for i in range(cfg.seeds)])


def eval_key(cfg: Config, index: int) -> jax.Array:
    """Evaluation keys are separate from the training stream, so evaluating changes nothing."""
    return jnp.stack([jax.random.fold_in(jax.random.PRNGKey(cfg.seed + i), 10_000 + index)
                      for i in range(cfg.seeds)])


def task_lengths(cfg: Config) -> dict:
    """Episode length and action repeat overrides for the env constructors (None = the task's)."""
    return dict(episode_length=cfg.episode_length or None, action_repeat=cfg.action_repeat or None)


def abstract(tree):
    """Shapes, dtypes and placement of ``tree``'s arrays: what a program is compiled for, without
    the buffers (which a donating call may delete meanwhile)."""
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding,
                                                       weak_type=x.weak_type), tree)


def warmup_only(metrics: dict) -> dict:
    """A warm-up chunk's learner metrics are placeholders (no update ran): drop them."""
    return {k: v for k, v in metrics.items() if k in TRAIN_KEYS}


class Driver(Protocol):
    def advance(self, first: int, n: int, learning: bool) -> dict: ...
    def evaluate(self, index: int) -> np.ndarray: ...
    def save(self, ckpt, step: int, meta: dict) -> None: ...
    def restore(self, ckpt, step: int) -> dict: ...
    def learner(self): ...
    def updates(self) -> int: ...
    def close(self) -> None: ...


class MjxDriver:
    """Every seed's envs, replay and learner on the device; a chunk is one compiled call."""

    def __init__(self, cfg: Config, spread: parallel.Spread, programs: Programs):
        from dea_mjx.train import make_mjx_train
        from envs import MjxVecEnv, get_task

        task = get_task(cfg.env)
        local = parallel.local_config(cfg, spread.devices)  # one device's slice under "data"
        lengths = task_lengths(cfg) | {"seeds_axis": spread.seeds_axis}
        env = MjxVecEnv(task, local.parallel_envs, **lengths)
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

    def evaluate(self, index: int) -> np.ndarray:
        state = self.spread.first_device(self.state) if self.spread.data else self.state
        return np.asarray(self._evaluate(state, self.spread.place_seeds(eval_key(self.cfg, index))))

    def save(self, ckpt, step: int, meta: dict) -> None:
        ckpt.save(step, self.state, meta)

    def restore(self, ckpt, step: int) -> dict:
        self.state, meta, _ = ckpt.restore(step, self.state)
        return meta

    def learner(self):
        return self.spread.first_device(self.state).learner

    def updates(self) -> int:
        return int(np.asarray(self.state.learner.step).reshape(-1)[0])

    def close(self) -> None:
        pass  # nothing outside the device to stop


def host_step(spread: parallel.Spread, trainer):
    """The host path's per-env-step program over every seed. Always under ``vmap``, one seed
    too: without it, XLA on CPU copied the whole replay around the step's learning ``cond``
    on every call (1M rows: 14 instead of 124 updates/s at N = 2, UTD 1)."""
    return spread.per_seed(trainer.step, seeded=5, shared=1, squeeze=False)


class HostDriver:
    """CPU MuJoCo envs in Python; the learner jitted, one call per env step for every seed."""

    def __init__(self, cfg: Config, spread: parallel.Spread, programs: Programs):
        from dea_mjx.train import make_host_train
        from envs import get_task, host_vec_env

        task = get_task(cfg.env)
        S, E = cfg.seeds, cfg.parallel_envs
        # Env j of seed i: a seed of its own, disjoint from every eval env's.
        self.env = host_vec_env(task, [(cfg.seed + i) * 1000 + j for i in range(S) for j in range(E)],
                                workers=cfg.env_workers, **task_lengths(cfg))
        self.eval_env = host_vec_env(task, [10**6 + (cfg.seed + i) * 1000 + j
                                            for i in range(S) for j in range(cfg.eval_episodes)],
                                     workers=cfg.eval_workers, **task_lengths(cfg))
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
        self.returns = np.zeros(S * E)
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
            self.returns += step.reward
            done = step.terminated | step.truncated
            finished_sum += (self.returns * done).reshape(S, E).sum(1)
            finished_n += done.reshape(S, E).sum(1)
            self.returns[done] = 0.0
            batch_step = type(step)(*(self._shaped(x) for x in step))
            next_obs = self._shaped(step.obs)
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

    def evaluate(self, index: int) -> np.ndarray:
        from dea_mjx.evaluate import host_evaluate

        return host_evaluate(self.eval_env, self._greedy, self.state, self.S)

    def save(self, ckpt, step: int, meta: dict) -> None:
        host = {"env": self.env.get_state(), "obs": self.obs, "action": self.action,
                "returns": self.returns.copy()}
        ckpt.save(step, self.state, meta, host)

    def restore(self, ckpt, step: int) -> dict:
        self.state, meta, host = ckpt.restore(step, self.state)
        self.env.set_state(host["env"])
        self.obs, self.action, self.returns = host["obs"], host["action"], host["returns"]
        return meta

    def learner(self):
        return self.state.learner

    def updates(self) -> int:
        return int(np.asarray(self.state.learner.step).reshape(-1)[0])

    def close(self) -> None:
        """Stops the env worker processes, if any (after the last checkpoint read their envs)."""
        self.env.close()
        self.eval_env.close()


DRIVERS: dict[str, type] = {"mjx": MjxDriver, "host": HostDriver}
