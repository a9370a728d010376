"""``python -m dea_mjx.bench --quick``: one row of each kind, and the JSON names who is who."""

import importlib
import json

import jax
import pytest

from dea_mjx import bench as benchmark
from dea_mjx.bench import kernels
from dea_mjx.networks import MATMUL_DTYPES


@pytest.mark.slow
def test_quick_rows_name_ours_the_peer_and_the_ceiling(tmp_path):
    out = tmp_path / "bench.json"
    benchmark.main(["--quick", "--modes", "massive,peer", "--parallel", "2", "--out", str(out)])
    report = json.loads(out.read_text())
    assert report["device"]["platform"] == "cpu" and report["device"]["jax"]
    rows = {r["kind"]: r for r in report["results"]}
    assert set(rows) == {"env_only", "dea", "sac", "brax"}
    for kind in ("env_only", "dea", "sac", "brax"):
        assert rows[kind]["env"] == "cartpole-balance" and rows[kind]["parallel_envs"] == 2
        assert rows[kind]["env_steps_per_s"] > 0
    dea, sac, brax = rows["dea"], rows["sac"], rows["brax"]
    assert dea["ensemble_size"] == 10 and sac["ensemble_size"] == brax["ensemble_size"] == 2
    assert dea["compile_s"] > 0 and dea["updates_per_s"] > 0 and dea["replay_bytes"] > 0
    assert dea["ours_over_env_only"] == dea["env_steps_per_s"] / rows["env_only"]["env_steps_per_s"]
    assert brax["ours_n2_over_brax"] == sac["env_steps_per_s"] / brax["env_steps_per_s"]  # like for like
    assert dea["updates_per_s_total"] == dea["updates_per_s"]  # one seed
    assert report["total_s"] > 0


@pytest.mark.slow
def test_loop_row_splits_a_real_host_run_and_sets_it_beside_the_call_alone(tmp_path):
    out = tmp_path / "bench.json"
    benchmark.main(["--quick", "--modes", "loop", "--seeds", "1", "--workers", "0,1", "--out", str(out)])
    here, there = json.loads(out.read_text())["results"]
    assert [r["env_workers"] for r in (here, there)] == [0, 1]  # the envs in the run's process, then in one worker
    for row in (here, there):
        assert (row["mode"], row["env"], row["seeds"], row["eval_envs"]) == ("loop", "cheetah-run", 1, 2)
        assert row["steps"] + row["warmup_split"]["steps"] == row["total_steps"] - 1  # less the compiling one
        assert all(row[k] > 0 for k in ("env_ms", "launch_ms", "wait_ms", "call_alone_ms", "driver_build_s"))
        assert 0 < row["evaluate_s"] < row["wall_s"]
        assert row["loop_over_alone"] == (row["launch_ms"] + row["wait_ms"]) / row["call_alone_ms"]


def test_interleaved_rows_take_their_repeats_in_turn():
    """Side-by-side rows share the machine's noise: each call warms once, then the repeats go
    A, B, A, B, ... and each row's median comes from its own timings."""
    order = []
    calls = [lambda name=name: order.append(name) for name in "ab"]
    timings = benchmark.interleaved(calls, 3)
    assert order == ["a", "b"] + ["a", "b"] * 3
    assert [len(times) for _, times in timings] == [3, 3]
    row = benchmark.with_rates({"seeds": 2}, 1.5, [0.5, 0.25, 1.0], 100)
    assert row["chunk_s"] == 0.5 and row["compile_s"] == 1.0
    assert row["updates_per_s_per_seed"] == 200 and row["updates_per_s_total"] == 400


def test_compared_rows_pair_float32_and_bfloat16_timed_in_turn(monkeypatch):
    clock = iter([0.0, 1.0, 1.0, 3.0] + [t for i in range(5) for t in (10 * i, 10 * i + 0.5, 10 * i + 1, 10 * i + 1.25)])
    monkeypatch.setattr(benchmark.time, "perf_counter", lambda: next(clock))
    callers = [(lambda: None, {"seeds": 1, "kind": "dea"}), (lambda: None, {"seeds": 1, "kind": "dea"})]
    f32, bf16 = benchmark.compared_rows(callers, 5, 100, "matmul_dtype", MATMUL_DTYPES, "bf16_over_f32")
    assert (f32["matmul_dtype"], bf16["matmul_dtype"]) == ("float32", "bfloat16")
    assert f32["chunk_s"] == 0.5 and bf16["chunk_s"] == 0.25
    assert bf16["bf16_over_f32"] == 2.0 and "bf16_over_f32" not in f32


