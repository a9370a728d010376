"""The XLA options this project sets by default, added to ``XLA_FLAGS`` before JAX reads it.

XLA reads ``XLA_FLAGS`` once, when JAX starts its first backend, so ``dea_mjx/__init__.py``
adds these when the package is imported: every entry point (``run``, ``bench``, ``study``,
the tests) and a script that imports ``dea_mjx`` before its first JAX computation get them.
An option already in ``XLA_FLAGS`` keeps the value written there, so
``XLA_FLAGS=--xla_gpu_command_buffer_scheduling_mode=LHS`` runs with XLA's own default.
Each option changes only how the compiled program runs, never what it computes.

This module imports nothing of JAX: it must run before JAX does.
"""

from __future__ import annotations

import os
from typing import MutableMapping

DEFAULTS = {
    # A chunk's updates run as CUDA graphs of many small kernels. XLA's default (LHS) runs a
    # graph's kernels in the program's schedule, each after the one before it; CONCURRENT links
    # each kernel only to those whose buffers it reads or writes, so that kernels that do not
    # depend on each other may run at once and fill a GPU that one small kernel leaves idle.
    # A GPU-only option: on a CPU it is read and ignored.
    "xla_gpu_command_buffer_scheduling_mode": "CONCURRENT",
}


def options_in(flags: str) -> set[str]:
    """The option names set in an ``XLA_FLAGS`` string (``--name=value`` or ``--name``)."""
    return {word[2:].split("=", 1)[0] for word in flags.split() if word.startswith("--")}


def option_value(flags: str, name: str) -> str | None:
    """The value an ``XLA_FLAGS`` string gives option ``name`` (its last), or None."""
    values = [w.split("=", 1)[1] if "=" in w else "" for w in flags.split() if options_in(w) == {name}]
    return values[-1] if values else None


def with_defaults(flags: str) -> str:
    """``flags`` with each of ``DEFAULTS`` appended that it does not already set."""
    present = options_in(flags)
    added = [f"--{name}={value}" for name, value in DEFAULTS.items() if name not in present]
    return " ".join(filter(None, (flags.strip(), *added)))


def merged(flags: str, extra: str) -> str:
    """``flags`` with ``extra`` appended, an option ``extra`` sets replacing its value in
    ``flags`` (XLA would refuse neither, but which of two values wins is not its promise)."""
    replaced = options_in(extra)
    kept = [w for w in flags.split() if not (w.startswith("--") and options_in(w) & replaced)]
    return " ".join([*kept, *extra.split()])


def apply(environ: MutableMapping[str, str] = os.environ) -> None:
    """Adds ``DEFAULTS`` to ``environ["XLA_FLAGS"]`` (see the module's docstring)."""
    flags = with_defaults(environ.get("XLA_FLAGS", ""))
    if flags:
        environ["XLA_FLAGS"] = flags
