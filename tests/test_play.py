"""Using what a run trained: ``load_policy`` gives the trainer's own actions, ``dea_mjx.play``
replays the last evaluation to the same returns and writes a video a reader opens."""

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from dea_mjx import load_policy
from dea_mjx.runs import RunError

TINY = {"mjx": ["env=cartpole-balance", "parallel_envs=2", "total_steps=256", "warmup_steps=64",
                "episode_length=60", "eval_every=128"],
        "host": ["env=Hopper-v5", "parallel_envs=1", "seeds=2", "total_steps=200", "warmup_steps=64",
                 "eval_every=100", "normalize_obs=true"]}
COMMON = ["batch_size=32", "hidden_sizes=[32,32]", "log_every=64", "eval_episodes=2", "progress=false", "keep=3",
          "checkpoint_every=64"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from dea_mjx.run import main

    out = {}
    for backend, args in TINY.items():
        out[backend] = tmp_path_factory.mktemp(backend) / "run"
        assert main([*args, *COMMON, f"out_dir={out[backend]}"]) == 0
    return out


def play(run_dir, *args):
    proc = subprocess.run([sys.executable, "-m", "dea_mjx.play", str(run_dir), *args], capture_output=True,
                          text=True, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout, json.loads(proc.stdout.strip().splitlines()[-1])


def last_eval(run_dir):
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [r["eval/return"] for r in rows if r.get("eval/return") is not None][-1]


@pytest.mark.parametrize("backend", ["mjx", "host"])
def test_the_loaded_policy_acts_as_the_trainer_and_a_checkpoint_as_the_final_file(backend, runs):
    """The final file and the last checkpoint (the trainer's own state, restored through its
    driver) give the same deterministic actions, for every seed; a key samples."""
    from dea_mjx.checkpoint import Checkpointer

    run = runs[backend]
    final_step = Checkpointer(run / "checkpoints", 3).latest()
    seeds = load_policy(run).seeds
    obs = jax.random.normal(jax.random.PRNGKey(0), (4, load_policy(run).obs_size))
    for i in range(seeds):
        policy, restored = load_policy(run, seed_index=i), load_policy(run, checkpoint=final_step, seed_index=i)
        assert policy.source == "final" and restored.source == f"checkpoint {final_step}"
        np.testing.assert_array_equal(jax.jit(policy.act)(obs), jax.jit(restored.act)(obs))
        sampled = policy.act(obs, jax.random.PRNGKey(1))
        assert sampled.shape == (4, policy.action_size) and not np.allclose(sampled, policy.act(obs))
    if seeds > 1:  # the seeds trained apart: their policies differ
        assert not np.allclose(load_policy(run, seed_index=0).act(obs), load_policy(run, seed_index=1).act(obs))


@pytest.mark.parametrize("backend", ["mjx", "host"])
def test_play_replays_the_last_evaluation_and_writes_a_video(backend, runs):
    from PIL import Image

    run = runs[backend]
    logged = last_eval(run)
    seed = 1 if isinstance(logged, list) else 0
    text, summary = play(run, "--seed-index", str(seed))
    expected = logged[seed] if isinstance(logged, list) else logged
    assert summary["mean"] == pytest.approx(expected, rel=1e-5, abs=1e-4), text
    assert len(summary["returns"]) == 2 and summary["env_steps"] == {"mjx": 256, "host": 200}[backend]  # the end
    if "video" not in summary:  # no headless GL here: said in one line, returns still there
        assert "no video: MuJoCo opened no headless GL context" in text
        pytest.skip("no EGL or OSMesa context on this machine")
    with Image.open(summary["video"]) as gif:
        assert gif.n_frames > 1 and gif.size == (320, 240)
        gif.seek(gif.n_frames // 2)
        assert np.asarray(gif.convert("RGB")).std() > 5  # a picture, not a blank frame


def test_a_run_that_cannot_load_is_one_line(runs, tmp_path):
    with pytest.raises(RunError, match="seed_index=5, but .* trained seeds 0..1"):
        load_policy(runs["host"], seed_index=5)
    with pytest.raises(RunError, match="has no checkpoint at 7 env steps; kept: "):
        load_policy(runs["mjx"], checkpoint=7)
    with pytest.raises(RunError, match="is not a run folder"):
        load_policy(tmp_path)
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    for name in ("config.yaml", "metrics.jsonl"):
        (damaged / name).write_bytes((runs["mjx"] / name).read_bytes())
    (damaged / "policy.msgpack").write_bytes(b"\x93not a policy")
    with pytest.raises(RunError, match="its policy file does not fit this run's networks"):
        load_policy(damaged)
    proc = subprocess.run([sys.executable, "-m", "dea_mjx.play", str(damaged), "--no-video"], capture_output=True,
                          text=True, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert proc.returncode == 2 and proc.stderr.startswith("error: ") and proc.stderr.count("\n") == 1
