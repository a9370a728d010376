"""The benchmark's rows: ours (massive chunk, faithful step), the raw env ceiling and the
peers (Brax SAC, sbx), each timed with compilation apart from the steady state."""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from dea_mjx.bench.counts import program_cost
from dea_mjx.bench.kernels import launches
from dea_mjx.bench.measure import interleaved, peak_bytes, timed, with_rates


def bench_env_only(env_name: str, envs: int, steps: int, repeats: int) -> dict:
    """The ceiling: MJX stepping with uniform random actions in one jitted scan, no learning."""
    from envs import make_mjx

    env = make_mjx(env_name, envs)
    state, _ = jax.jit(env.reset)(jax.random.PRNGKey(0))

    @partial(jax.jit, donate_argnums=0)
    def roll(state, key):
        def body(state, k):
            action = jax.random.uniform(k, (envs, env.action_size), minval=-1, maxval=1)
            return env.step(state, action)[0], None
        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    box = {"state": state, "i": 0}

    def call():
        box["i"] += 1
        box["state"] = roll(box["state"], jax.random.PRNGKey(box["i"]))
        return box["state"].t

    first, times = timed(call, repeats)
    med = statistics.median(times)
    return {"kind": "env_only", "env": env_name, "parallel_envs": envs, "compile_s": first - med,
            "chunk_s": med, "env_steps_per_s": envs * steps / med}


def massive_call(env_name: str, envs: int, iterations: int, overrides: tuple[str, ...] = ()):
    """Ours, massive mode: (call, row, box). ``call`` runs the jitted mjx train chunk (collect +
    insert + U updates per iteration) for ``iterations`` vector steps, vmapped over ``seeds``;
    ``overrides`` are ``key=value`` settings (N, U, batch, regime, seeds, ...); ``row``
    describes it; ``box["state"]`` is the train state it advances."""
    from dea_mjx.drivers.common import seed_keys
    from dea_mjx.drivers.mjx import make_mjx_train
    from dea_mjx.config import load_config
    from dea_mjx.parallel import Spread
    from envs import make_mjx

    # No regime named: the defaults plus ``overrides`` (not the scale rule's massive preset).
    plain = [] if any(o.startswith("regime=") for o in overrides) else ["regime="]
    # backend=mjx: a task whose default is the host env (a Gymnasium or quadruped port) runs its port.
    cfg = load_config([f"env={env_name}", "backend=mjx", f"parallel_envs={envs}", "progress=false",
                       *plain, *overrides])
    spread = Spread(cfg, 1)  # the seeds mapped as training maps them
    env = make_mjx(env_name, envs, seeds_axis=spread.seeds_axis, autoreset=cfg.autoreset)
    trainer = make_mjx_train(cfg, env, env)
    state = jax.jit(spread.per_seed(trainer.init))(seed_keys(cfg))
    chunk_all = spread.per_seed(trainer.chunk, shared=2)

    @partial(jax.jit, donate_argnums=0)
    def chunk(state, n):
        return chunk_all(state, n, jnp.bool_(True))

    box = {"state": state}

    def call():
        box["state"], metrics = chunk(box["state"], jnp.int32(iterations))
        return metrics["critic/loss"]

    row = {"kind": cfg.algo, "mode": "massive", "env": env_name, "parallel_envs": envs,
           "ensemble_size": cfg.ensemble_size, "updates_per_step": cfg.updates_per_step,
           "batch_size": cfg.batch_size, "seeds": cfg.seeds, "overrides": list(overrides)}
    return call, row, box


def bench_massive(env_name: str, envs: int, iterations: int, repeats: int,
                  overrides: tuple[str, ...] = ()) -> dict:
    """Ours: the massive chunk (``massive_call``) timed, compile apart."""
    from dea_mjx import buffer

    call, row, box = massive_call(env_name, envs, iterations, overrides)
    first, times = timed(call, repeats)
    med = statistics.median(times)
    updates = row["updates_per_step"] * iterations / med  # per seed
    return {**row, "compile_s": first - med, "chunk_s": med,
            "env_steps_per_s": envs * iterations / med,  # per seed
            "updates_per_s": updates, "updates_per_s_total": row["seeds"] * updates,
            "replay_bytes": buffer.nbytes(jax.tree.map(lambda x: x[0], box["state"].replay)),
            "peak_device_bytes": peak_bytes()}


