"""Timing on a shared, noisy machine: one call's seconds, medians, repeats taken in turn."""

from __future__ import annotations

import os
import platform
import statistics
import time

import jax

from dea_mjx.io import host_description


def device_info() -> dict:
    dev = jax.devices()[0]
    return {"platform": dev.platform, "device": getattr(dev, "device_kind", str(dev)),
            "jax": jax.__version__, "host": platform.machine(), "devices": jax.device_count(),
            **host_description(),
            "xla_flags": os.environ.get("XLA_FLAGS", "")}  # e.g. an autotuning level under test


def peak_bytes() -> int | None:
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use")


def seconds(fn) -> float:
    """Wall seconds of one call, until its outputs are ready."""
    start = time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - start


def timed(fn, repeats: int):
    """(first call seconds incl. compile, [steady-state seconds per call])."""
    first = seconds(fn)
    return first, [seconds(fn) for _ in range(repeats)]


def with_rates(row: dict, first: float, times: list[float], updates_per_call: int) -> dict:
    """The row with compile seconds and median updates/s from a caller's timings."""
    med = statistics.median(times)
    row = dict(row)
    row = {**row, "compile_s": first - med + row.pop("compile_ahead_s", 0.0), "chunk_s": med,
           "updates_per_s_per_seed": updates_per_call / med,
           "updates_per_s_total": row["seeds"] * updates_per_call / med}
    if "gbytes_per_update" in row:  # the device-memory traffic this rate implies (all seeds)
        row["gbytes_per_s"] = row["gbytes_per_update"] * updates_per_call / med
    return row


def interleaved(calls: list, repeats: int) -> list[tuple[float, list[float]]]:
    """(first call seconds, [steady-state seconds]) per call, the repeats taken in turn
    (A, B, C, A, B, C, ...) so that a noisy neighbour slows every row alike."""
    firsts = [seconds(fn) for fn in calls]
    times = [[] for _ in calls]
    for _ in range(repeats):
        for fn, out in zip(calls, times):
            out.append(seconds(fn))
    return list(zip(firsts, times))
