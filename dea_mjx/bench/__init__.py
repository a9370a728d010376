"""Throughput benchmark: ours beside the raw env ceiling and the peers, side by side in one run.

    python -m dea_mjx.bench --quick --out bench.json        # CPU-sized rows (minutes)
    python -m dea_mjx.bench --out bench.json                # the GPU table
    python -m dea_mjx.bench --modes launches --out k.json   # kernels per update, ours and Brax SAC's (CPU is enough)

Per configuration it reports compile time apart from steady state (median over timed
chunks): env-steps/s, gradient updates/s, wall time per chunk, peak device memory (where the
backend reports it) and replay bytes. ``--markdown`` prints the table. Each mode is one
function of ``MODES`` (``--modes a,b``); ``tools/benchmark.py`` is the same command.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, NamedTuple

from dea_mjx.bench.kernels import profile
from dea_mjx.bench.measure import device_info, interleaved, with_rates
from dea_mjx.bench.rows import (bench_brax_sac, bench_compile, bench_env_only, bench_faithful,
                                bench_loop, bench_massive, compared_rows, faithful_call,
                                markdown, massive_call, passes_rows, sbx_call)
from dea_mjx.config import FACTS
from dea_mjx.io import write_json
from dea_mjx.networks import MATMUL_DTYPES


class Sizes(NamedTuple):
    """What a mode runs at, from ``--quick`` and the command line."""

    envs: list[str]  # tasks
    parallel: list[int]  # envs per seed
    iters: int  # vector steps per timed chunk
    repeats: int  # timed chunks
    steps: int  # env steps per timed faithful call
    faithful: list[tuple[int, int, int]]  # (N, U, seeds) of the faithful rows
    quick: bool
    buffer: int  # replay rows of our massive rows
    prefill: int  # the peers' replay prefill


def sizes(args) -> Sizes:
    if args.quick:
        s = Sizes((args.envs or "cartpole-balance").split(","), [2, 8], 20, 3, 10,
                  [(2, 1, 1), (10, 20, 1), (10, 20, 2)], True, 100_000, 256)
    else:
        s = Sizes((args.envs or "ant,cheetah-run,humanoid-run").split(","), [256, 1024, 4096], 100, 5, 50,
                  [(2, 1, 1), (2, 1, 10), (10, 20, 1), (10, 20, 10)], False, 1_000_000, 8192)
    return s._replace(parallel=[int(p) for p in args.parallel.split(",")]) if args.parallel else s


def mode_massive(args, s: Sizes, emit) -> None:
    """Ours (DEA, N = 10, U = 1, batch 256) beside the env ceiling (``env_only``)."""
    for name in s.envs:
        for n in s.parallel:
            env_only = bench_env_only(name, n, s.iters, s.repeats)
            emit(env_only)
            ours = bench_massive(name, n, s.iters, s.repeats, (
                "ensemble_size=10", "updates_per_step=1", "batch_size=256", f"buffer_size={s.buffer}"))
            emit(ours | {"ours_over_env_only": ours["env_steps_per_s"] / env_only["env_steps_per_s"]})


def mode_peer(args, s: Sizes, emit) -> None:
    """Like next to like: our SAC rule at N = 2 beside Brax SAC (U = 1, batch 256)."""
    for name in s.envs:
        for n in s.parallel:
            ours = bench_massive(name, n, s.iters, s.repeats, (
                "algo=sac", "ensemble_size=2", "updates_per_step=1", "batch_size=256", f"buffer_size={s.buffer}"))
            emit(ours)
            brax = bench_brax_sac(name, n, 1, 256, 40 * n + s.prefill if s.quick else 1_000_000, s.prefill)
            emit(brax | {"ours_n2_over_brax": ours["env_steps_per_s"] / brax["env_steps_per_s"]})


def mode_pair(args, s: Sizes, emit) -> None:
    """Brax SAC and ours (SAC rule N = 2, DEA N = 10), both with our massive preset's learner
    settings (U = 8, batch 512); Brax timed before and after ours, its rate the mean of the two:
    a pair timed one after the other on a shared machine otherwise measures the neighbours too."""
    for name in s.envs:
        for n in s.parallel:
            steps_brax = 8 * n + s.prefill if s.quick else 1_000_000
            before = bench_brax_sac(name, n, 8, 512, steps_brax, s.prefill, like_ours=True)
            ours = ours_rows(name, n, s, args.set)
            after = bench_brax_sac(name, n, 8, 512, steps_brax, s.prefill, like_ours=True)
            brax = bracketed(before, after)
            for row in ours:
                row["over_brax"] = row["env_steps_per_s"] / brax["env_steps_per_s"]
            for row in (*ours, brax):
                emit(row)


def ours_rows(name: str, n: int, s: Sizes, sets: list[str]) -> list[dict]:
    """The pair's rows of ours: the massive preset's chunk, SAC rule at N = 2 and DEA at N = 10."""
    return [bench_massive(name, n, max(s.iters // 4, 2), s.repeats, (
        "regime=massive", f"algo={algo}", f"ensemble_size={ensemble}", f"buffer_size={s.buffer}", *sets))
        for algo, ensemble in (("sac", 2), ("dea", 10))]


def mode_ours(args, s: Sizes, emit) -> None:
    """The pair's rows of ours alone (SAC rule N = 2, DEA N = 10, the massive preset), no peer."""
    for name in s.envs:
        for n in s.parallel:
            emit(*ours_rows(name, n, s, args.set))