def faithful_calls_made(monkeypatch) -> list:
    """Replaces the faithful rows' caller with one that times nothing; the list it returns
    fills with each call's ``overrides``, in order."""
    made = []

    def fake_call(*args, overrides=(), **kwargs):
        made.append(overrides)
        return (lambda: None), {"kind": "dea", "seeds": args[4]}

    monkeypatch.setattr(benchmark, "faithful_call", fake_call)
    return made


def test_the_kappa_mode_times_both_readings_with_the_commands_settings(monkeypatch):
    """``--modes kappa``: the faithful update at both ``kappa_critics`` values, each row with the
    value it ran and the ``--set`` settings (which reach the faithful rows too)."""
    made = faithful_calls_made(monkeypatch)
    rows = []
    args = benchmark.argparse.Namespace(set=["matmul_dtype=bfloat16"], envs=None)
    sizes = benchmark.sizes(benchmark.argparse.Namespace(quick=True, envs=None, parallel=None))
    benchmark.mode_kappa(args, sizes, lambda *emitted: rows.extend(emitted))
    assert made == [("kappa_critics=updated", "matmul_dtype=bfloat16"),
                    ("kappa_critics=pre_update", "matmul_dtype=bfloat16")] * 2  # 1 seed, then 2
    assert [r["kappa_critics"] for r in rows] == ["updated", "pre_update"] * 2
    assert all(r["settings"] == ["matmul_dtype=bfloat16"] for r in rows)
    assert "pre_update_over_updated" in rows[1] and "pre_update_over_updated" not in rows[0]


def test_the_kernel_mode_times_xlas_passes_beside_the_kernels(monkeypatch):
    """``--modes kernel``: the faithful update with ``critic_kernel`` xla, fused and fused_all,
    with the ``--set`` settings; no massive rows (the preset's LayerNorm critics have no kernels)."""
    made = faithful_calls_made(monkeypatch)
    rows = []
    args = benchmark.argparse.Namespace(set=["matmul_dtype=bfloat16"], envs="ant")
    sizes = benchmark.sizes(benchmark.argparse.Namespace(quick=True, envs="ant", parallel="8"))
    benchmark.mode_kernel(args, sizes, lambda *emitted: rows.extend(emitted))
    assert made == [("critic_kernel=xla", "matmul_dtype=bfloat16"), ("critic_kernel=fused", "matmul_dtype=bfloat16"),
                    ("critic_kernel=fused_all", "matmul_dtype=bfloat16")] * 2  # 1 seed, then 2
    assert [r["critic_kernel"] for r in rows] == ["xla", "fused", "fused_all"] * 2
    assert "fused_over_xla" not in rows[0] and "fused_over_xla" in rows[1] and "fused_over_xla" in rows[2]


def test_the_passes_rows_time_xla_and_each_tile_on_each_dtype():
    """``--modes passes`` (here at 2 seeds, 32 rows, 2 passes a call): per dtype and pass, XLA's row and
    one per tile, each with its rate over XLA's on that dtype, and a tile the compiler refuses
    as a row with its error (on a CPU every tile runs, in the interpreter)."""
    tiles = ((16, 64, 4, 1, 0, 16, 32), (32, 32, 4, 2, 128))
    rows = benchmark.passes_rows(2, 1, passes=2, batch=32, tiles=tiles)
    assert [(r["matmul_dtype"], r["pass"], r["critic_kernel"], r.get("columns")) for r in rows] == [
        (dtype, kind, kernel, columns) for dtype in ("float32", "bfloat16") for kind in ("forward", "actor", "critic")
        for kernel, columns in (("xla", None), ("fused", 0), ("fused", 128))]
    assert all(r["us_per_pass"] > 0 and "error" not in r for r in rows)
    assert [r["over_xla"] for r in rows if r["critic_kernel"] == "xla"] == [1.0] * 6


