"""What a newcomer meets on the command line: the headline command, resume from out_dir alone,
extension, bad out_dirs and keys, progress in a log, help, and the compilation cache."""

import json
import os
import shutil
import subprocess
import sys

import pytest

from conftest import merged
from dea_mjx.config import ConfigError, help_text, load_config, KEYS
from dea_mjx.logger import read_metrics
from dea_mjx.run import main
from dea_mjx.runner import train

TINY = ["env=cartpole-balance", "parallel_envs=2", "warmup_steps=64", "batch_size=32",
        "hidden_sizes=[32,32]", "log_every=32", "eval_every=96", "eval_episodes=2",
        "episode_length=40", "progress=false"]


def cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "dea_mjx.run", *args], capture_output=True, text=True,
                          env={**os.environ, "JAX_PLATFORMS": "cpu", **(env or {})})


def final_params(out):
    from flax import serialization
    return serialization.msgpack_restore((out / "params.msgpack").read_bytes())


def assert_same(a, b):
    import jax
    import numpy as np
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)


def test_the_headline_command_is_a_real_massive_run():
    cfg = load_config(["env=ant", "parallel_envs=1024"])
    assert (cfg.regime, cfg.parallel_envs, cfg.ensemble_size, cfg.updates_per_step) == ("massive", 1024, 10, 8)
    assert cfg.total_steps == 5_000_000 and cfg.normalize_obs and cfg.critic_layer_norm
    assert load_config(["env=ant", "parallel_envs=8"]).regime == ""  # CPU-sized: the defaults
    assert load_config(["env=ant", "parallel_envs=1024", "regime="]).ensemble_size == 2  # asked for none
    assert load_config(["env=Hopper-v5", "parallel_envs=1024"]).regime == ""  # host by default: no rule
    assert load_config(["env=Hopper-v5", "backend=mjx", "parallel_envs=1024"]).regime == "massive"  # its port


def test_the_massive_regime_learns_with_brax_sacs_switches_and_profile_none_undoes_them():
    from dea_mjx.config import DEFAULTS, SWITCHES, load_config
    import yaml
    from pathlib import Path

    brax = yaml.safe_load((Path(__file__).parents[1] / "configs/profile/brax.yaml").read_text())
    massive = load_config(["env=ant", "parallel_envs=1024"])
    # the regime's own choices are read over its profile's: α's step size (Brax's is 3e-4)
    assert massive.profile == "brax" and {k: getattr(massive, k) for k in brax} == brax | {"alpha_lr": 0.001}
    assert massive.kappa_critics == "pre_update"
    assert load_config(["env=Hopper-v5", "regime=sample_efficient", "profile=brax"]).alpha_lr == brax["alpha_lr"]
    ours = load_config(["env=ant", "parallel_envs=1024", "profile=none"])
    assert ours.profile == "none" and all(getattr(ours, k) == DEFAULTS[k] for k in SWITCHES)
    assert ours.batch_size == massive.batch_size == 512  # the regime's sizes either way
    # one switch set back on the command line, the others the regime's profile's
    one = load_config(["env=ant", "regime=massive", "target_entropy_scale=1.0"])
    assert one.target_entropy_scale == 1.0 and one.policy_std == brax["policy_std"]
    faithful = load_config(["env=Hopper-v5", "regime=sample_efficient"])
    assert faithful.profile == "" and all(getattr(faithful, k) == DEFAULTS[k] for k in SWITCHES)


