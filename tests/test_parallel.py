"""Several devices on one CPU: XLA's host platform split into 2 devices, in a subprocess
(the flag must be set before jax starts)."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dea_mjx.logger import read_metrics

ROOT = Path(__file__).resolve().parent.parent
COMMON = ["env=cartpole-balance", "total_steps=600", "warmup_steps=0", "log_every=200",
          "eval_every=0", "eval_episodes=2", "batch_size=32", "buffer_size=2000",
          "progress=false", "hidden_sizes=[32,32]"]


def run_two_device(tmp_path: Path, runs: dict[str, list[str]]) -> None:
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        from dea_mjx.config import load_config
        from dea_mjx.runner import train
        runs = {runs!r}
        for name, args in runs.items():
            train(load_config({COMMON!r} + args + ["out_dir={tmp_path}/" + name]))
    """)
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    done = subprocess.run([sys.executable, "-c", script], env=env, cwd=ROOT, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]


def rows(path: Path) -> list[dict]:
    return read_metrics(path / "metrics.jsonl")


def learned(path: Path, key: str) -> np.ndarray:
    return np.asarray([r[key] for r in rows(path) if r.get(key) is not None], float)


@pytest.mark.slow
def test_seeds_over_two_devices_match_one_device_runs_and_data_parallel_tracks_one_device(tmp_path):
    run_two_device(tmp_path, {
        "seeds_2dev": ["seeds=2", "devices=2", "device_strategy=seeds", "parallel_envs=4"],
        "seed1_1dev": ["seeds=1", "seed=1", "devices=1", "parallel_envs=4"],
        "data_2dev": ["seed=1", "devices=2", "device_strategy=data", "parallel_envs=4"],
    })
    # (a) seed 1 of the 2-device run is the 1-seed run with seed=1. Not bit for bit: XLA
    # compiles the sharded program apart, which moves the last float bits (params ~3e-7 apart
    # after 400 updates); the metrics agree to 1e-5.
    two = np.asarray([r["critic/loss"][1] for r in rows(tmp_path / "seeds_2dev") if r.get("critic/loss")])
    one = learned(tmp_path / "seed1_1dev", "critic/loss")
    np.testing.assert_allclose(two, one, rtol=1e-5)
    config = (tmp_path / "seeds_2dev" / "config.yaml").read_text()
    assert "devices: 2" in config and "device_strategy: seeds" in config
    # (b) data parallel: replicas stay identical, and the loss curve tracks one device's
    # (same global batch and envs, other samples): within a factor of 2 at every log point,
    # the spread two seeds of one device show at this length (2.6 vs 1.3 at 400 steps).
    summary = json.loads((tmp_path / "data_2dev" / "summary.json").read_text())
    assert summary["replica_gap"] == 0.0 and summary["devices"] == 2
    assert summary["device_strategy"] == "data"
    data2, data1 = learned(tmp_path / "data_2dev", "critic/loss"), one
    assert data2.shape == data1.shape and np.all(np.abs(np.log(data2 / data1)) < np.log(2.0)), (data2, data1)


def test_bad_device_layouts_are_one_line_errors():
    from dea_mjx.backends import BACKENDS
    from dea_mjx.config import ConfigError, load_config
    from dea_mjx import parallel

    mjx, host = BACKENDS["mjx"], BACKENDS["host"]
    cfg = load_config(["devices=2", "seeds=3"])
    with pytest.raises(ConfigError, match="seeds must be a multiple of devices"):
        parallel.check_divisible(cfg, 2, mjx)
    cfg = load_config(["devices=2", "device_strategy=data", "parallel_envs=3"])
    with pytest.raises(ConfigError, match="parallel_envs=3 over devices=2"):
        parallel.check_divisible(cfg, 2, mjx)
    with pytest.raises(ConfigError, match=r"needs a backend whose envs step inside the compiled program \(backend=mjx\)"):
        parallel.check_divisible(load_config(["env=Hopper-v5", "device_strategy=data", "parallel_envs=2"]), 2, host)
    with pytest.raises(ConfigError, match="only 1 cpu device"):
        parallel.device_count(load_config(["devices=4"]))


def test_map_seeds_binds_the_seeds_axis_and_runs_one_seed_without_a_batch_axis():
    import jax
    import jax.numpy as jnp

    from dea_mjx import parallel

    def per_seed(x, shift):  # psum over the seeds axis where there is one
        total = jax.lax.psum(x.sum(), parallel.SEEDS) if x.ndim == 1 else x.sum()
        return {"total": total + shift, "one": 1.0}

    two = jax.jit(parallel.map_seeds(per_seed, 2, shared=1))(jnp.arange(6.0).reshape(2, 3), 1.0)
    np.testing.assert_array_equal(two["total"], [16.0, 16.0])  # 0+..+5 over both seeds, + 1
    seen = []

    def one_seed(x, shift):
        seen.append(x.shape)  # traced without the seed axis
        return {"total": x.sum() + shift, "one": 1.0}

    one = jax.jit(parallel.map_seeds(one_seed, 1, shared=1))(jnp.arange(3.0)[None], 1.0)
    assert seen == [(3,)]
    np.testing.assert_array_equal(one["total"], [4.0])
    assert one["one"].shape == (1,)  # python scalars come back with the seed axis too


def test_a_checkpoint_of_another_device_layout_is_refused_naming_the_change(tmp_path):
    """The checkpoint's shapes follow the run's device layout: a resume (and a tool that opens the run) names the change."""
    from dea_mjx import parallel
    from dea_mjx.config import ConfigError, load_config
    from dea_mjx.parallel import check_devices, device_change

    cfg = load_config(["env=cartpole-balance", "parallel_envs=2"])
    spread = parallel.Spread(cfg, 1)
    (tmp_path / "config.yaml").write_text(
        "derived:\n  devices: 2\n  device_strategy: data\n")
    assert device_change(tmp_path, spread) == "devices: 2 -> 1"
    with pytest.raises(ConfigError, match=r"^resume=true cannot change devices: 2 -> 1; start a new out_dir"):
        check_devices(tmp_path, spread)
    (tmp_path / "config.yaml").write_text(
        f"derived:\n  devices: 1\n  device_strategy: {spread.describe()['device_strategy']}\n")
    assert device_change(tmp_path, spread) is None