def test_the_options_mode_times_none_each_option_and_both_in_turn(monkeypatch):
    """``--modes options``: the faithful update with no numerics-changing option, each alone and
    both, timed interleaved, each row naming its options and its rate over the row without."""
    made = faithful_calls_made(monkeypatch)
    monkeypatch.setattr(benchmark, "interleaved", lambda calls, repeats: [
        (1.0, [0.4 / (i + 1)] * repeats) for i, _ in enumerate(calls)])
    rows = []
    args = benchmark.argparse.Namespace(set=["adam_layout=leaves"], envs=None)
    sizes = benchmark.sizes(benchmark.argparse.Namespace(quick=True, envs=None, parallel=None))
    benchmark.mode_options(args, sizes, lambda *emitted: rows.extend(emitted))
    pre, bf16 = benchmark.NUMERICS_OPTIONS
    assert made == [("adam_layout=leaves",), (pre, "adam_layout=leaves"), (bf16, "adam_layout=leaves"),
                    (pre, bf16, "adam_layout=leaves")] * 2  # 1 seed, then 2
    assert [r["options"] for r in rows[:4]] == [[], [pre], [bf16], [pre, bf16]]
    assert [r["over_none"] for r in rows[:4]] == pytest.approx([1.0, 2.0, 3.0, 4.0])
    assert [r["seeds"] for r in rows] == [1] * 4 + [2] * 4
    assert all(r["settings"] == ["adam_layout=leaves"] for r in rows)


def test_profile_rows_name_the_cuda_graphs_kernel_order_and_warn_under_the_concurrent_one(monkeypatch, capsys):
    """On a GPU each profile row says which order its graphs ran in, and the concurrent order
    (the default) is warned of: its profiled times are not kernel times. A CPU names none."""
    monkeypatch.setattr(benchmark, "faithful_call", lambda *a, **k: (None, {"seeds": a[4]}))
    monkeypatch.setattr(benchmark, "profile", lambda call, updates: {"busy_us_per_update": 1.0})
    sizes = benchmark.sizes(benchmark.argparse.Namespace(quick=True, envs="ant", parallel="8"))
    args = benchmark.argparse.Namespace(envs=None, set=[])
    for backend, flags, order, warned in (("gpu", "--xla_gpu_command_buffer_scheduling_mode=CONCURRENT", "CONCURRENT", True),
                                          ("gpu", "--xla_gpu_command_buffer_scheduling_mode=LHS", "LHS", False),
                                          ("cpu", "--xla_gpu_command_buffer_scheduling_mode=CONCURRENT", None, False)):
        monkeypatch.setattr(jax, "default_backend", lambda: backend)
        monkeypatch.setenv("XLA_FLAGS", flags)
        rows = []
        benchmark.mode_profile(args, sizes, lambda *emitted: rows.extend(emitted))
        assert [(r["seeds"], r["graph_order"]) for r in rows] == [(1, order), (2, order)]
        assert ("concurrent order" in capsys.readouterr().err) == warned


def test_the_flags_mode_runs_each_flag_set_in_a_process_of_its_own_beside_two_defaults(monkeypatch):
    """``--modes flags``: our pair rows in a fresh process per XLA flag set (XLA reads its flags
    once), the default before the first set and again after it; each row's ``over_default`` is
    over the default runs' mean, and a set the process rejects is a row of its own."""
    rates = {"": [100.0, 300.0], "--a": [400.0], "--b": []}
    seen = []

    def fake_run(command, env, capture_output, text):
        flags = env["XLA_FLAGS"]
        seen.append((flags, command[command.index("--modes") + 1], [c for c in command if c.startswith("--set")]))
        if not rates[flags] and flags:
            return benchmark.argparse.Namespace(returncode=1, stderr="Unknown flag in XLA_FLAGS: --b")
        out = command[command.index("--out") + 1]
        row = {"kind": "dea", "env": "ant", "parallel_envs": 8, "env_steps_per_s": rates[flags].pop(0)}
        benchmark.Path(out).write_text(json.dumps({"results": [row]}))
        return benchmark.argparse.Namespace(returncode=0, stderr="")

    monkeypatch.setattr("subprocess.run", fake_run)
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    rows = []
    args = benchmark.argparse.Namespace(set=["seeds=2"], xla_flags=["--a", "--b"])
    sizes = benchmark.sizes(benchmark.argparse.Namespace(quick=True, envs="ant", parallel="8"))
    benchmark.mode_flags(args, sizes, lambda *emitted: rows.extend(emitted))
    assert seen == [(flags, "ours", ["--set=seeds=2"]) for flags in ("", "--a", "", "--b")]
    default, a, again, b, summary = rows
    assert (default["over_default"], a["over_default"], again["over_default"]) == (0.5, 2.0, 1.5)
    assert b["kind"] == "flags" and "Unknown flag" in b["error"] and "over_default" not in b
    assert [r["xla_flags"] for r in summary["rows"]] == ["", "--a", "", "--b"]


