"""Files a run writes and reads: atomic writes, JSON lines, and what machine wrote them.

The bottom of the package: nothing here imports JAX or another module of dea_mjx.
"""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

POLICY_FILE = "policy.msgpack"  # a finished run's policy: every seed's actor and observation statistics


def write_atomic(path, data: bytes | str) -> None:
    """Writes ``data`` to ``path`` through ``<path>.tmp`` and a rename: a run stopped mid-write
    leaves the previous file whole, never half of a new one."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    if isinstance(data, str):
        tmp.write_text(data)
    else:
        tmp.write_bytes(data)
    tmp.replace(path)


def write_json(path, data) -> None:
    """``data`` as indented JSON, atomically."""
    write_atomic(path, json.dumps(data, indent=2) + "\n")


def read_jsonl(path) -> list[dict]:
    """The rows of a JSON-lines file (``metrics.jsonl``), blank lines skipped."""
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def cpu_model() -> str:
    """The host CPU's model name as the OS reports it (``/proc/cpuinfo`` on Linux)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware", "cpu model")):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def host_description() -> dict:
    """The machine a run's host loop ran on: CPU model and the cores this process may use (a
    CPU-only run's wall time means nothing without them)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count()
    return {"cpu": cpu_model(), "cores": cores}
