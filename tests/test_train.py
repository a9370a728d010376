"""The trainer: trace-once chunks, determinism, vmapped seeds, CLI runs and bad input."""

import json
import re
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import merged

from dea_mjx.config import ConfigError, load_config
from dea_mjx.logger import read_metrics
from dea_mjx.run import main
from dea_mjx.drivers.common import seed_keys
from dea_mjx.runner import train
from dea_mjx.drivers.mjx import make_mjx_train
from envs import MjxVecEnv, get_task

TINY = ["env=cartpole-balance", "parallel_envs=2", "total_steps=160", "warmup_steps=64",
        "batch_size=32", "hidden_sizes=[32,32]", "log_every=32", "eval_every=0",
        "eval_episodes=2", "episode_length=40", "progress=false"]


def tiny(tmp_path, *extra):
    return load_config(merged(TINY, [f"out_dir={tmp_path}"], extra))


def learner_rows(path):
    return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in read_metrics(path)]


def test_one_chunk_program_serves_warmup_and_learning_of_every_length(tmp_path):
    cfg = tiny(tmp_path)
    task = get_task(cfg.env)
    env, eval_env = MjxVecEnv(task, 2, episode_length=40), MjxVecEnv(task, 2, episode_length=40)
    trainer = make_mjx_train(cfg, env, eval_env)
    traces = []

    def counted(state, n, learning):
        traces.append(1)
        return jax.vmap(trainer.chunk, in_axes=(0, None, None))(state, n, learning)

    chunk = jax.jit(counted, donate_argnums=0)
    state = jax.jit(jax.vmap(trainer.init))(seed_keys(cfg))
    for n, learning in ((3, False), (5, True), (1, True)):
        state, metrics = chunk(state, jnp.int32(n), jnp.bool_(learning))
    assert len(traces) == 1  # warm-up and learning chunks of every length: one program
    assert int(state.env_steps[0]) == 2 * 9
    assert int(state.learner.step[0]) == 6 * cfg.updates_per_step  # no updates in warm-up
    assert int(state.replay.size[0]) == 18


def avals(tree):
    return [(jax.tree_util.keystr(path), x.shape, x.dtype, x.weak_type)
            for path, x in jax.tree_util.tree_leaves_with_path(tree)]


@pytest.mark.parametrize("env_name", ["cartpole-balance", "cheetah-run", "ant"])
def test_fresh_state_has_the_types_of_a_trained_one(tmp_path, env_name):
    # A leaf weakly typed after reset but not after a step makes every program that takes a
    # fresh state compile twice (seen: Playground's data.time; a 1.5-min compile on a GPU).
    cfg = tiny(tmp_path, f"env={env_name}", "buffer_size=64")
    task = get_task(cfg.env)
    env = MjxVecEnv(task, 2, episode_length=40)
    trainer = make_mjx_train(cfg, env, env)
    fresh = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    warmed = jax.eval_shape(trainer.chunk, fresh, jnp.int32(1), jnp.bool_(False))[0]
    trained = jax.eval_shape(trainer.chunk, warmed, jnp.int32(1), jnp.bool_(True))[0]
    assert avals(fresh) == avals(warmed) == avals(trained)


def test_same_seed_gives_identical_metrics_and_seed_i_equals_single_seed_run(tmp_path):
    a = train(tiny(tmp_path / "a", "seed=4"))
    b = train(tiny(tmp_path / "b", "seed=4"))
    rows_a, rows_b = learner_rows(tmp_path / "a/metrics.jsonl"), learner_rows(tmp_path / "b/metrics.jsonl")
    assert rows_a == rows_b and a["eval_return"] == b["eval_return"]

    train(tiny(tmp_path / "multi", "seed=3", "seeds=3"))
    multi = learner_rows(tmp_path / "multi/metrics.jsonl")
    # Seed index 1 of a run with seed=3 is a 1-seed run with seed 4.
    for single, many in zip(rows_a, multi):
        for key, value in single.items():
            if isinstance(value, float):
                np.testing.assert_allclose(many[key][1], value, rtol=2e-3, atol=2e-3, err_msg=key)
            elif key == "env_steps":
                assert many[key] == value