def test_launch_counts_read_the_entry_and_the_largest_loop_body_from_hlo_text():
    """A hand-written module: fusion bodies and reduction operators are not launches; the loop
    body's fusions and GEMM custom call are; get-tuple-element and friends are not."""
    hlo = """HloModule step
%fused_computation (p: f32[4]) -> f32[4] {
  %p = f32[4]{0} parameter(0)
  ROOT %n = f32[4]{0} negate(%p)
}
%add (a: f32[], b: f32[]) -> f32[] {
  %a = f32[] parameter(0)
  %b = f32[] parameter(1)
  ROOT %s = f32[] add(%a, %b)
}
%body (t: (s32[], f32[4])) -> (s32[], f32[4]) {
  %t = (s32[], f32[4]{0}) parameter(0)
  %x = f32[4]{0} get-tuple-element(%t), index=1
  %f = f32[4]{0} fusion(%x), kind=kLoop, calls=%fused_computation
  %g = (f32[4]{0}, s8[16]{0}) custom-call(%f, %f), custom_call_target="__cublas$gemm"
  %i = s32[] get-tuple-element(%t), index=0
  ROOT %r = (s32[], f32[4]{0}) tuple(%i, %f)
}
%cond (t: (s32[], f32[4])) -> pred[] {
  %t = (s32[], f32[4]{0}) parameter(0)
  %i = s32[] get-tuple-element(%t), index=0
  %c = s32[] constant(20)
  ROOT %lt = pred[] compare(%i, %c), direction=LT
}
ENTRY %main (x: f32[4]) -> f32[] {
  %x = f32[4]{0} parameter(0)
  %z = s32[] constant(0)
  %t = (s32[], f32[4]{0}) tuple(%z, %x)
  %w = (s32[], f32[4]{0}) while(%t), condition=%cond, body=%body
  %y = f32[4]{0} get-tuple-element(%w), index=1
  %c = f32[] constant(0)
  ROOT %sum = f32[] reduce(%y, %c), dimensions={0}, to_apply=%add
}
"""
    counts = kernels.launches(hlo)
    assert counts["entry"] == 1  # the reduce
    assert counts["largest_loop_body"] == 2
    assert counts["largest_loop_body_by_opcode"] == {"fusion": 1, "custom-call": 1}
    assert kernels.body_kernels(hlo) == {"kernels": 2, "by_kind": {"f": 1, "g": 1}, "scalar_sums": 0}


def test_the_kept_programs_kernels_by_kind_count_the_loops_scalar_running_sums(tmp_path, capsys):
    """A loop body with a GEMM fusion, a scalar running sum of the loop's own code, and a
    scalar addition inside a gradient (not a running sum), read from a gzipped kept file."""
    import gzip

    from dea_mjx.bench.hlo import main as read_kept

    body = (
        '%body (t: (f32[], f32[4,4])) -> (f32[], f32[4,4]) {\n'
        '  %t = (f32[], f32[4,4]{1,0}) parameter(0)\n'
        '  %gemm_fusion_dot.3 = f32[4,4]{1,0} fusion(%t), kind=kCustom, calls=%c\n'
        '  %loop_add_fusion.7 = f32[] fusion(%t), kind=kLoop, calls=%d, metadata={op_name="jit(f)/while/body/eval_jaxpr/add"}\n'
        '  %loop_add_fusion.8 = f32[] fusion(%t), kind=kLoop, calls=%e, metadata={op_name="jit(f)/while/body/eval_jaxpr/jvp()/add"}\n'
        '  ROOT %r = (f32[], f32[4,4]{1,0}) tuple(%loop_add_fusion.7, %gemm_fusion_dot.3)\n'
        '}\n'
        'ENTRY %main (x: (f32[], f32[4,4])) -> (f32[], f32[4,4]) {\n'
        '  %x = (f32[], f32[4,4]{1,0}) parameter(0)\n'
        '  ROOT %w = (f32[], f32[4,4]{1,0}) while(%x), condition=%cond, body=%body\n'
        '}\n')
    assert kernels.body_kernels(body) == {"kernels": 3, "by_kind": {"loop_add_fusion": 2, "gemm_fusion_dot": 1},
                                          "scalar_sums": 1}
    path = tmp_path / "ours.hlo.txt.gz"
    with gzip.open(path, "wt") as fp:
        fp.write(body)
    assert read_kept([str(path)]) == 0
    assert json.loads(capsys.readouterr().out) == {"file": "ours.hlo.txt.gz", **kernels.body_kernels(body)}