def test_a_task_takes_its_suites_then_its_own_settings_under_a_regime_and_the_command_line_wins():
    settings = lambda *args: (lambda c: (c.regime, c.parallel_envs, c.actor_lr, c.alpha_lr, c.buffer_size))(
        load_config(list(args)))
    # Playground's tasks: Playground's shape and step sizes (configs/env/dm_control_suite.yaml)
    assert settings("env=walker-run", "regime=massive") == ("massive", 128, 1e-3, 1e-3, 4_194_304)
    assert settings("env=humanoid-run", "parallel_envs=128") == ("massive", 128, 1e-3, 1e-3, 4_194_304)
    # cheetah-run over its suite: α's step 3e-4, 1M rows and U = 16 (configs/env/cheetah-run.yaml)
    assert settings("env=cheetah-run", "parallel_envs=128") == ("massive", 128, 1e-3, 3e-4, 1_000_000)
    assert settings("env=cheetah-run", "regime=massive", "parallel_envs=512", "alpha_lr=0.001") == (
        "massive", 512, 1e-3, 1e-3, 1_000_000)
    updates = lambda *args: load_config(list(args)).updates_per_step
    # both Playground tasks measured take U = 16 (their own files); the suite's others keep its 8
    assert updates("env=cheetah-run", "regime=massive") == 16 and updates("env=walker-run", "regime=massive") == 16
    assert updates("env=humanoid-run", "regime=massive") == 8
    assert updates("env=cheetah-run", "regime=massive", "updates_per_step=4") == 4
    assert settings("env=ant", "regime=massive") == ("massive", 1024, 3e-4, 1e-3, 1_000_000)  # no file
    # the faithful regimes and a run with no regime read none (the paper's settings for every task)
    assert settings("env=cheetah-run", "regime=interactive")[2:] == (3e-4, 3e-4, 1_000_000)
    assert settings("env=cheetah-run", "parallel_envs=8")[1:] == (8, 3e-4, 3e-4, 1_000_000)
    # the suite is Playground's ports on mjx: on the host backend a task is no member
    assert settings("env=walker-run", "backend=host", "regime=massive") == ("massive", 1024, 3e-4, 1e-3, 1_000_000)
    # a task's own file holds for the backend it was measured on (cheetah-run's and walker-run's:
    # Playground's ports): the host's dm_control tasks keep the regime's U = 8, α's step, replay
    assert updates("env=walker-run", "backend=host", "regime=massive") == 8
    assert updates("env=cheetah-run", "backend=host", "regime=massive") == 8
    assert settings("env=cheetah-run", "backend=host", "regime=massive") == ("massive", 1024, 3e-4, 1e-3, 1_000_000)
    # the run's header names the files that made its settings
    from dea_mjx import parallel
    from dea_mjx.backends import BACKENDS
    from dea_mjx.runner import header

    cfg = load_config(["env=cheetah-run", "parallel_envs=128"])
    assert header(cfg, BACKENDS["mjx"], parallel.Spread(cfg, 1))[1] == (
        "presets: regime=massive, profile=brax, configs/env/dm_control_suite.yaml, configs/env/cheetah-run.yaml")
    cfg = load_config(["env=cheetah-run", "regime=interactive"])  # cheetah-run.yaml sets nothing for it
    assert header(cfg, BACKENDS["host"], parallel.Spread(cfg, 1))[1] == "presets: regime=interactive, profile=none"
    cfg = load_config(["env=cheetah-run", "backend=host", "regime=massive"])  # cheetah-run.yaml: mjx's
    assert header(cfg, BACKENDS["host"], parallel.Spread(cfg, 1))[1] == "presets: regime=massive, profile=brax"


def own_of(task):
    """What a task's own configs/env/<task>.yaml sets under the massive regime, as the config
    reads it (nothing without the file)."""
    from dea_mjx.config import env_presets

    return {k: v for path, section in env_presets(task, "mjx", "massive") if path.stem == task.name
            for k, v in section.items()}


def test_the_playground_suites_settings_are_playgrounds_own_sac_preset():
    """configs/env/dm_control_suite.yaml restates Playground's SAC preset for its ports (the one
    the peer runs): it must say what Playground's says, on every curated Playground task."""
    pytest.importorskip("mujoco_playground")
    from mujoco_playground.config import dm_control_suite_params

    from envs import TASKS

    ports = [t for t in TASKS.values() if t.playground_name]
    assert len(ports) >= 7
    for task in ports:
        theirs = dm_control_suite_params.brax_sac_config(task.playground_name)
        ours = load_config([f"env={task.name}", "backend=mjx", "regime=massive", "algo=sac", "ensemble_size=2"])
        own = own_of(task)  # a task's own file over the suite's (cheetah-run's: 1M rows, U = 16)
        pairs = {"parallel_envs": theirs.num_envs, "batch_size": theirs.batch_size,
                 "updates_per_step": theirs.grad_updates_per_step, "warmup_steps": theirs.min_replay_size,
                 "normalize_obs": theirs.normalize_observations,
                 "critic_layer_norm": theirs.network_factory.q_network_layer_norm,
                 "actor_lr": theirs.learning_rate, "critic_lr": theirs.learning_rate,
                 "buffer_size": theirs.max_replay_size}
        for key, value in pairs.items():
            assert getattr(ours, key) == own.get(key, value), (task.name, key)
    assert {"buffer_size", "updates_per_step"} <= set(own_of(TASKS["cheetah-run"]))