def test_metrics_file_is_complete(tmp_path):
    train(tiny(tmp_path, "algo=redq", "ensemble_size=3"))
    rows = read_metrics(tmp_path / "metrics.jsonl")
    assert rows[-1]["env_steps"] == 160
    assert [r["env_steps"] for r in rows] == [32, 64, 96, 128, 160]  # warm-up ends at 64
    assert "critic/loss" not in rows[0] and "train/episodes" in rows[0]
    last = rows[-1]
    for key in ("eval/return", "time/sps", "critic/loss", "alpha/value",
                "actor/entropy", "ensemble/disagreement", "updates"):
        assert key in last, key
    assert "kappa/bar" not in last  # a rule logs only the parameters it has: REDQ learns no κ
    assert last["updates"] == (160 - 64) // 2
    assert (tmp_path / "config.yaml").exists() and (tmp_path / "params.msgpack").exists()
    assert any((tmp_path / "tb").iterdir())
    # Adam's layout as resolved (it shapes the checkpoint), so that a resume elsewhere restores it
    assert "adam_layout: flat" in (tmp_path / "config.yaml").read_text().splitlines()


@pytest.mark.slow  # compiles Playground's cheetah: ~70 s on a 2-core CPU
def test_cli_cheetah_run_with_two_envs(tmp_path):
    code = main(["env=cheetah-run", "parallel_envs=2", "total_steps=40", "warmup_steps=0",
                 "batch_size=16", "hidden_sizes=[16]", "log_every=20", "eval_episodes=1",
                 "episode_length=10", "progress=false", f"out_dir={tmp_path}"])
    assert code == 0
    rows = read_metrics(tmp_path / "metrics.jsonl")
    assert rows[-1]["env_steps"] == 40 and rows[-1]["eval/return"] is not None


def test_cli_hopper_host_sample_efficient_two_seeds(tmp_path):
    code = main(["env=Hopper-v5", "backend=host", "regime=sample_efficient", "seeds=2",
                 "total_steps=30", "warmup_steps=20", "batch_size=16", "hidden_sizes=[16]",
                 "log_every=10", "eval_episodes=1", "episode_length=15", "progress=false",
                 f"out_dir={tmp_path}"])
    assert code == 0
    rows = read_metrics(tmp_path / "metrics.jsonl")
    assert [r["env_steps"] for r in rows] == [10, 20, 30]
    last = rows[-1]
    assert len(last["eval/return"]) == 2 and len(last["critic/loss"]) == 2
    assert last["updates"] == (30 - 20 + 1) * 20
    cfg = json.loads((tmp_path / "summary.json").read_text())
    assert cfg["backend"] == "host"


@pytest.mark.parametrize("args, message", [
    (["ensemble_sise=4"], "unknown key 'ensemble_sise'; did you mean 'ensemble_size'?"),
    (["env=hoper"], "unknown env 'hoper'; did you mean"),
    (["algo=td3"], "unknown algo 'td3'; choose one of: dea, redq, sac"),
    (["env=ant", "backend=host"], "env 'ant' has no 'host' backend; it supports: mjx"),
    (["backend=tpu"], "unknown backend 'tpu'"),
    (["ensemble_size=1"], "ensemble_size must be >= 2, got 1"),
    (["algo=sac", "ensemble_size=1"], "ensemble_size must be >= 2, got 1"),
    (["parallel_envs=0"], "parallel_envs must be a positive integer, got 0"),
    (["total_steps=-5"], "total_steps must be a positive integer, got -5"),
    (["batch_size=512", "buffer_size=100"], "batch_size=512 is larger than buffer_size=100"),
    (["regime=huge"], "unknown regime 'huge'; choose one of: interactive, sample_efficient, massive"),
    (["kappa_bar_init=1.5"], "kappa_bar_init must lie in (-1, 1)"),
    (["env=ant", "env_workers=4"], "env_workers=4 spreads envs over processes, but env=ant runs on the mjx backend"),
    (["kappa_critics=later"], "unknown kappa_critics 'later'; choose one of: updated, pre_update"),
    (["profile=cleanrl"], "unknown profile 'cleanrl'; choose one of: none, brax"),
    (["truncation=drop"], "unknown truncation 'drop'; choose one of: bootstrap, mask"),
    (["env=Hopper-v5", "eval_workers=-1"], "eval_workers must be >= 0, got -1"),
    (["critic_kernel=fused", "critic_layer_norm=true"], "critic_kernel=fused needs critic_layer_norm=false"),
    (["critic_kernel=fused", "hidden_sizes=[64,64,64]"], "critic_kernel=fused needs two hidden layers"),
    (["critic_kernel=fused", "hidden_sizes=[256,100]"], "needs hidden widths that are powers of two >= 16"),
    (["critic_kernel=fused_all", "hidden_sizes=[256]"], "critic_kernel=fused_all needs two hidden layers"),
    (["critic_kernel=triton"], "unknown critic_kernel 'triton'; choose one of: xla, fused, fused_all"),
    (["batch_size=abc"], "bad value for batch_size"),
    (["oops"], "expected key=value"),
])
def test_bad_input_is_refused_with_one_line(args, message, capsys):
    with pytest.raises(ConfigError, match=None) as err:
        load_config(args)
    assert message in str(err.value) and "\n" not in str(err.value)
    assert main(args) == 2
    captured = capsys.readouterr().err.strip()
    assert captured.startswith("error: ") and message in captured and "\n" not in captured