def test_the_kernel_table_reads_a_gpu_trace_from_its_stream_lines_and_a_cpu_trace_from_xla_threads():
    """Hand-written traces: on a GPU only the stream lines' kernels count (the derived "XLA Ops"
    line repeats them; host events are not kernels); on a CPU, XLA's runtime threads' events
    less the runtime's own calls and "end:" marks."""
    meta = lambda kind, pid, tid, name: {"ph": "M", "name": kind, "pid": pid, "tid": tid,  # noqa: E731
                                         "args": {"name": name}}
    event = lambda pid, tid, name, dur: {"ph": "X", "pid": pid, "tid": tid, "name": name, "dur": dur}  # noqa: E731
    gpu = [meta("process_name", 1, None, "/device:GPU:0"), meta("thread_name", 1, 7, "Stream #7(Compute)"),
           meta("thread_name", 1, 2, "XLA Ops"), meta("process_name", 9, None, "/host:CPU"),
           meta("thread_name", 9, 3, "python"),
           event(1, 7, "loop_fusion", 10.0), event(1, 7, "loop_fusion", 10.0), event(1, 7, "gemm", 30.0),
           event(1, 2, "loop_fusion", 11.0), event(9, 3, "PjitFunction(step)", 500.0)]
    table = kernels.kernel_table(gpu, updates=2)
    assert table["busy_us_per_update"] == 25.0 and table["kernels_per_update"] == 1.5
    assert table["top"][0] == {"name": "gemm", "per_update": 0.5, "us_per_update": 15.0, "share": 0.6}
    assert table["top"][1]["name"] == "loop_fusion" and table["top"][1]["per_update"] == 1.0
    assert table["device_lines"] == ["Stream #7(Compute)", "XLA Ops"]
    assert table["by_class"] == {"matmul": {"us_per_update": 15.0, "per_update": 0.5, "share": 0.6},
                                 "elementwise": {"us_per_update": 10.0, "per_update": 1.0, "share": 0.4}}
    kinds = {name: kernels.kernel_class(name) for name in (
        "gemm_fusion_dot_52", "sm90_xmma_gemm_f32f32_tf32f32_f32_tn_n", "memcpy32_post",
        "input_reduce_fusion_12", "loop_dynamic_update_slice_fusion_8", "loop_add_fusion_3",
        "void potrf_cta_lower_batch<float, float, 16>", "ynn_fusion.1", "cudaLaunch")}
    assert kinds == {"gemm_fusion_dot_52": "matmul", "sm90_xmma_gemm_f32f32_tf32f32_f32_tn_n": "matmul",
                     "memcpy32_post": "copy", "input_reduce_fusion_12": "reduction",
                     "loop_dynamic_update_slice_fusion_8": "gather/scatter",
                     "loop_add_fusion_3": "elementwise", "void potrf_cta_lower_batch<float, float, 16>": "solver",
                     "ynn_fusion.1": "elementwise", "cudaLaunch": "other"}
    cpu = [meta("process_name", 9, None, "/host:CPU"), meta("thread_name", 9, 3, "python"),
           meta("thread_name", 9, 4, "tf_XLAEigen/1"),
           event(9, 4, "ynn_fusion.1", 4.0), event(9, 4, "end: ynn_fusion", 1.0),
           event(9, 4, "ThunkExecutor::Execute", 9.0), event(9, 3, "ynn_fusion.1", 7.0)]
    table = kernels.kernel_table(cpu, updates=1)
    assert table["busy_us_per_update"] == 4.0 and [k["name"] for k in table["top"]] == ["ynn_fusion.1"]


@pytest.mark.parametrize("tool", ["dea_mjx.bench", "dea_mjx.peer"])
def test_the_measuring_tools_drop_the_notices_the_cli_drops(tool):
    """Both tools build cheetah-run in their own process (the loop rows, the peer's Playground
    env): without the CLI's filters each compile of it logs MuJoCo's ``settotalmass`` warning."""
    import logging

    absl = logging.getLogger("absl")
    absl.filters = [f for f in absl.filters if type(f).__name__ != "_NoTotalMass"]
    with pytest.raises(SystemExit):
        importlib.import_module(tool).main(["--help"])
    assert any(type(f).__name__ == "_NoTotalMass" for f in absl.filters)