# XLA options worth timing on a GPU (``--modes flags``; docs/benchmarks.md has those timed, among
# them cuBLAS for every matmul, cuBLASLt, Triton's wider tiling search and loops unrolled inside
# the CUDA graph, none faster): XLA's own order of a graph's kernels, one after the other, against
# this project's default (``dea_mjx/xla_options.py``: ordered by their dependencies alone), and
# the older switch that lets independent kernels of a graph run at once.
FLAG_SETS = ("--xla_gpu_command_buffer_scheduling_mode=LHS", "--xla_gpu_graph_enable_concurrent_region=true")


def mode_flags(args, s: Sizes, emit) -> None:
    """Our pair rows (``ours``) under each ``--xla-flags`` set, each in a fresh process (XLA
    reads its flags once), the default first and again after the first set, so that drift
    between processes shows; every row's ``over_default`` is its rate over the default runs' mean.
    The default is this process's ``XLA_FLAGS`` (with the project's defaults); a set's option
    replaces the default's value of the same option."""
    import os
    import subprocess

    from dea_mjx.xla_options import merged

    flag_sets = args.xla_flags or list(FLAG_SETS)
    order = ["", *flag_sets[:1], "", *flag_sets[1:]]
    base = [sys.executable, "-m", "dea_mjx.bench", "--modes", "ours", *(["--quick"] if s.quick else []),
            "--envs", ",".join(s.envs), "--parallel", ",".join(map(str, s.parallel)),
            *(f"--set={item}" for item in args.set)]
    rows = []
    for run, flags in enumerate(order):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "rows.json"
            env = dict(os.environ, XLA_FLAGS=merged(os.environ.get("XLA_FLAGS", ""), flags))
            start = time.perf_counter()
            done = subprocess.run([*base, "--out", str(out)], env=env, capture_output=True, text=True)
            if done.returncode != 0 or not out.is_file():
                row = {"kind": "flags", "xla_flags": flags, "run": run, "error": done.stderr.strip()[-600:]}
                rows.append(row)
                emit(row)
                continue
            for row in json.loads(out.read_text())["results"]:
                row |= {"xla_flags": flags, "run": run, "process_s": time.perf_counter() - start}
                rows.append(row)
                emit(row)
    for row in rows:
        default = [r["env_steps_per_s"] for r in rows if not r["xla_flags"] and "error" not in r
                   and (r["kind"], r["env"], r["parallel_envs"]) == (row.get("kind"), row.get("env"),
                                                                     row.get("parallel_envs"))]
        if default and "error" not in row:
            row["over_default"] = row["env_steps_per_s"] / statistics.mean(default)
    emit({"kind": "flags_summary", "rows": [  # the rows above, now with their ratios
        {k: r[k] for k in ("xla_flags", "run", "kind", "env", "parallel_envs", "env_steps_per_s",
                           "compile_s", "over_default", "error") if k in r} for r in rows]})


def bracketed(before: dict, after: dict) -> dict:
    """One peer row from its runs before and after ours: the rates the mean of the two, each
    run's kept in ``env_steps_per_s_per_run``."""
    rates = [before["env_steps_per_s"], after["env_steps_per_s"]]
    return {**before, "env_steps_per_s": statistics.mean(rates),
            "updates_per_s": statistics.mean([before["updates_per_s"], after["updates_per_s"]]),
            "env_steps_per_s_per_run": rates, "total_s": before["total_s"] + after["total_s"]}


