"""What an update launches: kernels counted in a program's optimised HLO (CPU or GPU, no
device needed) and, under the JAX profiler, the kernels a device ran and their time."""

from __future__ import annotations

import collections
import gzip
import json
import re
import tempfile
import time
from pathlib import Path

import jax
import numpy as np


_OPCODE = re.compile(r"^\s*(?:ROOT\s+)?%?([\w.\-]+)\s*=\s*(\([^=]*?\)|\S+)\s+([\w\-]+)\(")
_NOT_LAUNCHED = {"parameter", "constant", "get-tuple-element", "tuple", "bitcast", "while",
                 "conditional", "call", "after-all", "partition-id", "replica-id", "opt-barrier"}


def launched(hlo: str) -> tuple[dict[str, list[dict]], str | None, str | None]:
    """The instructions that run as a kernel of their own, per computation (each as its
    ``name``, ``opcode``, result ``shape`` and JAX ``op_name``), the entry computation's name
    and the largest loop body's (see ``launches``)."""
    inner = set(re.findall(r"(?:calls|to_apply|condition|comparator)=%?([\w.\-]+)", hlo))
    bodies = set(re.findall(r"body=%?([\w.\-]+)", hlo))
    for branches in re.findall(r"branch_computations=\{([^}]*)\}", hlo):
        bodies |= {b.strip().lstrip("%") for b in branches.split(",")}
    bodies |= set(re.findall(r"(?:true|false)_computation=%?([\w.\-]+)", hlo))
    per: dict[str, list[dict]] = {}
    name, entry = None, None
    for line in hlo.splitlines():
        head = re.match(r"^(ENTRY\s+)?%?([\w.\-]+)\s.*\{\s*$", line)
        if head:
            name = head.group(2)
            entry = name if head.group(1) else entry
            per[name] = []
            continue
        match = _OPCODE.match(line)
        if match and name is not None and match.group(3) not in _NOT_LAUNCHED:
            op_name = re.search(r'op_name="([^"]*)"', line)
            per[name].append({"name": match.group(1), "opcode": match.group(3), "shape": match.group(2),
                              "op_name": op_name.group(1) if op_name else ""})
    loops = sorted((b for b in bodies if b in per and b not in inner), key=lambda b: -len(per[b]))
    return per, entry, (loops[0] if loops else None)


def launches(hlo: str) -> dict:
    """What an optimised program launches, read from its HLO text: the instructions that run
    as a kernel of their own (a fusion, a GEMM custom call, a copy, ...; on a CPU a loop nest
    or library call) in the entry computation and in the largest loop body or branch, which
    in the step program is one update (one iteration of the scan of U). Computations that are a fusion's
    body, a reduction's or sort's operator or a loop's condition are not counted: they run
    inside another instruction. A ``lax.cond`` branch counts as a loop body here: with U = 1
    the update is the learning branch. Approximate (nested loops, e.g. the PRNG's, count once)."""
    per, entry, body = launched(hlo)
    by_opcode = collections.Counter(i["opcode"] for i in per.get(body, []))
    return {"entry": len(per.get(entry, [])), "largest_loop_body": sum(by_opcode.values()),
            "largest_loop_body_by_opcode": dict(by_opcode.most_common())}


def body_kernels(hlo: str) -> dict:
    """The largest loop body's kernels (one update) by kind, the kind being the kernel's name
    less its number (XLA names a fusion by its root: ``loop_add_fusion``, ``gemm_fusion_dot``,
    ``wrapped_transpose``), and how many of them are a single scalar addition in the loop's own
    code (``while/body/...add`` producing ``f32[]``: a running sum carried by the loop)."""
    per, _, body = launched(hlo)
    kernels = per.get(body, [])
    kinds = collections.Counter(re.sub(r"[.\d]+$", "", k["name"]) for k in kernels)
    scalar_sums = sum(1 for k in kernels if k["shape"] == "f32[]" and k["op_name"].endswith("while/body/eval_jaxpr/add"))
    return {"kernels": len(kernels), "by_kind": dict(kinds.most_common()), "scalar_sums": scalar_sums}


def read_trace(folder: Path) -> list[dict]:
    """The events of the one profile that ``jax.profiler.trace(folder, create_perfetto_trace=True)``
    wrote under ``folder`` (its Chrome-trace JSON: ``traceEvents``)."""
    (path,) = Path(folder).glob("plugins/profile/*/perfetto_trace.json.gz")
    with gzip.open(path, "rb") as fp:
        return json.load(fp)["traceEvents"]