def test_the_offline_runner_runs_commands_in_turn_inside_its_budget(tmp_path):
    """``tools/offline_run.sh`` on a machine without wheel folders: ``{left}`` becomes the
    seconds left less the margin, each command's log lands in ``$OUT``, and a command that
    would start with under 30 s left is skipped, so the last results are never cut mid-write."""
    import os
    import shutil
    import subprocess
    from pathlib import Path

    (tmp_path / "tools").mkdir()
    shutil.copy(Path(__file__).parents[1] / "tools" / "offline_run.sh", tmp_path / "tools")
    out = tmp_path / "out"
    out.mkdir()
    done = subprocess.run(
        ["bash", "tools/offline_run.sh", "36", "echo {left} > $OUT/left.txt", "sleep 7; exit 3", "touch $OUT/late"],
        cwd=tmp_path, env=os.environ | {"OUT": str(out)}, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert 14 <= int((out / "left.txt").read_text()) <= 16  # 36 s less the 20 s margin
    assert "command 2 exit status 3" in done.stdout
    assert "command 3 not started" in done.stdout and not (out / "late").exists()
    assert (out / "log_2.txt").exists() and (out / "jax_cache.tgz").exists()


def test_kernels_per_update_ours_no_more_than_brax_sacs_and_dea_near_sac():
    """The kernel budget, counted in the compiled update programs (the count, not the time, so
    a CPU judges it): our SAC rule launches no more per update than Brax SAC's own update, and
    DEA with ten critics (the κ̄ and κ steps included) at most a third
    more than the SAC rule with two. Nor does our SAC rule do more arithmetic (XLA's FLOP count;
    one more critic pass would add a tenth at these widths), and DEA's is over three times it
    (ten critics; the massive preset's κ steps reuse the critic step's passes)."""
    from dea_mjx.bench.counts import update_launch_rows

    found = update_launch_rows(hidden=(32, 32))
    rows = {r["shape"]: r["per_update"] for r in found}
    sac, dea, brax = rows["massive sac N=2"], rows["massive dea N=10"], rows["massive brax-sac N=2"]
    assert 0 < sac <= brax, rows
    assert dea <= 4 / 3 * sac, rows
    assert 0 < rows["faithful dea N=10"] < dea, rows  # no LayerNorm, no normalisation
    flops = {r["shape"]: r["flops"] for r in found}
    assert flops["massive sac N=2"] <= flops["massive brax-sac N=2"], flops
    assert flops["massive dea N=10"] > 3 * flops["massive sac N=2"], flops
    if jax.__version__ in KERNEL_BUDGET:  # another XLA fuses otherwise: the ceilings are its own
        over = {shape: (rows[shape], most) for shape, most in KERNEL_BUDGET[jax.__version__].items()
                if rows[shape] > most}
        assert not over, f"kernels per update over the budget (found, most): {over}"


# Kernels per update on XLA:CPU at the jax version they were counted with (docs/benchmarks.md, "The
# kernel budget"): a change that launches more raises its line here, knowingly.
KERNEL_BUDGET = {"0.10.2": {"massive sac N=2": 263, "massive dea N=10": 299, "faithful dea N=10": 204}}


def test_a_kept_program_names_its_source_files_relative_to_where_they_were_imported_from():
    from pathlib import Path

    from dea_mjx.bench.counts import without_folders

    repo = Path(__file__).resolve().parent.parent
    hlo = (f'FileNames\n1 "{repo}/dea_mjx/learner.py"\n2 "/some/venv/lib/python3.12/site-packages/flax/linen/linear.py"\n'
           '3 "<frozen runpy>"\n')
    assert without_folders(hlo) == 'FileNames\n1 "dea_mjx/learner.py"\n2 "flax/linen/linear.py"\n3 "<frozen runpy>"\n'


def test_a_set_setting_replaces_the_launch_shapes_own():
    from dea_mjx.bench.counts import SHAPES, overridden

    settings = SHAPES["massive dea N=10"][0]
    assert overridden(settings, ["critic_members=batched"]) == [s for s in settings if not s.startswith("critic_members")]
    assert overridden(settings, ["matmul_dtype=bfloat16"]) == settings
