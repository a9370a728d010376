"""Checkpoints, resume-exactness, the divergence guard, memory preflight and resume checks."""

import os
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dea_mjx.checkpoint import Checkpointer
from dea_mjx.config import ConfigError, load_config
from dea_mjx.logger import read_metrics
from dea_mjx.run import main
from dea_mjx.runner import train

MJX = ["env=cartpole-balance", "parallel_envs=2", "warmup_steps=64", "batch_size=32",
       "hidden_sizes=[32,32]", "log_every=32", "eval_every=96", "eval_episodes=2",
       "episode_length=40", "progress=false"]
HOST = ["env=Hopper-v5", "parallel_envs=1", "seeds=2", "warmup_steps=20", "batch_size=16",
        "hidden_sizes=[16]", "log_every=10", "eval_every=20", "eval_episodes=1",
        "episode_length=15", "ensemble_size=3", "updates_per_step=2", "progress=false"]


def learner_rows(path):
    return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in read_metrics(path)]


def params(out):
    from flax import serialization
    return serialization.msgpack_restore((out / "params.msgpack").read_bytes())


def assert_same_params(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)


def test_killed_mjx_run_resumes_to_the_straight_run(tmp_path):
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    train(load_config(MJX + ["total_steps=320", f"out_dir={straight}"]))
    args = [sys.executable, "-m", "dea_mjx.run", *MJX, "total_steps=320", "checkpoint_every=32",
            f"out_dir={killed}"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "JAX_PLATFORMS": "cpu"})
    deadline = time.time() + 300
    while not any(p.name.isdigit() for p in (killed / "checkpoints").glob("*")) and time.time() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "stopped by SIGTERM" in err and "resume=true" in err
    assert read_metrics(killed / "metrics.jsonl")[-1]["env_steps"] < 320
    assert main(MJX + ["total_steps=320", "resume=true", f"out_dir={killed}"]) == 0
    assert learner_rows(killed / "metrics.jsonl") == learner_rows(straight / "metrics.jsonl")
    assert_same_params(params(killed), params(straight))


def test_host_run_resumes_exactly_and_can_extend(tmp_path):
    straight, parts = tmp_path / "straight", tmp_path / "parts"
    whole = train(load_config(HOST + ["total_steps=50", f"out_dir={straight}"]))
    # The parts step their envs in worker processes, two and then one (resumed from the
    # workers' checkpoint): the same numbers as the straight run's one process.
    train(load_config(HOST + ["total_steps=30", "env_workers=2", "eval_workers=2", f"out_dir={parts}"]))
    extended = train(load_config(HOST + ["total_steps=50", "resume=true", "env_workers=1",
                                         f"out_dir={parts}"]))
    # The summary says where each process's vector steps went, and what evaluating took.
    # Steps 0-18 fill the 20-row warm-up; step 19 is the first to learn. A process's first
    # step compiles the program and is left out.
    assert [whole["step_split"][p]["steps"] for p in ("warmup", "learning")] == [18, 31]
    assert [extended["step_split"][p]["steps"] for p in ("warmup", "learning")] == [0, 19]
    assert all(whole["step_split"][p][k] > 0 for p in ("warmup", "learning")
               for k in ("env_ms", "launch_ms", "wait_ms"))
    assert 0 < whole["evaluate_s"] < whole["wall_s"]
    a, b = learner_rows(straight / "metrics.jsonl"), learner_rows(parts / "metrics.jsonl")
    assert [r["env_steps"] for r in b] == [10, 20, 30, 40, 50]
    # The 30-step run evaluated at its end (30), the straight one did not: compare the rest.
    drop = lambda rows: [{k: v for k, v in r.items() if k != "eval/return"} for r in rows]
    assert drop(a) == drop(b)
    assert a[-1]["eval/return"] == b[-1]["eval/return"]
    assert_same_params(params(parts), params(straight))


def test_interrupted_checkpoint_write_leaves_the_previous_one(tmp_path):
    ckpt = Checkpointer(tmp_path / "ck", keep=2)
    state = {"w": jnp.arange(4.0), "empty": jnp.zeros((0,))}
    ckpt.save(1, state, {"env_steps": 1, "step": 1}, host={"x": 1})
    with pytest.raises(Exception):
        ckpt.save(2, {"w": jnp.ones(4), "empty": jnp.zeros((0,))}, {"env_steps": 2, "step": 2},
                  host={"unpicklable": lambda: 0})
    # A write killed mid-way leaves orbax's temporary folder behind; it is never "latest".
    (tmp_path / "ck" / "3.orbax-checkpoint-tmp").mkdir()
    (tmp_path / "ck" / "3.orbax-checkpoint-tmp" / "junk").write_text("partial")
    ckpt.close()
    fresh = Checkpointer(tmp_path / "ck", keep=2)
    assert fresh.latest() == 1
    restored, meta, host = fresh.restore(1, state)
    np.testing.assert_array_equal(restored["w"], jnp.arange(4.0))
    assert meta["env_steps"] == 1 and host == {"x": 1} and restored["empty"].shape == (0,)


def test_keep_limits_checkpoints(tmp_path):
    ckpt = Checkpointer(tmp_path / "ck", keep=2)
    for step in (1, 2, 3):
        ckpt.save(step, {"w": jnp.full(2, float(step))}, {"env_steps": step, "step": step}, host={"s": step})
    assert sorted(ckpt.manager.all_steps()) == [2, 3]
    assert sorted(p.name for p in (tmp_path / "ck").glob("host_*.pkl")) == ["host_2.pkl", "host_3.pkl"]


def test_nan_stops_the_run_with_a_one_line_message(tmp_path, capsys):
    code = main(MJX + ["total_steps=192", "reward_scale=1e38", "checkpoint_every=64",
                       f"out_dir={tmp_path}"])
    err = capsys.readouterr().err.strip().splitlines()[-1]  # after the run's header
    assert code == 3, err
    assert err.startswith("error: diverged at env_steps=")
    assert any(k in err for k in ("critic/loss", "critic/q_mean", "actor/loss", "parameters"))


def test_preflight_refuses_an_oversized_buffer_without_allocating(tmp_path, capsys):
    start = time.time()
    code = main(["env=Humanoid-v5", "buffer_size=2000000000", "seeds=10", f"out_dir={tmp_path}"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "run does not fit: replay" in err and "GiB" in err and "\n" not in err
    assert time.time() - start < 10  # refused before any allocation or compilation


def test_resume_without_checkpoint_or_with_new_shapes_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="has no checkpoint to resume from"):
        train(load_config(MJX + ["total_steps=64", "resume=true", f"out_dir={tmp_path / 'none'}"]))
    with pytest.raises(ConfigError, match="needs the out_dir"):
        train(load_config(MJX + ["resume=true"]))
    out = tmp_path / "run"
    train(load_config(MJX + ["total_steps=96", f"out_dir={out}"]))
    with pytest.raises(ConfigError, match=r"cannot change buffer_size: 1000000 -> 5000, ensemble_size: 2 -> 4"):
        train(load_config(MJX + ["total_steps=96", "resume=true", "ensemble_size=4",
                                 "buffer_size=5000", f"out_dir={out}"]))