def faithful_call(obs_size: int, action_size: int, ensemble: int, updates: int, seeds: int,
                  steps: int, batch: int = 256, buffer: int = 100_000, overrides: tuple[str, ...] = ()):
    """Ours, faithful mode: (call, row). ``call`` runs the host path's per-env-step jitted call
    (store, U updates, next action) ``steps`` times; ``overrides`` are extra ``key=value``
    settings; ``row`` describes it, for ``updates * steps`` updates per call and seed."""
    from dea_mjx.drivers.common import seed_keys
    from dea_mjx.drivers.host import host_step, make_host_train
    from dea_mjx.config import load_config
    from dea_mjx.parallel import Spread
    from envs.types import EnvStep

    cfg = load_config(["env=Hopper-v5", f"ensemble_size={ensemble}", f"updates_per_step={updates}",
                       f"seeds={seeds}", f"batch_size={batch}", f"buffer_size={buffer}", *overrides])
    trainer = make_host_train(cfg, obs_size, action_size, 1)
    spread = Spread(cfg, 1)  # the seeds mapped as training maps them
    state = jax.jit(spread.per_seed(trainer.init))(seed_keys(cfg))
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(seeds, 1, obs_size)).astype(np.float32)
    action = np.zeros((seeds, 1, action_size), np.float32)
    env_step = EnvStep(obs, obs, np.ones((seeds, 1), np.float32), np.zeros((seeds, 1), bool),
                       np.zeros((seeds, 1), bool))
    box, learning = {"state": state}, jnp.bool_(True)
    start = time.perf_counter()  # compiled ahead, so the program's kernels can be counted
    step_fn = jax.jit(host_step(spread, trainer), donate_argnums=0).lower(
        state, obs, action, env_step, obs, learning).compile()
    ahead_s = time.perf_counter() - start

    def call():
        for _ in range(steps):
            box["state"], act, _ = step_fn(box["state"], obs, action, env_step, obs, learning)
            np.asarray(act)  # the host needs the action every step, as in training
        return act

    cost = program_cost(step_fn)  # one update of all seeds (the loop's body), with the store and action
    row = {"kind": cfg.algo, "mode": "faithful", "ensemble_size": ensemble, "updates_per_step": updates,
           "seeds": seeds, "batch_size": batch, "compile_ahead_s": ahead_s,
           "launches": launches(step_fn.as_text()),
           "gflop_per_update": cost["flops"] / 1e9, "gbytes_per_update": cost["bytes"] / 1e9}
    return call, row


def bench_faithful(obs_size: int, action_size: int, ensemble: int, updates: int, seeds: int,
                   steps: int, repeats: int, batch: int = 256, buffer: int = 100_000,
                   overrides: tuple[str, ...] = ()) -> dict:
    """Ours, faithful mode, timed alone (see ``faithful_call``)."""
    call, row = faithful_call(obs_size, action_size, ensemble, updates, seeds, steps, batch, buffer, overrides)
    first, times = timed(call, repeats)
    return with_rates(row, first, times, updates * steps)


def compared_rows(callers: list, repeats: int, updates_per_call: int, key: str, values: tuple,
                  ratio: str) -> list[dict]:
    """The callers' rows, ``key`` set to its value in each, timed interleaved; each row after
    the first with ``ratio``: its updates/s over the first's."""
    timings = interleaved([call for call, _ in callers], repeats)
    rows = [with_rates(row | {key: value}, first, times, updates_per_call)
            for (_, row), (first, times), value in zip(callers, timings, values)]
    for row in rows[1:]:
        row[ratio] = row["updates_per_s_per_seed"] / rows[0]["updates_per_s_per_seed"]
    return rows