def test_a_bad_task_file_is_one_line_naming_the_file_and_what_it_may_hold(tmp_path, monkeypatch):
    from dea_mjx import config

    shutil.copytree(config.CONFIG_DIR, tmp_path / "configs")
    monkeypatch.setattr(config, "CONFIG_DIR", tmp_path / "configs")
    (tmp_path / "configs" / "env" / "ant.yaml").write_text("massiv:\n  actor_lr: 0.001\n")
    with pytest.raises(ConfigError, match=r"env/ant.yaml has sections massiv; its sections are regimes: "):
        load_config(["env=ant", "regime=massive"])
    (tmp_path / "configs" / "env" / "ant.yaml").write_text("massive:\n  actor_rate: 0.001\n")
    with pytest.raises(ConfigError, match=r"env/ant.yaml sets unknown keys under massive: actor_rate$"):
        load_config(["env=ant", "regime=massive"])
    (tmp_path / "configs" / "env" / "ant.yaml").write_text("backends: [gpu]\nmassive:\n  actor_lr: 0.001\n")
    with pytest.raises(ConfigError, match=r"env/ant.yaml: backends must name some of mjx, host, got \['gpu'\]$"):
        load_config(["env=ant", "regime=massive"])
    (tmp_path / "configs" / "env" / "cheetah-run.yaml").write_text("backends: host\nmassive:\n  actor_lr: 0.002\n")
    assert load_config(["env=cheetah-run", "regime=massive"]).actor_lr == 1e-3  # for host: mjx reads the suite's
    assert load_config(["env=cheetah-run", "backend=host", "regime=massive"]).actor_lr == 0.002
    (tmp_path / "configs" / "env" / "ant.yaml").write_text("massive: 0.001\n")
    with pytest.raises(ConfigError, match=r"env/ant.yaml: massive must map keys to values, got 0.001$"):
        load_config(["env=ant", "regime=massive"])
    (tmp_path / "configs" / "env" / "ant.yaml").write_text("massive:\n  actor_rate: 0.001\n")
    with pytest.raises(ConfigError, match=r"actor_rate"):  # a file is checked whole, whichever regime reads it
        load_config(["env=ant", "backend=mjx", "regime=interactive"])
    assert load_config(["env=ant", "parallel_envs=2"]).regime == ""  # no regime reads no file


def test_header_says_what_runs_and_warns_on_tiny_or_cpu_sized_runs():
    from dea_mjx import parallel
    from dea_mjx.backends import BACKENDS
    from dea_mjx.runner import header

    cfg = load_config(["env=ant", "parallel_envs=1024", "total_steps=2048", "warmup_steps=1024"])
    lines = header(cfg, BACKENDS["mjx"], parallel.Spread(cfg, 1))
    assert "ant (mjx)" in lines[0] and "dea N=10" in lines[0] and "1024 envs x 1 seeds" in lines[0]
    assert "8 updates per seed" in lines[0] and "replay ratio 4" in lines[0]
    assert any("only 8 gradient updates" in line for line in lines)
    assert any("1024 mjx envs on a CPU" in line for line in lines)


def test_resume_with_only_out_dir_extends_a_run_to_the_straight_result(tmp_path, capsys):
    straight, parts = tmp_path / "straight", tmp_path / "parts"
    train(load_config(TINY + ["total_steps=320", f"out_dir={straight}"]))
    assert main(TINY + ["total_steps=160", f"out_dir={parts}"]) == 0
    # Extension, with another log cadence: only resumable keys on the command line.
    assert main(["resume=true", f"out_dir={parts}", "total_steps=320", "log_every=64"]) == 0
    err = capsys.readouterr().err
    assert f"resuming {parts} from env_steps 160" in err
    assert_same(final_params(parts), final_params(straight))
    rows = read_metrics(parts / "metrics.jsonl")
    assert rows[-1]["env_steps"] == 320 and rows[-1]["updates"] == (320 - 64) // 2
    elapsed = [r["time/elapsed"] for r in rows]
    assert elapsed == sorted(elapsed)  # time continues across the resume
    summary = json.loads((parts / "summary.json").read_text())
    assert summary["wall_s"] >= elapsed[4]  # the first part's time is counted
    assert sorted(p.name for p in (parts / "checkpoints").iterdir() if p.name.isdigit()) == ["160", "320"]