KERNEL_CLASSES = (  # (class, name fragments), first match wins; the rest is "other"
    ("matmul", ("gemm", "xmma", "cublas", "cutlass", "dot")),
    ("copy", ("memcpy", "memset", "copy")),
    ("reduction", ("reduce",)),
    ("gather/scatter", ("gather", "scatter", "dynamic_update_slice", "dynamic_slice")),
    ("solver", ("potrf", "trsm", "getrf", "cholesky")),
    ("elementwise", ("loop_", "input_", "fusion")),
)


def kernel_class(name: str) -> str:
    """A kernel's kind from its name (XLA's fusion names say their root op: ``loop_add_fusion``,
    ``input_reduce_fusion``, ``gemm_fusion_dot``; cuBLAS and cuSOLVER kernels say theirs)."""
    low = name.lower()
    return next((kind for kind, parts in KERNEL_CLASSES if any(p in low for p in parts)), "other")


def kernel_table(events: list[dict], updates: int, top: int = 12) -> dict:
    """Per update, from a profile's events: the device's busy microseconds (the kernels'
    durations summed), the kernels run, and the ``top`` kernels by time. On a GPU the kernels
    are the complete ("X") events on the device process's stream lines; where there is no
    device process (a CPU), XLA's own events on the host's runtime threads stand in for them
    (there they run on several threads at once, so the busy time can exceed the wall time)."""
    names = {(e["pid"], e.get("tid")): e["args"]["name"] for e in events
             if e.get("ph") == "M" and e.get("name") in ("process_name", "thread_name")}
    process = {pid: name for (pid, tid), name in names.items() if tid is None}
    devices = {pid for pid, name in process.items() if name.startswith("/device:")}
    if devices:
        streams = {key for key, name in names.items() if key[0] in devices and name.startswith("Stream")}
        keep = (lambda e: (e["pid"], e.get("tid")) in streams) if streams else (lambda e: e["pid"] in devices)
    else:
        runtime = {key for key, name in names.items() if key[1] is not None and name.startswith("tf_XLA")}
        keep = lambda e: ((e["pid"], e.get("tid")) in runtime and "::" not in e["name"]  # noqa: E731
                          and not e["name"].startswith("end:"))
    total, count, details = collections.Counter(), collections.Counter(), {}
    for e in events:
        if e.get("ph") == "X" and keep(e):
            total[e["name"]] += float(e.get("dur", 0.0))
            count[e["name"]] += 1
            # What the profiler says of a kernel (its HLO op, the JAX name stack, ...), kept
            # from its first event: a fusion's name alone does not say which code it runs.
            details.setdefault(e["name"], {k: str(v)[:300] for k, v in (e.get("args") or {}).items()})
    busy = sum(total.values())
    by_class: dict = {}
    for name, us in total.items():
        row = by_class.setdefault(kernel_class(name), {"us_per_update": 0.0, "per_update": 0.0})
        row["us_per_update"] += us / updates
        row["per_update"] += count[name] / updates
    for row in by_class.values():
        row["share"] = row["us_per_update"] * updates / busy if busy else 0.0
    return {"device_lines": sorted({names[k] for k in names if k[0] in devices and k[1] is not None}),
            "busy_us_per_update": busy / updates, "kernels_per_update": sum(count.values()) / updates,
            "by_class": dict(sorted(by_class.items(), key=lambda kv: -kv[1]["us_per_update"])),
            "top": [{"name": name, "per_update": count[name] / updates, "us_per_update": us / updates,
                     "share": us / busy if busy else 0.0, **({"args": details[name]} if details[name] else {})}
                    for name, us in total.most_common(top)]}


def profile(call, updates_per_call: int, calls: int = 2, top: int = 40) -> dict:
    """``call`` (compiled and run once first) ``calls`` times under the JAX profiler: the wall
    microseconds per update beside the trace's kernel table, and the share of the wall the
    device was busy (well under 1: launches and host syncs, not kernels, set the pace)."""
    call()
    with tempfile.TemporaryDirectory() as folder:
        with jax.profiler.trace(folder, create_perfetto_trace=True):
            start = time.perf_counter()
            for _ in range(calls):
                np.asarray(call())
            wall = time.perf_counter() - start
        table = kernel_table(read_trace(folder), calls * updates_per_call, top)
    wall_us = 1e6 * wall / (calls * updates_per_call)
    return {"wall_us_per_update": wall_us, "busy_share": table["busy_us_per_update"] / wall_us, **table}