def bench_brax_sac(env_name: str, envs: int, updates: int, batch: int, steps: int,
                   min_replay: int = 8192, like_ours: bool = False) -> dict:
    """The peer: ``brax.training.agents.sac`` (2 critics) on the same task, envs, batch, U.
    ``like_ours``: also our massive preset's learner settings (obs normalisation, LayerNorm
    critic, Adam 3e-4, γ 0.99), so the pair differs only in the code."""
    import functools

    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as brax_sac

    from dea_mjx.brax_sac import shim_brax_replication
    from envs import get_task
    from envs.mjx import load_upstream

    shim_brax_replication()
    task = get_task(env_name)
    reports = []
    start = time.perf_counter()

    def progress(step, metrics):
        reports.append((step, time.perf_counter() - start, dict(metrics)))

    extra = {}
    if like_ours:
        extra |= dict(normalize_observations=True, learning_rate=3e-4, discounting=0.99,
                      network_factory=functools.partial(sac_networks.make_sac_networks,
                                                        q_network_layer_norm=True))
    if task.playground_name is not None:  # Playground envs need Playground's Brax wrapper
        from mujoco_playground import wrapper

        extra["wrap_env_fn"] = wrapper.wrap_for_brax_training
    brax_sac.train(environment=load_upstream(task), num_timesteps=steps, **extra,
                   episode_length=task.episode_length, num_envs=envs, num_eval_envs=16,
                   batch_size=batch, grad_updates_per_step=updates, min_replay_size=min_replay,
                   max_replay_size=1_000_000, num_evals=4, progress_fn=progress, seed=0)
    sps = [float(m["training/sps"]) for _, _, m in reports if "training/sps" in m]
    return {"kind": "brax", "mode": "massive", "env": env_name, "parallel_envs": envs, "like_ours": like_ours,
            "ensemble_size": 2, "updates_per_step": updates, "batch_size": batch,
            "compile_s": reports[1][1] - reports[0][1] if len(reports) > 1 else float("nan"),
            "env_steps_per_s": statistics.median(sps) if sps else float("nan"),
            "updates_per_s": (statistics.median(sps) if sps else float("nan")) * updates / envs,
            "total_s": time.perf_counter() - start, "reports": len(reports)}


def sbx_call(ensemble: int, updates: int, batch: int, warmup_steps: int, steps: int):
    """The CPU peer: (call, row) for sbx's SAC (JAX Stable Baselines) on Hopper-v5 with
    ``ensemble`` critics, ``updates`` gradient steps per env step, batch ``batch``, its 1M-row
    replay. ``call`` is one ``learn`` of ``steps`` env steps (the first also takes the warm-up
    steps and compiles the update); its time includes sbx's own Gymnasium env step and replay
    sampling, a few per cent of an env step of 20 updates. sbx is not a dependency: install
    it in a separate virtualenv (docs/benchmarks.md says how)."""
    try:
        from sbx import SAC
    except ImportError as err:
        raise SystemExit(f"error: --modes sbx needs sbx-rl ({err}); see docs/benchmarks.md") from err
    import gymnasium as gym

    model = SAC("MlpPolicy", gym.make("Hopper-v5"), batch_size=batch, gradient_steps=updates,
                train_freq=1, learning_starts=warmup_steps, buffer_size=1_000_000, seed=0,
                policy_kwargs={"n_critics": ensemble, "net_arch": [256, 256]}, verbose=0)
    def call():
        first = model.num_timesteps == 0  # the first call also takes the warm-up steps
        model.learn(total_timesteps=warmup_steps + steps if first else steps, reset_num_timesteps=first)

    row = {"kind": "sbx-sac", "mode": "faithful", "ensemble_size": ensemble, "updates_per_step": updates,
           "seeds": 1, "batch_size": batch}
    return call, row