def test_a_resume_refuses_keys_that_change_the_run_and_needs_a_run(tmp_path, capsys):
    with pytest.raises(ConfigError, match="has no checkpoint to resume from"):
        load_config(["resume=true", f"out_dir={tmp_path / 'none'}"])
    assert not (tmp_path / "none").exists()  # a refused resume leaves no folder behind
    out = tmp_path / "run"
    train(load_config(TINY + ["total_steps=96", f"out_dir={out}"]))
    capsys.readouterr()
    assert main(["resume=true", f"out_dir={out}", "batch_size=64"]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot change batch_size: 32 -> 64" in err and "\n" not in err
    assert main(["resume=true", f"out_dir={out}", "batch_size=32", "total_steps=128"]) == 0  # same value: fine
    assert main(TINY + ["total_steps=96", f"out_dir={out}"]) == 2  # a fresh run over a finished one
    assert "already holds a run" in capsys.readouterr().err


@pytest.mark.parametrize("out_dir", ["/proc/dea_mjx_cannot_be_here", "FILE/sub"])
def test_an_unwritable_out_dir_is_one_line_and_exit_2(tmp_path, capsys, out_dir):
    (tmp_path / "FILE").write_text("a file, not a folder")
    out_dir = out_dir.replace("FILE", str(tmp_path / "FILE"))
    assert main(TINY + ["total_steps=64", f"out_dir={out_dir}"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: out_dir=") and "cannot be written" in err and "\n" not in err


@pytest.mark.parametrize("args, message", [
    (["env=ant", "env=hopper"], "key 'env' given twice (env=ant and env=hopper)"),
    (["hidden_sizes=abc"], "for example hidden_sizes=[256,256]"),
    (["batch_size=1.5"], "for example batch_size=256"),
    (["learn_kappa=maybe"], "for example learn_kappa=false"),
])
def test_duplicate_keys_and_type_errors_are_one_line(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_help_gives_every_key_one_line_of_meaning_from_the_schema():
    text = help_text()
    for name in KEYS:
        line = next(line for line in text.splitlines() if line.strip().startswith(name + " "))
        assert len(line.split()) >= 3, line  # name, default, meaning


@pytest.fixture(scope="module")
def cold_run(tmp_path_factory):
    """One run on an empty cache (with the shared one every program loads in well under the
    2 s heartbeat): its log, its folder and the cache it filled, for the tests below."""
    root = tmp_path_factory.mktemp("cold")
    args = merged(TINY, ["progress=true", "total_steps=128", f"compile_cache={root / 'cache'}"])
    proc = cli(*args, f"out_dir={root / 'first'}", env={"DEA_MJX_QUIET_S": "2"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    return args, proc, root


def test_progress_lines_and_the_compile_heartbeat_in_a_log(cold_run):
    _, proc, _ = cold_run
    lines = proc.stderr.splitlines()
    assert any("128/128 (100%)" in line and " sps ETA " in line and "eval" in line for line in lines)
    assert any("still compiling the" in line for line in lines)  # said while nothing else printed
    assert "Traceback" not in proc.stderr and "not actively being maintained" not in proc.stderr


def test_the_eta_counts_from_the_end_of_the_warm_up(tmp_path, monkeypatch):
    """Warm-up steps (random actions, no updates) run many times faster than learning: a log
    point inside it says so instead of an ETA, and the next one's ETA is the learning rate's."""
    from types import SimpleNamespace

    import dea_mjx.logger as logger

    clock = iter([0.0, 10.0, 110.0])  # the logger's start, the warm-up's end, one log point later
    monkeypatch.setattr(logger, "time", SimpleNamespace(time=lambda: next(clock)))
    log = logger.MetricsLogger(tmp_path, total_steps=10_000, seeds=1, progress=False)
    assert log.progress_line(5_000, 500.0, learning=False).endswith("500 sps ETA ? (warm-up) eval -")
    line = log.progress_line(6_000, 10.0)  # 1,000 steps in 100 s: 4,000 left take 400 s
    log.close()
    assert "ETA 6:40 " in line, line


def test_tensorboard_and_playground_leave_an_installed_pytorch_unimported(tmp_path):
    # tensorboardX and Playground import PyTorch where it is installed (seconds of every start
    # on a GPU machine that has it); a stand-in torch that leaves a mark shows if it was.
    fake = tmp_path / "site"
    fake.mkdir()
    (fake / "torch.py").write_text(f"open({str(tmp_path / 'imported')!r}, 'w').close()\n")
    code = ("import sys; from dea_mjx.logger import MetricsLogger; "
            f"log = MetricsLogger({str(tmp_path / 'run')!r}, 10, 1, progress=False); "
            "log.log({'env_steps': 10, 'critic/loss': 1.5}); log.close(); "
            "from envs import get_task; from envs.mjx import load_upstream; "
            "load_upstream(get_task('cheetah-run')); "  # a Playground task
            "assert 'torch' not in sys.modules; import torch")  # importable again afterwards
    (tmp_path / "run").mkdir()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join([str(fake), os.getcwd()])})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert list((tmp_path / "run" / "tb").glob("events.out.tfevents.*"))
    assert (tmp_path / "imported").exists()  # by the test's own import after the logger's


def test_a_second_identical_run_loads_every_program_from_the_cache(cold_run, tmp_path):
    args, _, root = cold_run
    first, second = root / "first", tmp_path / "second"
    assert cli(*args, f"out_dir={second}").returncode == 0
    cold = json.loads((first / "summary.json").read_text())["compile"]
    warm = json.loads((second / "summary.json").read_text())["compile"]
    assert set(cold["programs"]) == {"init", "chunk", "evaluate"}  # warm-up shares the chunk
    assert cold["cache_hits"] == 0 and warm["cache_hits"] == warm["compiled"] == 3
    assert cold["lowered_from_cache"] == 0 and warm["lowered_from_cache"] == 3  # nothing traced
    cold_rows, warm_rows = (read_metrics(d / "metrics.jsonl") for d in (first, second))
    strip = lambda rows: [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]  # noqa: E731
    assert strip(cold_rows) == strip(warm_rows)  # a reused program computes the same run
    assert warm["cache_dir"] == str(root / "cache")
    assert sum(p["compile_s"] for p in warm["programs"].values()) < sum(
        p["compile_s"] for p in cold["programs"].values())
    startup = json.loads((second / "summary.json").read_text())["startup"]
    assert list(startup) == ["device_ready_s", "driver_start_s", "driver_ready_s", "first_chunk_done_s",
                             "first_learning_log_s"]
    assert list(startup.values()) == sorted(startup.values())  # a timeline, in the order it ran


def test_a_copied_cache_still_hits_and_a_damaged_lowered_entry_is_lowered_again(cold_run, tmp_path):
    args, _, root = cold_run
    cache = tmp_path / "cache"
    # A copy, as a cache carried to another machine or clone is; the other tests keep the whole one.
    shutil.copytree(root / "cache", cache)
    trees = sorted((cache / "lowered").glob("*.tree"))
    assert len(trees) == 3  # init, chunk, evaluate
    trees[0].write_bytes(b"not a pickle")
    proc = cli(*merged(args, [f"compile_cache={cache}"]), f"out_dir={tmp_path / 'second'}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    warm = json.loads((tmp_path / "second" / "summary.json").read_text())["compile"]
    # One lowered again; XLA's entries all hit, though the cache's folder changed (it once
    # entered XLA's key through JAX's GPU autotuning cache option).
    assert warm["lowered_from_cache"] == 2 and warm["cache_hits"] == 3


def test_the_summary_names_the_cache_without_a_folder_of_the_machine(tmp_path, monkeypatch):
    from dea_mjx.programs import cache_dir, cache_label

    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jax"))
    assert cache_dir("on") == tmp_path / "jax" and cache_label("on") == "$JAX_COMPILATION_CACHE_DIR"
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir("on") == tmp_path / "xdg" / "dea_mjx" / "jax"
    assert cache_label("on") == "$XDG_CACHE_HOME/dea_mjx/jax"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_label("on") == "~/.cache/dea_mjx/jax"
    assert cache_label("off") is None and cache_label("some/dir") == "some/dir"  # as given


def test_text_keys_keep_what_the_command_line_wrote():
    # YAML 1.1 reads off/on as booleans: compile_cache=off once made a cache folder named False.
    assert load_config(["compile_cache=off"]).compile_cache == "off"
    assert load_config(["compile_cache=on"]).compile_cache == "on"
    assert load_config(["out_dir=2024"]).out_dir == "2024"
    assert load_config(["kappa_bar_init=-0.5", "progress=false"]).progress is False  # typed keys still typed


def test_a_refused_catalogue_task_is_one_line_without_upstream_noise():
    """Looking a Gymnasium task up builds it, and Gymnasium's MuJoCo envs import GLFW, which
    warns without a display: the newcomer sees the one line of the refusal, nothing else."""
    proc = cli("env=Reacher-v5", "backend=mjx")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["error: env 'Reacher-v5' has no 'mjx' backend; it supports: host"]
