"""The XLA options the package adds to ``XLA_FLAGS`` (``dea_mjx/xla_options.py``)."""

import os
import subprocess
import sys

from dea_mjx import xla_options

MODE = "xla_gpu_command_buffer_scheduling_mode"


def test_the_defaults_are_added_after_the_flags_already_set():
    assert xla_options.with_defaults("") == f"--{MODE}=CONCURRENT"
    assert xla_options.with_defaults(" --xla_cpu_use_thunk_runtime=true ") == (
        f"--xla_cpu_use_thunk_runtime=true --{MODE}=CONCURRENT")


def test_an_option_the_user_set_keeps_the_users_value():
    assert xla_options.with_defaults(f"--{MODE}=LHS") == f"--{MODE}=LHS"
    env = {"XLA_FLAGS": f"--a --{MODE}=SERIALIZE"}
    xla_options.apply(env)
    assert env == {"XLA_FLAGS": f"--a --{MODE}=SERIALIZE"}
    env = {}
    xla_options.apply(env)
    assert env == {"XLA_FLAGS": f"--{MODE}=CONCURRENT"}


def test_merged_flags_replace_an_option_of_the_same_name_and_keep_the_rest():
    base = f"--xla_force_host_platform_device_count=2 --{MODE}=CONCURRENT"
    assert xla_options.merged(base, f"--{MODE}=LHS") == (
        f"--xla_force_host_platform_device_count=2 --{MODE}=LHS")
    assert xla_options.merged(base, "") == base
    assert xla_options.merged("", "--a=1 --b") == "--a=1 --b"
    assert xla_options.options_in("--a=1 --b x --c=d=e") == {"a", "b", "c"}
    assert xla_options.option_value(f"--{MODE}=CONCURRENT --b --{MODE}=LHS", MODE) == "LHS"
    assert xla_options.option_value("--b", "b") == "" and xla_options.option_value("--b", MODE) is None


def test_importing_the_package_sets_them_before_jax_starts_and_this_jax_accepts_them():
    """In a fresh process: ``import dea_mjx`` adds the option, and a computation runs with it
    (XLA aborts the process on an option it does not know, so a JAX without it fails here)."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    code = ("import os, dea_mjx, jax.numpy as jnp; "
            "print(os.environ['XLA_FLAGS']); print(float(jnp.arange(4.0).sum()))")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == [f"--{MODE}=CONCURRENT", "6.0"]