def bench_compile(env_name: str, envs: int, seeds: int, sets: tuple[str, ...], quick: bool) -> list[dict]:
    """A short real run (``python -m dea_mjx.run``, ``regime=massive``) twice on one empty
    compilation cache: cold, then warm (the same command). Each row: start to the first
    learning log point, the run's wall time and, per compiled program, lowering and compile (or
    cache load) seconds and whether it came from the cache; the warm row adds warm / cold."""
    import subprocess

    warmup = 256 if quick else 8192
    total = max(4 * warmup, 64 * envs) // envs * envs  # warm-up, then a few learning log points
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for run in ("cold", "warm"):
            out = Path(tmp) / run
            keys = ["regime=massive", f"env={env_name}", f"parallel_envs={envs}", f"seeds={seeds}",
                    f"warmup_steps={warmup}", f"total_steps={total}", f"log_every={total // 2}",
                    f"eval_every={total}", "eval_episodes=2", "progress=false",
                    *(["buffer_size=100000"] if quick else []), *sets,
                    f"compile_cache={Path(tmp) / 'cache'}", f"out_dir={out}"]
            start = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "dea_mjx.run", *keys], capture_output=True, text=True)
            if done.returncode != 0:
                raise SystemExit(f"error: the {run} run failed:\n{done.stderr[-2000:]}")
            summary = json.loads((out / "summary.json").read_text())
            rows.append({"kind": "compile", "mode": run, "env": env_name, "parallel_envs": envs,
                         "seeds": seeds, "total_steps": total, "sets": list(sets),
                         "process_s": time.perf_counter() - start, "wall_s": summary["wall_s"],
                         "start_to_first_learning_log_s": summary["start_to_first_learning_log_s"],
                         "startup": summary.get("startup"),
                         "programs": summary["compile"]["programs"],
                         "compile_s": summary["compile"]["seconds"],
                         "cache_hits": summary["compile"]["cache_hits"]})
    cold, warm = rows
    warm["warm_over_cold"] = {key: warm[key] / cold[key] for key in
                              ("start_to_first_learning_log_s", "wall_s", "process_s")}
    return rows


def bench_loop(env_name: str, seeds: int, quick: bool, workers: int = 0, settings: tuple = ()) -> dict:
    """The host path as trained: a short real run (interactive regime: N = 2, UTD 1, one env
    per seed) and where its vector steps went (the summary's ``step_split``: the envs,
    launching the jitted step, waiting for its action), beside the same sizes' jitted step
    timed alone on fixed inputs (``faithful_call``); ``loop_over_alone`` is what the loop adds
    to the call. The run ends with one evaluation of the study cells' size (10 episodes per
    seed; 2 with ``quick``), timed as ``evaluate_s``. ``workers`` steps the training and the
    evaluation envs in that many processes each (``env_workers``, ``eval_workers``)."""
    from dea_mjx.config import load_config
    from dea_mjx.runner import train
    from envs import get_task

    task = get_task(env_name)
    warmup, total = (300, 1300) if quick else (1000, 6000)
    episodes = 2 if quick else 10
    with tempfile.TemporaryDirectory() as tmp:
        keys = dict(item.split("=", 1) for item in (
            f"env={env_name}", "backend=host", "regime=interactive", f"seeds={seeds}",
            f"warmup_steps={warmup}", f"total_steps={total}", "eval_every=0", f"eval_episodes={episodes}",
            "buffer_size=100000", "progress=false", "compile_cache=off", f"env_workers={workers}",
            f"eval_workers={workers}", *settings))  # a --set replaces the row's own value
        cfg = load_config([f"{k}={v}" for k, v in keys.items()] + [f"out_dir={tmp}/run"])
        summary = train(cfg)
    calls = 20 if quick else 100  # steps per timed call of the step alone
    call, _ = faithful_call(task.obs_size, task.action_size, 2, 1, seeds, calls)
    _, times = timed(call, 5)
    alone_ms = statistics.median(times) / calls * 1e3
    split = summary["step_split"]["learning"]  # the learning steps, as the call alone is one
    in_loop = split["launch_ms"] + split["wait_ms"]
    startup = summary["startup"]
    return {"kind": "dea", "mode": "loop", "env": env_name, "ensemble_size": 2, "updates_per_step": 1,
            "seeds": seeds, "env_workers": cfg.env_workers, "eval_workers": cfg.eval_workers,
            "total_steps": cfg.total_steps, "warmup_steps": cfg.warmup_steps, **split,
            "warmup_split": summary["step_split"]["warmup"], "wall_s": summary["wall_s"],
            "evaluate_s": summary["evaluate_s"], "eval_envs": seeds * cfg.eval_episodes,
            "driver_build_s": startup["driver_ready_s"] - startup["driver_start_s"],
            "call_alone_ms": alone_ms, "loop_over_alone": in_loop / alone_ms,
            "env_steps_per_s_per_seed": 1e3 / (split["env_ms"] + in_loop)}