def test_bad_input_from_the_shell_exits_2_without_traceback():
    proc = subprocess.run([sys.executable, "-m", "dea_mjx.run", "env=nope"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "unknown env 'nope'" in proc.stderr


def test_presets_load():
    for regime, n, utd in (("interactive", 2, 1), ("sample_efficient", 10, 20)):
        cfg = load_config(["env=Hopper-v5", f"regime={regime}"])
        assert (cfg.ensemble_size, cfg.updates_per_step, cfg.parallel_envs, cfg.backend) == (n, utd, 1, "host")
    massive = load_config(["env=ant", "regime=massive", "parallel_envs=4096"])
    assert massive.parallel_envs == 4096 and massive.backend == "mjx"
    assert load_config(["algo=redq"]).redq_subset_size == 2
    assert load_config([]).algo == "dea"


def test_help_lists_keys_presets_and_tasks(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for word in ("ensemble_size", "kappa_bar_init", "sample_efficient", "Hopper-v5", "cheetah-run"):
        assert word in out


def replay_copies(compiled_text: str, rows: int) -> list[str]:
    return [line for line in compiled_text.splitlines()
            if re.search(rf"= f32\[(1,)?{rows}[,\]].* copy\(", line)]


@pytest.mark.slow  # compiles the chunk and the host step at 1 and 2 seeds: ~50 s on a 2-core CPU
def test_no_program_copies_the_replay():
    # A replay copied on every call makes a 1M-row buffer ~10x slower (seen: one seed without
    # vmap, the host step's learning cond). The compiled programs must update it in place.
    from dea_mjx.drivers.host import host_step, make_host_train
    from dea_mjx.parallel import Spread
    from envs.types import EnvStep

    rows = 4096
    for seeds in (1, 2):
        cfg = load_config(merged(TINY, [f"buffer_size={rows}", f"seeds={seeds}"]))
        spread = Spread(cfg, 1)
        env = MjxVecEnv(get_task(cfg.env), 2, episode_length=40, seeds_axis=spread.seeds_axis)
        trainer = make_mjx_train(cfg, env, env)
        state = jax.eval_shape(spread.per_seed(trainer.init), seed_keys(cfg))
        chunk = jax.jit(spread.per_seed(trainer.chunk, shared=2), donate_argnums=0)
        text = chunk.lower(state, jnp.int32(3), jnp.bool_(True)).compile().as_text()
        assert replay_copies(text, rows) == [], ("chunk", seeds)

        host = make_host_train(cfg, 5, 1, 1)
        state = jax.eval_shape(spread.per_seed(host.init), seed_keys(cfg))
        obs = np.zeros((seeds, 1, 5), np.float32)
        step = EnvStep(obs, obs, np.zeros((seeds, 1), np.float32), np.zeros((seeds, 1), bool),
                       np.zeros((seeds, 1), bool))
        program = jax.jit(host_step(spread, host), donate_argnums=0)
        text = program.lower(state, obs, np.zeros((seeds, 1, 1), np.float32), step, obs,
                             jnp.bool_(True)).compile().as_text()
        assert replay_copies(text, rows) == [], ("host step", seeds)


def test_the_last_evaluation_happens_once_when_the_cadence_does_not_divide_the_run(tmp_path):
    """eval_every=120 on a 250-step run: the multiple at 240 lies closer to the end than half an
    interval, so the end's evaluation is the only one there (not a second one 10 steps on)."""
    train(tiny(tmp_path, "total_steps=250", "eval_every=120"))
    evaluated = [r["env_steps"] for r in read_metrics(tmp_path / "metrics.jsonl") if "eval/return" in r]
    assert evaluated == [120, 250]


def test_unrolled_updates_learn_what_the_loop_learns(tmp_path):
    # update_unroll changes the program's shape (a loop of U updates, a loop of k at a time, or
    # straight-line code), not the updates; XLA may fuse the unrolled reductions differently, so
    # they agree to float32 rounding, and the κ losses, quotients by a disagreement that starts
    # near zero, to 1%.
    rows = {}
    for unroll in (1, 2, 3):
        train(tiny(tmp_path / str(unroll), "updates_per_step=3", f"update_unroll={unroll}"))
        rows[unroll] = learner_rows(tmp_path / str(unroll) / "metrics.jsonl")
    for unroll in (2, 3):
        assert len(rows[unroll]) == len(rows[1]) and "kappa/bar" in rows[1][-1]
        for loop, unrolled in zip(rows[1], rows[unroll]):
            assert loop.keys() == unrolled.keys()
            for key, value in loop.items():
                if not isinstance(value, float):
                    assert unrolled[key] == value, (unroll, key)
                    continue
                rtol = 1e-2 if key.startswith("kappa/") and key.endswith("_loss") else 1e-5
                np.testing.assert_allclose(unrolled[key], value, rtol=rtol, atol=1e-6, err_msg=(unroll, key))


def test_a_chunks_metrics_are_the_mean_of_its_updates_metrics():
    # learn sums the U updates' metrics in the scan's carry (the scalars as one flat vector, the
    # per-row ones as one [metrics, B] array, reduced after the loop); the result is each
    # metric's mean over the U updates as the learner computes them one by one, and the
    # learner ends where the updates one by one take it.
    from dea_mjx.bench.counts import batches
    from dea_mjx.learner import make_learner
    from dea_mjx.replay import REPLAYS
    from dea_mjx.train import make_core

    obs_size, act_size, updates, batch = 5, 2, 3, 16
    cfg = load_config(["env=cartpole-balance", "algo=dea", "ensemble_size=3", "hidden_sizes=[16,16]",
                       f"batch_size={batch}", f"updates_per_step={updates}", "buffer_size=64",
                       "normalize_obs=false", "parallel_envs=2"])
    core, learner = make_core(cfg, obs_size, act_size), make_learner(cfg, obs_size, act_size)
    state = core.init_state(jax.random.PRNGKey(0), None, jnp.zeros((1, obs_size)))
    rows = jax.tree.map(lambda x: x[0], batches(64, 1, obs_size, act_size))  # 64 random rows
    replay = REPLAYS[cfg.replay]
    state = state.replace(replay=replay.add(state.replay, rows))
    key = jax.random.PRNGKey(2)
    learned, metrics = jax.jit(core.learn)(state, key)

    k_sample, k_update = jax.random.split(key)
    drawn, _ = replay.sample(state.replay, k_sample, updates * batch)
    learner_state, by_update = state.learner, []
    for i, update_key in enumerate(jax.random.split(k_update, updates)):
        minibatch = jax.tree.map(lambda x: x[i * batch:(i + 1) * batch], drawn)
        learner_state, one = jax.jit(learner.update)(learner_state, minibatch, update_key)
        by_update.append(one)
    assert metrics.keys() == by_update[0].keys() and "kappa/bar" in metrics
    for name, value in metrics.items():
        assert np.shape(value) == (), name  # a per-row metric leaves the chunk as its mean
        want = np.mean([float(m[name]) for m in by_update])
        np.testing.assert_allclose(float(value), want, rtol=1e-4, atol=1e-6, err_msg=name)
    for a, b in zip(jax.tree.leaves(learned.learner), jax.tree.leaves(learner_state)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
