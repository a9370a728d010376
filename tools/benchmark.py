"""Throughput benchmark: ours (``dea``) vs the raw env ceiling (``env_only``), side by side.

    python tools/benchmark.py --quick --out bench.json          # CPU: ~2.5 min for massive,faithful; each peer row adds 1-2 min
    python tools/benchmark.py --out bench.json                  # the GPU table

Per configuration it reports compile time apart from steady state (median over timed
chunks): env-steps/s, gradient updates/s, wall time per chunk, peak device memory (where the
backend reports it) and replay bytes. ``--markdown`` prints the table.
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import os
import platform
import re
import statistics
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from dea_mjx.networks import MATMUL_DTYPES  # noqa: E402  (float32, then bfloat16)
from dea_mjx.reliability import write_atomic  # noqa: E402


def device_info() -> dict:
    dev = jax.devices()[0]
    return {"platform": dev.platform, "device": getattr(dev, "device_kind", str(dev)),
            "jax": jax.__version__, "host": platform.machine(), "devices": jax.device_count(),
            "xla_flags": os.environ.get("XLA_FLAGS", "")}  # e.g. an autotuning level under test


def peak_bytes() -> int | None:
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use")


def seconds(fn) -> float:
    """Wall seconds of one call, until its outputs are ready."""
    start = time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - start


def timed(fn, repeats: int):
    """(first call seconds incl. compile, [steady-state seconds per call])."""
    first = seconds(fn)
    return first, [seconds(fn) for _ in range(repeats)]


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
    from dea_mjx.config import load_config
    from dea_mjx.drivers import seed_keys
    from dea_mjx.parallel import Spread
    from dea_mjx.train import make_mjx_train
    from envs import make_mjx

    # No regime named: the defaults plus ``overrides`` (not the scale rule's massive preset).
    plain = [] if any(o.startswith("regime=") for o in overrides) else ["regime="]
    # backend=mjx: a task whose default is the host env (a Gymnasium or quadruped port) runs its port.
    cfg = load_config([f"env={env_name}", "backend=mjx", f"parallel_envs={envs}", "progress=false",
                       *plain, *overrides])
    spread = Spread(cfg, 1)  # the seeds mapped as training maps them
    env = make_mjx(env_name, envs, seeds_axis=spread.seeds_axis)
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
    from dea_mjx.config import load_config
    from dea_mjx.drivers import host_step, seed_keys
    from dea_mjx.parallel import Spread
    from dea_mjx.train import make_host_train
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

    row = {"kind": cfg.algo, "mode": "faithful", "ensemble_size": ensemble, "updates_per_step": updates,
           "seeds": seeds, "batch_size": batch, "compile_ahead_s": ahead_s,
           "launches": launches(step_fn.as_text())}
    return call, row


_OPCODE = re.compile(r"^\s*(?:ROOT\s+)?%?[\w.\-]+\s*=\s*(?:\([^=]*?\)|\S+)\s+([\w\-]+)\(")
_NOT_LAUNCHED = {"parameter", "constant", "get-tuple-element", "tuple", "bitcast", "while",
                 "conditional", "call", "after-all", "partition-id", "replica-id", "opt-barrier"}


def launches(hlo: str) -> dict:
    """What an optimised program launches, read from its HLO text: the instructions that run
    as a kernel of their own (a fusion, a GEMM custom call, a copy, ...; on a CPU a loop nest
    or library call) in the entry computation and in the largest loop body or branch, which
    in the step program is one update (one iteration of the scan of U). Computations that are a fusion's
    body, a reduction's or sort's operator or a loop's condition are not counted: they run
    inside another instruction. A ``lax.cond`` branch counts as a loop body here: with U = 1
    the update is the learning branch. Approximate (nested loops, e.g. the PRNG's, count once)."""
    inner = set(re.findall(r"(?:calls|to_apply|condition|comparator)=%?([\w.\-]+)", hlo))
    bodies = set(re.findall(r"body=%?([\w.\-]+)", hlo))
    for branches in re.findall(r"branch_computations=\{([^}]*)\}", hlo):
        bodies |= {b.strip().lstrip("%") for b in branches.split(",")}
    bodies |= set(re.findall(r"(?:true|false)_computation=%?([\w.\-]+)", hlo))
    per: dict[str, collections.Counter] = {}
    name, entry = None, None
    for line in hlo.splitlines():
        head = re.match(r"^(ENTRY\s+)?%?([\w.\-]+)\s.*\{\s*$", line)
        if head:
            name = head.group(2)
            entry = name if head.group(1) else entry
            per[name] = collections.Counter()
            continue
        match = _OPCODE.match(line)
        if match and name is not None and match.group(1) not in _NOT_LAUNCHED:
            per[name][match.group(1)] += 1
    loops = sorted((per[b] for b in bodies if b in per and b not in inner), key=lambda c: -sum(c.values()))
    body = loops[0] if loops else collections.Counter()
    return {"entry": sum(per.get(entry, {}).values()), "largest_loop_body": sum(body.values()),
            "largest_loop_body_by_opcode": dict(body.most_common())}


def read_trace(folder: Path) -> list[dict]:
    """The events of the one profile that ``jax.profiler.trace(folder, create_perfetto_trace=True)``
    wrote under ``folder`` (its Chrome-trace JSON: ``traceEvents``)."""
    (path,) = Path(folder).glob("plugins/profile/*/perfetto_trace.json.gz")
    with gzip.open(path, "rb") as fp:
        return json.load(fp)["traceEvents"]


KERNEL_CLASSES = (  # (class, name fragments), first match wins; the rest is "other"
    ("matmul", ("gemm", "xmma", "cublas", "cutlass", "dot")),
    ("copy", ("memcpy", "memset", "copy")),
    ("reduction", ("reduce",)),
    ("gather/scatter", ("gather", "scatter", "dynamic_update_slice", "dynamic_slice")),
    ("solver", ("potrf", "trsm", "getrf", "cholesky")),
    ("elementwise", ("loop_", "input_", "fusion")),
)


def kernel_class(name: str) -> str:
    """A kernel's kind from its name (XLA's fusion names say their root op: ``loop_add_fusion``,
    ``input_reduce_fusion``, ``gemm_fusion_dot``; cuBLAS and cuSOLVER kernels say theirs)."""
    low = name.lower()
    return next((kind for kind, parts in KERNEL_CLASSES if any(p in low for p in parts)), "other")


def kernel_table(events: list[dict], updates: int, top: int = 12) -> dict:
    """Per update, from a profile's events: the device's busy microseconds (the kernels'
    durations summed), the kernels run, and the ``top`` kernels by time. On a GPU the kernels
    are the complete ("X") events on the device process's stream lines; where there is no
    device process (a CPU), XLA's own events on the host's runtime threads stand in for them
    (there they run on several threads at once, so the busy time can exceed the wall time)."""
    names = {(e["pid"], e.get("tid")): e["args"]["name"] for e in events
             if e.get("ph") == "M" and e.get("name") in ("process_name", "thread_name")}
    process = {pid: name for (pid, tid), name in names.items() if tid is None}
    devices = {pid for pid, name in process.items() if name.startswith("/device:")}
    if devices:
        streams = {key for key, name in names.items() if key[0] in devices and name.startswith("Stream")}
        keep = (lambda e: (e["pid"], e.get("tid")) in streams) if streams else (lambda e: e["pid"] in devices)
    else:
        runtime = {key for key, name in names.items() if key[1] is not None and name.startswith("tf_XLA")}
        keep = lambda e: ((e["pid"], e.get("tid")) in runtime and "::" not in e["name"]  # noqa: E731
                          and not e["name"].startswith("end:"))
    total, count, details = collections.Counter(), collections.Counter(), {}
    for e in events:
        if e.get("ph") == "X" and keep(e):
            total[e["name"]] += float(e.get("dur", 0.0))
            count[e["name"]] += 1
            # What the profiler says of a kernel (its HLO op, the JAX name stack, ...), kept
            # from its first event: a fusion's name alone does not say which code it runs.
            details.setdefault(e["name"], {k: str(v)[:300] for k, v in (e.get("args") or {}).items()})
    busy = sum(total.values())
    by_class: dict = {}
    for name, us in total.items():
        row = by_class.setdefault(kernel_class(name), {"us_per_update": 0.0, "per_update": 0.0})
        row["us_per_update"] += us / updates
        row["per_update"] += count[name] / updates
    for row in by_class.values():
        row["share"] = row["us_per_update"] * updates / busy if busy else 0.0
    return {"device_lines": sorted({names[k] for k in names if k[0] in devices and k[1] is not None}),
            "busy_us_per_update": busy / updates, "kernels_per_update": sum(count.values()) / updates,
            "by_class": dict(sorted(by_class.items(), key=lambda kv: -kv[1]["us_per_update"])),
            "top": [{"name": name, "per_update": count[name] / updates, "us_per_update": us / updates,
                     "share": us / busy if busy else 0.0, **({"args": details[name]} if details[name] else {})}
                    for name, us in total.most_common(top)]}


def profile(call, updates_per_call: int, calls: int = 2) -> dict:
    """``call`` (compiled and run once first) ``calls`` times under the JAX profiler: the wall
    microseconds per update beside the trace's kernel table, and the share of the wall the
    device was busy (well under 1: launches and host syncs, not kernels, set the pace)."""
    call()
    with tempfile.TemporaryDirectory() as folder:
        with jax.profiler.trace(folder, create_perfetto_trace=True):
            start = time.perf_counter()
            for _ in range(calls):
                np.asarray(call())
            wall = time.perf_counter() - start
        table = kernel_table(read_trace(folder), calls * updates_per_call)
    wall_us = 1e6 * wall / (calls * updates_per_call)
    return {"wall_us_per_update": wall_us, "busy_share": table["busy_us_per_update"] / wall_us, **table}


def with_rates(row: dict, first: float, times: list[float], updates_per_call: int) -> dict:
    """The row with compile seconds and median updates/s from a caller's timings."""
    med = statistics.median(times)
    row = dict(row)
    return {**row, "compile_s": first - med + row.pop("compile_ahead_s", 0.0), "chunk_s": med,
            "updates_per_s_per_seed": updates_per_call / med,
            "updates_per_s_total": row["seeds"] * updates_per_call / med}


def bench_faithful(obs_size: int, action_size: int, ensemble: int, updates: int, seeds: int,
                   steps: int, repeats: int, batch: int = 256, buffer: int = 100_000,
                   overrides: tuple[str, ...] = ()) -> dict:
    """Ours, faithful mode, timed alone (see ``faithful_call``)."""
    call, row = faithful_call(obs_size, action_size, ensemble, updates, seeds, steps, batch, buffer, overrides)
    first, times = timed(call, repeats)
    return with_rates(row, first, times, updates * steps)


def dtype_rows(callers: list, repeats: int, updates_per_call: int) -> list[dict]:
    """The callers' rows, one per ``MATMUL_DTYPES`` (float32, bfloat16), timed interleaved; the
    bfloat16 row with its speed-up."""
    timings = interleaved([call for call, _ in callers], repeats)
    rows = [with_rates(row | {"matmul_dtype": dtype}, first, times, updates_per_call)
            for (_, row), (first, times), dtype in zip(callers, timings, MATMUL_DTYPES)]
    rows[1]["bf16_over_f32"] = rows[1]["updates_per_s_per_seed"] / rows[0]["updates_per_s_per_seed"]
    return rows


def interleaved(calls: list, repeats: int) -> list[tuple[float, list[float]]]:
    """(first call seconds, [steady-state seconds]) per call, the repeats taken in turn
    (A, B, C, A, B, C, ...) so that a noisy neighbour slows every row alike."""
    firsts = [seconds(fn) for fn in calls]
    times = [[] for _ in calls]
    for _ in range(repeats):
        for fn, out in zip(calls, times):
            out.append(seconds(fn))
    return list(zip(firsts, times))


def bracketed(before: dict, after: dict) -> dict:
    """One peer row from its runs before and after ours: the rates the mean of the two, each
    run's kept in ``env_steps_per_s_per_run``."""
    rates = [before["env_steps_per_s"], after["env_steps_per_s"]]
    return {**before, "env_steps_per_s": statistics.mean(rates),
            "updates_per_s": statistics.mean([before["updates_per_s"], after["updates_per_s"]]),
            "env_steps_per_s_per_run": rates, "total_s": before["total_s"] + after["total_s"]}


def shim_brax_replication() -> None:
    """brax 0.14.2's SAC calls ``jax.device_put_replicated``, which current jax removed: stand in
    a stack-and-``device_put`` (one copy per device, leading device axis, as before)."""
    if getattr(jax, "_dea_mjx_shim", False):
        return

    def device_put_replicated(tree, devices):
        stacked = jax.tree.map(lambda x: jnp.stack([jnp.asarray(x)] * len(devices)), tree)
        return jax.device_put(stacked, devices[0]) if len(devices) == 1 else jax.device_put(stacked)

    jax.device_put_replicated = device_put_replicated
    jax._dea_mjx_shim = True


def bench_brax_sac(env_name: str, envs: int, updates: int, batch: int, steps: int,
                   min_replay: int = 8192, like_ours: bool = False) -> dict:
    """The peer: ``brax.training.agents.sac`` (2 critics) on the same task, envs, batch, U.
    ``like_ours``: also our massive preset's learner settings (obs normalisation, LayerNorm
    critic, Adam 3e-4, γ 0.99), so the pair differs only in the code."""
    import functools

    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as brax_sac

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


def markdown(results: list[dict]) -> str:
    lines = ["| kind | mode | env | envs | N | U | seeds | env-steps/s per seed | updates/s per seed "
             "| updates/s total | compile s | peak MiB |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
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


def main(argv=None) -> int:
    from dea_mjx.run import quiet_upstream

    quiet_upstream()  # the notices the training CLI drops would fill the rows' logs here too
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="CPU-sized: 2-8 envs, short chunks")
    parser.add_argument("--envs", help="comma list of tasks (default ant,cheetah-run,humanoid-run; "
                        "--quick cartpole-balance); host-default tasks with an MJX port run the port")
    parser.add_argument("--parallel", help="comma list of envs per seed (default 256,1024,4096; --quick 2,8)")
    parser.add_argument("--modes", default="massive,peer,faithful",
                        help="comma list of: massive (ours + env_only), peer (Brax SAC beside ours "
                             "at N = 2), faithful, preset (regime=massive as trained, --seeds vmapped "
                             "seeds), pair (Brax SAC and ours, both with our massive preset's "
                             "learner settings, U = 8, batch 512), sbx (sbx's SAC beside ours at "
                             "N = 10, UTD 20, batch 256, 1M-row replay, Hopper-v5 sizes; needs sbx-rl), "
                             "replay (the host update at N = 2, UTD 1 with a 1k- and a 1M-row replay), "
                             "compile (a short regime=massive run, cold then warm cache: start to "
                             "first learning log, per-program compile; --seeds' first count), "
                             "members (the host update with the critics vmapped and looped, with and without "
                             "LayerNorm, interleaved), dtype (matmul_dtype float32 beside bfloat16, interleaved: "
                             "the faithful N = 10, UTD 20 update at 1 and 10 seeds, and with --envs the massive "
                             "preset's DEA chunk), profile (under the JAX profiler, per update: device busy "
                             "time, kernels and the costliest ones; the faithful N = 10, UTD 20 update, "
                             "and with --envs the massive preset's chunk, SAC rule and DEA), loop (a short real host "
                             "run, interactive regime, --seeds seeds of each --envs task, default "
                             "cheetah-run: ms per learning vector step in the envs, launching the jitted step "
                             "and waiting for its action, beside that step timed alone; then one evaluation of 10 episodes "
                             "per seed; --workers env processes)")
    parser.add_argument("--seeds", default="1,5", help="seed counts of the preset rows")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a config setting for our preset, pair, compile and loop rows, after the preset's (repeatable)")
    parser.add_argument("--workers", default="0", help="comma list of env worker processes of the loop rows "
                        "(env_workers and eval_workers; 0 = the envs in the run's own process)")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args(argv)

    results, began = [], time.perf_counter()

    def save() -> dict:
        report = {"device": device_info(), "date": time.strftime("%Y-%m-%d"), "argv": sys.argv[1:],
                  "results": results, "total_s": time.perf_counter() - began}
        if args.out:
            write_atomic(args.out, json.dumps(report, indent=2))
        return report

    def emit(*rows: dict) -> None:  # saved after every row: a run cut short keeps what it finished
        results.extend(rows)
        print(json.dumps(rows[0] if len(rows) == 1 else list(rows)), flush=True)
        save()

    if args.quick:
        envs, parallel, iters, repeats, steps = (args.envs or "cartpole-balance").split(","), [2, 8], 20, 3, 10
        faithful = [(2, 1, 1), (10, 20, 1), (10, 20, 2)]
    else:
        envs, parallel, iters, repeats, steps = (args.envs or "ant,cheetah-run,humanoid-run").split(","), [256, 1024, 4096], 100, 5, 50
        faithful = [(2, 1, 1), (2, 1, 10), (10, 20, 1), (10, 20, 10)]
    if args.parallel:
        parallel = [int(p) for p in args.parallel.split(",")]
    modes = args.modes.split(",")
    for name in envs if "massive" in modes else []:
        for n in parallel:
            env_only = bench_env_only(name, n, iters, repeats)
            emit(env_only)
            ours = bench_massive(name, n, iters, repeats, (
                "ensemble_size=10", "updates_per_step=1", "batch_size=256",
                f"buffer_size={100_000 if args.quick else 1_000_000}"))
            emit(ours | {"ours_over_env_only": ours["env_steps_per_s"] / env_only["env_steps_per_s"]})
    for name in envs if "peer" in modes else []:
        for n in parallel:  # like next to like: ours with Brax SAC's 2 critics and min rule
            prefill = 256 if args.quick else 8192
            ours = bench_massive(name, n, iters, repeats, (
                "algo=sac", "ensemble_size=2", "updates_per_step=1", "batch_size=256",
                f"buffer_size={100_000 if args.quick else 1_000_000}"))
            emit(ours)
            brax = bench_brax_sac(name, n, 1, 256, 40 * n + prefill if args.quick else 1_000_000, prefill)
            emit(brax | {"ours_n2_over_brax": ours["env_steps_per_s"] / brax["env_steps_per_s"]})
    for name in envs if "pair" in modes else []:  # our massive preset's settings on both sides
        for n in parallel:
            prefill = 256 if args.quick else 8192
            steps_brax = 8 * n + prefill if args.quick else 1_000_000
            # Brax SAC before and after ours, its rate the mean of the two: a pair timed one
            # after the other on a shared machine otherwise measures the neighbours too.
            before = bench_brax_sac(name, n, 8, 512, steps_brax, prefill, like_ours=True)
            ours = [bench_massive(name, n, max(iters // 4, 2), repeats, (
                "regime=massive", f"algo={algo}", f"ensemble_size={ensemble}",
                f"buffer_size={100_000 if args.quick else 1_000_000}", *args.set))
                for algo, ensemble in (("sac", 2), ("dea", 10))]
            after = bench_brax_sac(name, n, 8, 512, steps_brax, prefill, like_ours=True)
            brax = bracketed(before, after)
            for row in ours:
                row["over_brax"] = row["env_steps_per_s"] / brax["env_steps_per_s"]
            for row in (*ours, brax):
                emit(row)
    for name in envs if "preset" in modes else []:  # the massive preset as trained, 1..S seeds
        for n in parallel:
            for seeds in [int(x) for x in args.seeds.split(",")]:
                emit(bench_massive(name, n, max(iters // 4, 2), repeats,
                                   ("regime=massive", f"seeds={seeds}", *args.set)))
    for name in envs if "compile" in modes else []:  # cold vs warm compilation cache, real runs
        for n in parallel:
            for row in bench_compile(name, n, int(args.seeds.split(",")[0]), tuple(args.set), args.quick):
                emit(row)
    if "replay" in modes:  # the host path's update at N = 2, UTD 1, one seed: 1k vs 1M rows
        runs = {}
        for _ in range(2):  # interleaved, so a noisy neighbour hits both sizes alike
            for rows in (1_000, 1_000_000):
                runs.setdefault(rows, []).append(
                    bench_faithful(11, 3, 2, 1, 1, 50 if args.quick else 200, repeats, buffer=rows))
        sized = []
        for rows, rows_runs in runs.items():  # the size's first run, its rate the median of all
            rates = [r["updates_per_s_per_seed"] for r in rows_runs]
            sized.append({**rows_runs[0], "buffer_rows": rows, "rates_per_run": rates,
                          "updates_per_s_per_seed": statistics.median(rates),
                          "updates_per_s_total": statistics.median(rates)})
        sized[-1]["cost_over_1k_rows"] = sized[-2]["updates_per_s_per_seed"] / sized[-1]["updates_per_s_per_seed"]
        emit(*sized)
    if "sbx" in modes:  # ours (SAC rule and DEA) and sbx's SAC, same settings, one process, interleaved
        sbx_steps = 20 if args.quick else 100
        callers = [faithful_call(11, 3, 10, 20, 1, sbx_steps, buffer=1_000_000, overrides=(f"algo={algo}",))
                   for algo in ("sac", "dea")]
        callers.append(sbx_call(10, 20, 256, 300, sbx_steps))
        timings = interleaved([call for call, _ in callers], max(repeats, 5))
        rows = [with_rates(row, first, times, 20 * sbx_steps) for (_, row), (first, times) in zip(callers, timings)]
        for row in rows[:2]:
            row["over_sbx"] = row["updates_per_s_per_seed"] / rows[2]["updates_per_s_per_seed"]
        for row in rows:
            emit(row)
    if "members" in modes:  # critic_members=vmap vs loop, the same updates, repeats interleaved
        steps_per_call = 10 if args.quick else 50
        shapes = [("sac", 2, 1, 256, False), ("dea", 10, 20, 256, False),  # the paper's learner
                  ("sac", 2, 8, 512, True), ("dea", 10, 8, 512, True)]  # the massive preset's
        combos = [(*shape, members) for shape in shapes for members in ("vmap", "loop")]
        callers = [faithful_call(11, 3, ensemble, updates, 1, steps_per_call, batch=batch, overrides=(
                       f"algo={algo}", f"critic_layer_norm={norm}", f"critic_members={members}"))
                   for algo, ensemble, updates, batch, norm, members in combos]
        timings = interleaved([call for call, _ in callers], max(repeats, 5))
        rows = [with_rates(row | {"critic_layer_norm": norm, "critic_members": members}, first, times,
                           updates * steps_per_call)
                for (_, row), (first, times), (_, _, updates, _, norm, members) in zip(callers, timings, combos)]
        for vmapped, looped in zip(rows[::2], rows[1::2]):
            looped["loop_over_vmap"] = looped["updates_per_s_per_seed"] / vmapped["updates_per_s_per_seed"]
        emit(*rows)
    if "dtype" in modes:  # matmul_dtype=float32 vs bfloat16, the same updates, repeats interleaved
        steps_per_call = 10 if args.quick else 50
        for seeds in (1, 2) if args.quick else (1, 10):
            callers = [faithful_call(11, 3, 10, 20, seeds, steps_per_call, overrides=(f"matmul_dtype={dtype}",))
                       for dtype in MATMUL_DTYPES]
            emit(*dtype_rows(callers, max(repeats, 5), 20 * steps_per_call))
        for name in envs if args.envs else []:
            for n in parallel:
                iterations = max(iters // 4, 2)
                callers = [massive_call(name, n, iterations, ("regime=massive", f"matmul_dtype={dtype}", *args.set))[:2]
                           for dtype in MATMUL_DTYPES]
                rows = dtype_rows(callers, repeats, iterations * callers[0][1]["updates_per_step"])
                for row in rows:
                    row["env_steps_per_s"] = n * iterations / row["chunk_s"]
                emit(*rows)
    if "loop" in modes:  # the host path as trained, real envs: where a vector step goes
        for name in (args.envs or "cheetah-run").split(","):
            for seeds in [int(x) for x in args.seeds.split(",")]:
                for workers in [int(x) for x in args.workers.split(",")]:
                    emit(bench_loop(name, seeds, args.quick, workers, tuple(args.set)))
    for ensemble, updates, seeds in faithful if "faithful" in modes else []:
        emit(bench_faithful(11, 3, ensemble, updates, seeds, steps, repeats))
    if "profile" in modes:  # where one update's time goes: the faithful N = 10, UTD 20 update,
        for seeds in (1, 2) if args.quick else (1, 10):  # then the massive preset's chunk per --envs
            call, row = faithful_call(11, 3, 10, 20, seeds, 5)
            emit(row | {"mode": "profile", **profile(call, 20 * 5)})
        for name in envs if args.envs else []:
            for n in parallel:
                for algo, ensemble in (("sac", 2), ("dea", 10)):
                    call, row, _ = massive_call(name, n, 4, ("regime=massive", f"algo={algo}",
                                                             f"ensemble_size={ensemble}", *args.set))
                    emit(row | {"mode": "profile", **profile(call, 4 * row["updates_per_step"])})
    report = save()
    print(markdown(results))
    print(f"benchmark: {len(results)} rows in {report['total_s']:.0f} s on {device_info()['device']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