def mode_preset(args, s: Sizes, emit) -> None:
    """The massive preset as trained, at each ``--seeds`` count of vmapped seeds."""
    for name in s.envs:
        for n in s.parallel:
            for seeds in [int(x) for x in args.seeds.split(",")]:
                emit(bench_massive(name, n, max(s.iters // 4, 2), s.repeats,
                                   ("regime=massive", f"seeds={seeds}", *args.set)))


def mode_compile(args, s: Sizes, emit) -> None:
    """Cold against warm compilation cache, real runs."""
    for name in s.envs:
        for n in s.parallel:
            for row in bench_compile(name, n, int(args.seeds.split(",")[0]), tuple(args.set), s.quick):
                emit(row)


def mode_replay(args, s: Sizes, emit) -> None:
    """The host path's update at N = 2, UTD 1, one seed: a 1k- against a 1M-row replay,
    interleaved so that a noisy neighbour hits both sizes alike."""
    runs: dict[int, list] = {}
    for _ in range(2):
        for rows in (1_000, 1_000_000):
            runs.setdefault(rows, []).append(bench_faithful(11, 3, 2, 1, 1, 50 if s.quick else 200, s.repeats,
                                                            buffer=rows))
    sized = []
    for rows, rows_runs in runs.items():  # the size's first run, its rate the median of all
        rates = [r["updates_per_s_per_seed"] for r in rows_runs]
        sized.append({**rows_runs[0], "buffer_rows": rows, "rates_per_run": rates,
                      "updates_per_s_per_seed": statistics.median(rates),
                      "updates_per_s_total": statistics.median(rates)})
    sized[-1]["cost_over_1k_rows"] = sized[-2]["updates_per_s_per_seed"] / sized[-1]["updates_per_s_per_seed"]
    emit(*sized)


def mode_sbx(args, s: Sizes, emit) -> None:
    """Ours (SAC rule and DEA) and sbx's SAC, the same settings, one process, interleaved."""
    sbx_steps = 20 if s.quick else 100
    callers = [faithful_call(11, 3, 10, 20, 1, sbx_steps, buffer=1_000_000, overrides=(f"algo={algo}",))
               for algo in ("sac", "dea")]
    callers.append(sbx_call(10, 20, 256, 300, sbx_steps))
    timings = interleaved([call for call, _ in callers], max(s.repeats, 5))
    rows = [with_rates(row, first, times, 20 * sbx_steps) for (_, row), (first, times) in zip(callers, timings)]
    for row in rows[:2]:
        row["over_sbx"] = row["updates_per_s_per_seed"] / rows[2]["updates_per_s_per_seed"]
    for row in rows:
        emit(row)


def mode_members(args, s: Sizes, emit) -> None:
    """``critic_members=vmap`` against ``loop``, the same updates, repeats interleaved."""
    steps_per_call = 10 if s.quick else 50
    shapes = [("sac", 2, 1, 256, False), ("dea", 10, 20, 256, False),  # the paper's learner
              ("sac", 2, 8, 512, True), ("dea", 10, 8, 512, True)]  # the massive preset's
    combos = [(*shape, members) for shape in shapes for members in ("vmap", "loop")]
    callers = [faithful_call(11, 3, ensemble, updates, 1, steps_per_call, batch=batch, overrides=(
                   f"algo={algo}", f"critic_layer_norm={norm}", f"critic_members={members}"))
               for algo, ensemble, updates, batch, norm, members in combos]
    timings = interleaved([call for call, _ in callers], max(s.repeats, 5))
    rows = [with_rates(row | {"critic_layer_norm": norm, "critic_members": members}, first, times,
                       updates * steps_per_call)
            for (_, row), (first, times), (_, _, updates, _, norm, members) in zip(callers, timings, combos)]
    for vmapped, looped in zip(rows[::2], rows[1::2]):
        looped["loop_over_vmap"] = looped["updates_per_s_per_seed"] / vmapped["updates_per_s_per_seed"]
    emit(*rows)


def mode_dtype(args, s: Sizes, emit) -> None:
    """``matmul_dtype`` float32 beside bfloat16, interleaved: the faithful N = 10, UTD 20 update
    at 1 and 10 seeds, and with ``--envs`` the massive preset's DEA chunk."""
    side_by_side(args, s, emit, "matmul_dtype", MATMUL_DTYPES, MATMUL_DTYPES, "bf16_over_f32")


def mode_unroll(args, s: Sizes, emit) -> None:
    """``update_unroll=1`` (the U updates a loop) beside ``update_unroll=U`` (straight-line),
    interleaved: the faithful N = 10, UTD 20 update at 1 and 10 seeds, and with ``--envs`` the
    massive preset's DEA chunk. Each row keeps its compile time: unrolling trades it for speed."""
    side_by_side(args, s, emit, "update_unroll", (1, 20), (1, 8), "unrolled_over_loop")


def mode_kappa(args, s: Sizes, emit) -> None:
    """``kappa_critics=updated`` beside ``pre_update``, interleaved: DEA's κ steps on the critics
    after this update's critic step (two more ensemble passes) or before it; the faithful N = 10,
    UTD 20 update at 1 and 10 seeds, and with ``--envs`` the massive preset's DEA chunk."""
    values = FACTS["kappa_critics"]["choices"]  # ("updated", "pre_update")
    side_by_side(args, s, emit, "kappa_critics", values, values, "pre_update_over_updated")


def mode_batched(args, s: Sizes, emit) -> None:
    """``critic_members=vmap`` beside ``batched``, interleaved: the critics' first layer one
    matmul over all members' kernels (transposed to that layout on every pass on a GPU) or a
    batched matmul over the kernels as stored; the faithful N = 10, UTD 20 update at 1 and 10
    seeds, and with ``--envs`` the massive preset's DEA chunk."""
    forms = ("vmap", "batched")
    side_by_side(args, s, emit, "critic_members", forms, forms, "batched_over_vmap")


def mode_adam(args, s: Sizes, emit) -> None:
    """``adam_layout=flat`` beside ``leaves``, interleaved: Adam on each network's raveled
    parameters (a concatenation of the gradients every step) or leaf by leaf; the faithful
    N = 10, UTD 20 update at 1 and 10 seeds, and with ``--envs`` the massive preset's DEA chunk."""
    layouts = ("flat", "leaves")
    side_by_side(args, s, emit, "adam_layout", layouts, layouts, "leaves_over_flat")


def mode_kernel(args, s: Sizes, emit) -> None:
    """``critic_kernel=xla`` beside ``fused`` and ``fused_all``, interleaved: the critic passes
    as XLA's matmuls, those that differentiate no critic parameter as Pallas kernels, and every
    pass so; the faithful N = 10, UTD 20 update at 1 and 10 seeds (the massive preset's
    LayerNorm critics have no kernels)."""
    side_by_side(args, s, emit, "critic_kernel", ("xla", "fused", "fused_all"), (), "fused_over_xla")


def mode_passes(args, s: Sizes, emit) -> None:
    """The critic passes alone, XLA's beside the kernels' at each tile (``FUSED_TILES``), 10
    seeds (``--quick``: 2 seeds, two tiles) at the faithful sizes."""
    if s.quick:
        emit(*passes_rows(2, 3, passes=2, tiles=((16, 64, 4, 1, 0, 16, 32), (64, 32, 8, 2, 64))))
    else:
        emit(*passes_rows(10, max(s.repeats, 7)))


# The options that change the numbers, each with a learning comparison in docs/results.md
# (``--modes options`` times them alone and together): DEA's κ steps on the critics from before
# this update's critic step (two ensemble passes fewer), and bfloat16 matmul operands.
NUMERICS_OPTIONS = ("kappa_critics=pre_update", "matmul_dtype=bfloat16")


def option_sets(options: tuple[str, ...]) -> list[tuple[str, ...]]:
    """None of the options, each alone, then all together: (), (a,), (b,), (a, b)."""
    return [(), *((option,) for option in options), *([tuple(options)] if len(options) > 1 else [])]


def mode_options(args, s: Sizes, emit) -> None:
    """The options that change numerics (``NUMERICS_OPTIONS``), none, each alone and together,
    interleaved: the faithful N = 10, UTD 20 update at 1 and 10 seeds (``--quick``: 1 and 2);
    each row's ``over_none`` is its rate over the row without options. (The massive preset
    already reads κ before the critic step; its bfloat16 row is ``--modes dtype``.)"""
    steps_per_call = 10 if s.quick else 50
    sets = option_sets(NUMERICS_OPTIONS)
    for seeds in (1, 2) if s.quick else (1, 10):
        callers = [faithful_call(11, 3, 10, 20, seeds, steps_per_call, overrides=(*options, *args.set))
                   for options in sets]
        timings = interleaved([call for call, _ in callers], max(s.repeats, 5))
        rows = [with_rates(row | {"options": list(options)}, first, times, 20 * steps_per_call)
                for (_, row), (first, times), options in zip(callers, timings, sets)]
        for row in rows:
            row["over_none"] = row["updates_per_s_per_seed"] / rows[0]["updates_per_s_per_seed"]
        emit(*with_settings(rows, args.set))


def side_by_side(args, s: Sizes, emit, key: str, faithful: tuple, massive: tuple, ratio: str) -> None:
    """A setting at two values, interleaved (``compared_rows``): the faithful N = 10, UTD 20
    update at the ``faithful`` values, 1 and 10 seeds (``--quick``: 1 and 2), then with
    ``--envs`` the massive preset's chunk at the ``massive`` values (none: no massive rows);
    ``--set`` applies to both."""
    steps_per_call = 10 if s.quick else 50
    for seeds in (1, 2) if s.quick else (1, 10):
        callers = [faithful_call(11, 3, 10, 20, seeds, steps_per_call, overrides=(f"{key}={value}", *args.set))
                   for value in faithful]
        emit(*with_settings(compared_rows(callers, max(s.repeats, 5), 20 * steps_per_call, key, faithful, ratio),
                            args.set))
    for name in s.envs if args.envs and massive else []:
        for n in s.parallel:
            iterations = max(s.iters // 4, 2)
            callers = [massive_call(name, n, iterations, ("regime=massive", f"{key}={value}", *args.set))[:2]
                       for value in massive]
            rows = compared_rows(callers, s.repeats, iterations * callers[0][1]["updates_per_step"], key,
                                 massive, ratio)
            for row in rows:
                row["env_steps_per_s"] = n * iterations / row["chunk_s"]
            emit(*with_settings(rows, args.set))


def with_settings(rows: list[dict], sets: list[str]) -> list[dict]:
    """The rows, each naming the ``--set`` settings it ran with (none: the rows as they are)."""
    return [row | {"settings": list(sets)} for row in rows] if sets else rows


def mode_loop(args, s: Sizes, emit) -> None:
    """The host path as trained, real envs: where a vector step goes."""
    for name in (args.envs or "cheetah-run").split(","):
        for seeds in [int(x) for x in args.seeds.split(",")]:
            for workers in [int(x) for x in args.workers.split(",")]:
                emit(bench_loop(name, seeds, s.quick, workers, tuple(args.set)))


def mode_faithful(args, s: Sizes, emit) -> None:
    """The host path's jitted step (store, U updates, next action) at the faithful sizes."""
    for ensemble, updates, seeds in s.faithful:
        emit(bench_faithful(11, 3, ensemble, updates, seeds, s.steps, s.repeats))


def mode_profile(args, s: Sizes, emit) -> None:
    """Where one update's time goes, under the JAX profiler: the faithful N = 10, UTD 20 update,
    then with ``--envs`` the massive preset's chunk (SAC rule and DEA). Each row names the
    CUDA graphs' kernel order it ran in (``graph_order``): under the concurrent order, the
    project's default, the profiled wall time is mostly the profiler's and its busy time adds up kernels
    that overlap (docs/benchmarks.md), so a profile of kernel times wants XLA's order
    (``XLA_FLAGS=--xla_gpu_command_buffer_scheduling_mode=LHS``)."""
    import os

    import jax

    from dea_mjx.xla_options import option_value

    order = None  # a GPU's: a CPU runs no CUDA graphs
    if jax.default_backend() == "gpu":
        order = option_value(os.environ.get("XLA_FLAGS", ""), "xla_gpu_command_buffer_scheduling_mode") or "LHS"
    if order == "CONCURRENT":
        print("profile: CUDA graphs in the concurrent order: the profiled wall time is mostly the profiler's, and "
              "busy time adds up overlapping kernels (XLA_FLAGS=--xla_gpu_command_buffer_scheduling_mode=LHS "
              "times kernels one after another)", file=sys.stderr)
    for seeds in (1, 2) if s.quick else (1, 10):
        call, row = faithful_call(11, 3, 10, 20, seeds, 5, overrides=tuple(args.set))
        emit(row | {"mode": "profile", "graph_order": order, **profile(call, 20 * 5)})
    for name in s.envs if args.envs else []:
        for n in s.parallel:
            for algo, ensemble in (("sac", 2), ("dea", 10)):
                call, row, _ = massive_call(name, n, 4, ("regime=massive", f"algo={algo}",
                                                         f"ensemble_size={ensemble}", *args.set))
                emit(row | {"mode": "profile", "graph_order": order, **profile(call, 4 * row["updates_per_step"])})


def mode_launches(args, s: Sizes, emit) -> None:
    """Kernels per update, counted in the optimised program of one update (no timing, so a CPU
    answers it): ours (SAC rule at N = 2, DEA at N = 10; the massive preset's update and the
    faithful one) and Brax SAC's own update at the massive preset's sizes."""
    from dea_mjx.bench.counts import update_launch_rows

    for row in update_launch_rows(args.set, hlo=args.hlo):
        emit(row)


MODES: dict[str, Callable] = {
    "massive": mode_massive, "peer": mode_peer, "pair": mode_pair, "preset": mode_preset,
    "compile": mode_compile, "replay": mode_replay, "sbx": mode_sbx, "members": mode_members,
    "dtype": mode_dtype, "loop": mode_loop, "faithful": mode_faithful, "profile": mode_profile,
    "launches": mode_launches, "unroll": mode_unroll, "kappa": mode_kappa, "batched": mode_batched,
    "adam": mode_adam, "options": mode_options, "ours": mode_ours, "flags": mode_flags,
    "kernel": mode_kernel, "passes": mode_passes,
}


def main(argv=None) -> int:
    from envs import quiet_upstream

    quiet_upstream()  # the notices the training CLI drops would fill the rows' logs here too
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="CPU-sized: 2-8 envs, short chunks")
    parser.add_argument("--envs", help="comma list of tasks (default ant,cheetah-run,humanoid-run; "
                        "--quick cartpole-balance); host-default tasks with an MJX port run the port")
    parser.add_argument("--parallel", help="comma list of envs per seed (default 256,1024,4096; --quick 2,8)")
    parser.add_argument("--modes", default="massive,peer,faithful",
                        help="comma list of: " + "; ".join(
                            f"{name} ({fn.__doc__.strip().splitlines()[0].rstrip('.,:')})" for name, fn in MODES.items()))
    parser.add_argument("--seeds", default="1,5", help="seed counts of the preset and loop rows")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a config setting for our preset, pair, ours, flags, compile, loop, launches, dtype, "
                        "unroll, kappa, batched, adam and options rows (repeatable)")
    parser.add_argument("--workers", default="0", help="comma list of env worker processes of the loop rows "
                        "(env_workers and eval_workers; 0 = the envs in the run's own process)")
    parser.add_argument("--xla-flags", action="append", metavar="FLAGS",
                        help="an XLA flag set the flags rows time (repeatable; default: " + "; ".join(FLAG_SETS) + ")")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--hlo", type=Path, help="a folder for the launches rows' optimised programs (HLO text, gzipped)")
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args(argv)
    modes = args.modes.split(",")
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        parser.error(f"unknown mode {', '.join(unknown)}; choose from {', '.join(MODES)}")

    results, began = [], time.perf_counter()

    def save() -> dict:
        report = {"device": device_info(), "date": time.strftime("%Y-%m-%d"), "argv": sys.argv[1:] if argv is None else argv,
                  "results": results, "total_s": time.perf_counter() - began}
        if args.out:
            write_json(args.out, report)
        return report

    def emit(*rows: dict) -> None:  # saved after every row: a run cut short keeps what it finished
        results.extend(rows)
        print(json.dumps(rows[0] if len(rows) == 1 else list(rows)), flush=True)
        save()

    s = sizes(args)
    for name in MODES:  # in the table's order, whatever the command's
        if name in modes:
            MODES[name](args, s, emit)
    report = save()
    print(markdown(results))
    print(f"benchmark: {len(results)} rows in {report['total_s']:.0f} s on {device_info()['device']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