def gflop(row: dict) -> str:
    return f"{row['flops'] / 1e9:.2f}" if "flops" in row else "-"  # rows from before the count had none


def markdown(results: list[dict]) -> str:
    counted = [r for r in results if r["kind"] == "launches"]
    passes = [r for r in results if r["kind"] == "passes" and "error" not in r]
    results = [r for r in results if r["kind"] not in ("launches", "flags", "flags_summary", "passes")]
    lines = ["| kind | mode | env | envs | N | U | seeds | env-steps/s per seed | updates/s per seed "
             "| updates/s total | compile s | peak MiB |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    if counted:
        lines = ["| side | update | platform | batch | U | kernels per update | GFLOP per update |",
                 "|---|---|---|---|---|---|---|"]
        lines += [f"| {r['side']} | {r['shape']} | {r['platform']} | {r['batch_size']} | {r['updates_per_step']} "
                  f"| {r['per_update']} | {gflop(r)} |" for r in counted] + ([""] + lines if results else [])
    for r in results:
        peak = r.get("peak_device_bytes")
        ups = r.get("updates_per_s", r.get("updates_per_s_per_seed"))
        total = r.get("updates_per_s_total", ups)
        lines.append("| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.1f} | {} |".format(
            r["kind"] + (" (like ours)" if r.get("like_ours") else ""), r.get("mode", "-"),
            r.get("env", "-"), r.get("parallel_envs", 1),
            r.get("ensemble_size", "-"), r.get("updates_per_step", "-"), r.get("seeds", 1),
            f"{r['env_steps_per_s']:,.0f}" if "env_steps_per_s" in r else "-",
            f"{ups:,.0f}" if ups else "-", f"{total:,.0f}" if total else "-",
            r.get("compile_s", r.get("compile_ahead_s", 0.0)), f"{peak / 2**20:,.0f}" if peak else "-"))
    if passes:
        lines += ["", "| pass | matmuls | critic_kernel | rows, chunk, warps, stages, columns, grad rows, grad columns "
                  "| seeds "
                  "| µs per pass | over XLA |", "|---|---|---|---|---|---|---|"]
        lines += [f"| {r['pass']} | {r['matmul_dtype']} | {r['critic_kernel']} | "
                  f"{', '.join(str(r[k]) for k in TILE_KEYS if k in r) or '-'} "
                  f"| {r['seeds']} | {r['us_per_pass']:,.1f} | {r['over_xla']:.2f} |" for r in passes]
    profiles = [r for r in results if r.get("mode") == "profile"]
    if profiles:
        lines += ["", "| kind | env | envs | N | U | seeds | wall µs per update | busy µs per update "
                  "| busy share | kernels per update | costliest kernels (share of busy) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in profiles:
            top = ", ".join(f"{k['name']} ({k['share']:.0%})" for k in r["top"][:3])
            lines.append(f"| {r['kind']} | {r.get('env', '-')} | {r.get('parallel_envs', 1)} | "
                         f"{r['ensemble_size']} | {r['updates_per_step']} | {r['seeds']} | "
                         f"{r['wall_us_per_update']:,.0f} | {r['busy_us_per_update']:,.0f} | "
                         f"{r['busy_share']:.2f} | {r['kernels_per_update']:.0f} | {top} |")
    return "\n".join(lines)


# The kernels' tiles the ``passes`` rows time (``dea_mjx/fused.py``'s ``Tile``).
TILE_KEYS = ("rows", "chunk", "warps", "stages", "columns", "grad_rows", "grad_columns")
FUSED_TILES = ((128, 128, 8, 2, 0, 64, 64), (128, 64, 8, 2, 0, 64, 64), (128, 128, 8, 1, 0, 64, 64),
               (128, 64, 8, 2, 64, 64, 64), (128, 128, 8, 2, 0, 32, 64), (128, 128, 8, 2, 0, 64, 128),
               (128, 128, 8, 2, 0, 128, 64))


def passes_rows(seeds: int, repeats: int, passes: int = 20, batch: int = 256, tiles=FUSED_TILES,
                dtypes=("float32", "bfloat16")) -> list[dict]:
    """The critic passes of ``critic_kernel`` alone, at the faithful sizes (N = 10, Hopper's
    input, ``seeds`` vmapped): ``passes`` forward passes (``forward``), forward-and-input-
    gradient passes (``actor``: ∂ΣQ/∂a) and forward-and-parameter-gradient passes (``critic``:
    ∂ΣQ²/∂θ, the critic step's) per call, by XLA (the critics' form of an update) and by the
    kernels at each tile, on each matmul dtype, interleaved. ``over_xla`` is the row's passes/s
    over XLA's on the same dtype."""
    from dea_mjx import fused
    from dea_mjx.config import load_config
    from dea_mjx.learner import networks

    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    obs = jax.random.normal(keys[1], (passes, seeds, batch, 11))
    action = jnp.tanh(jax.random.normal(keys[2], (passes, seeds, batch, 3)))

    def forms(dtype):
        _, critic = networks(load_config(["env=Hopper-v5", "ensemble_size=10", f"matmul_dtype={dtype}"]), 3)
        yield "xla", {}, critic.apply
        for tile in (fused.Tile(*t) for t in tiles):
            yield "fused", tile._asdict(), partial(fused.critic_q, matmul_dtype=dtype, tile=tile)

    def program(q, pass_kind):
        def one(p, o, a):
            if pass_kind == "forward":
                return jnp.sum(q(p, o, a))
            if pass_kind == "critic":
                grads = jax.grad(lambda params: jnp.sum(q(params, o, a) ** 2))(p)
                return sum(jnp.sum(g) for g in jax.tree.leaves(grads))
            return jnp.sum(jax.grad(lambda act: jnp.sum(q(p, o, act)))(a))
        per_seed = jax.vmap(one)  # the seeds, as training maps them
        return jax.jit(lambda p, o, a: jax.lax.map(lambda xs: per_seed(p, *xs), (o, a)))

    _, critic = networks(load_config(["env=Hopper-v5", "ensemble_size=10"]), 3)
    params = jax.vmap(lambda k: critic.init(k, jnp.zeros((1, 11)), jnp.zeros((1, 3))))(
        jax.random.split(keys[0], seeds))
    rows, callers = [], []
    for dtype in dtypes:
        for pass_kind in ("forward", "actor", "critic"):
            for kernel, tile, q in forms(dtype):
                about = {"kind": "passes", "pass": pass_kind, "matmul_dtype": dtype, "critic_kernel": kernel,
                         **tile, "seeds": seeds, "batch_size": batch, "ensemble_size": 10}
                fn = program(q, pass_kind)
                try:
                    start = time.perf_counter()
                    jax.block_until_ready(fn(params, obs, action))
                    compile_s = time.perf_counter() - start
                except Exception as err:  # a tile the GPU's compiler refuses: the row says so
                    rows.append(about | {"error": f"{type(err).__name__}: {str(err)[:300]}"})
                    continue
                callers.append((lambda fn=fn: jax.block_until_ready(fn(params, obs, action)),
                                about | {"compile_s": compile_s}))
    timings = interleaved([call for call, _ in callers], repeats)
    for (_, row), (first, times) in zip(callers, timings):
        median = statistics.median(times)
        rows.append(row | {"us_per_pass": median / passes * 1e6, "passes_per_s": passes / median})
    for row in rows:
        xla = [r for r in rows if (r["pass"], r["matmul_dtype"]) == (row["pass"], row["matmul_dtype"])
               and r["critic_kernel"] == "xla" and "error" not in r]
        if xla and "error" not in row:
            row["over_xla"] = row["passes_per_s"] / xla[0]["passes_per_s"]
    return rows
