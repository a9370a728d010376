"""Run outputs: ``metrics.jsonl`` (one JSON object per log point), TensorBoard, progress."""

from __future__ import annotations

import contextlib
import json
import math
import sys
import threading
import time
from pathlib import Path
from typing import Iterator

import numpy as np

from dea_mjx.io import read_jsonl, write_atomic


def summary_writer_class():
    """tensorboardX's ``SummaryWriter``, imported without the integrations it probes for."""
    from envs.optional import without_unused_integrations

    with without_unused_integrations():
        from tensorboardX import SummaryWriter
    return SummaryWriter


def to_json_value(value):
    """Scalars stay scalars; a per-seed vector becomes a list; NaN becomes null."""
    arr = np.asarray(value)
    if arr.ndim == 0:
        x = arr.item()
        return None if isinstance(x, float) and not math.isfinite(x) else x
    return [to_json_value(v) for v in arr]


class MetricsLogger:
    """``metrics.jsonl`` + TensorBoard, and what a person watching sees: a progress bar on a
    terminal; elsewhere (a log file, a pipe) one line per log point with steps, rate, ETA and
    the last evaluation, and a line on what is going on when nothing printed for ``quiet_s``
    (compiling takes minutes on a GPU)."""

    def __init__(self, out_dir: Path, total_steps: int, seeds: int, progress: bool,
                 append: bool = False, quiet_s: float = 20.0):
        self.path = Path(out_dir) / "metrics.jsonl"
        self.seeds = seeds
        self.total_steps = total_steps
        self._file = open(self.path, "a" if append else "w")
        self._tb = None
        try:
            self._tb = summary_writer_class()(str(Path(out_dir) / "tb"))
        except ImportError:  # TensorBoard output is optional; metrics.jsonl is the record
            pass
        self._progress = None
        self._start = time.time()
        self._first_step = None  # (time, env_steps) of the first log point: the ETA's base
        self._last_eval = "-"
        self.what = "starting"  # the status (``status``)
        if progress and sys.stderr.isatty():
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

            self._progress = Progress(
                TextColumn("[bold]{task.description}"), BarColumn(),
                TextColumn("{task.completed:,.0f}/{task.total:,.0f} steps"),
                TextColumn("{task.fields[sps]} sps"), TextColumn("eval {task.fields[ret]}"),
                TimeRemainingColumn(), transient=False,
            )
            self._progress.start()
            self._task = self._progress.add_task("training", total=total_steps, sps="-", ret="-")
        self._lines = progress and self._progress is None  # a log file or a pipe
        self._heartbeat = _Heartbeat(self.say, quiet_s) if self._lines else None

    def say(self, line: str) -> None:
        """A line for the person running this (stderr, above any progress bar)."""
        if self._progress is not None:
            self._progress.console.print(line, markup=False, highlight=False)
        else:
            print(line, file=sys.stderr, flush=True)
        if self._heartbeat is not None:
            self._heartbeat.touch()

    def status(self, what: str) -> None:
        """What the run is doing now, said by the heartbeat when it takes long."""
        self.what = what
        if self._heartbeat is not None:
            self._heartbeat.what = what
        if self._progress is not None:
            self._progress.update(self._task, description=what.split(" (")[0])

    @contextlib.contextmanager
    def doing(self, what: str) -> Iterator[None]:
        """``what`` as the status while the block runs, then the status it replaced."""
        before = self.what
        self.status(what)
        try:
            yield
        finally:
            self.status(before)

    def log(self, record: dict) -> None:
        if self.seeds == 1:  # one seed: plain scalars, not one-element lists
            record = {k: np.asarray(v).reshape(-1)[0] if np.size(v) == 1 else v for k, v in record.items()}
        record = {k: to_json_value(v) for k, v in record.items()}
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()
        step = int(record["env_steps"])
        if self._tb is not None:
            for name, value in record.items():
                values = value if isinstance(value, list) else [value]
                finite = [v for v in values if isinstance(v, (int, float)) and v is not None]
                if name != "env_steps" and finite:
                    self._tb.add_scalar(name, float(np.mean(finite)), step)
        ret = record.get("eval/return")
        if ret is not None:
            values = [v for v in (ret if isinstance(ret, list) else [ret]) if v is not None]
            self._last_eval = f"{np.mean(values):.1f}" if values else "-"
        sps = f"{record.get('time/sps', 0):,.0f}"
        if self._progress is not None:
            self._progress.update(self._task, completed=step, sps=sps, ret=self._last_eval)
        elif self._lines:
            self.say(self.progress_line(step, record.get("time/sps", 0.0),
                                        bool(record.get("time/learning", True))))

    def progress_line(self, step: int, sps: float, learning: bool = True) -> str:
        """``[elapsed] steps/total (pct) sps ETA eval`` — the ETA from the rate since the first
        log point, so compilation does not inflate it, and since the last point of the warm-up,
        whose random steps without updates run many times faster than learning does."""
        now = time.time()
        if self._first_step is None or not learning:
            self._first_step = (now, step)
        if learning:
            t_first, s_first = self._first_step
            rate = (step - s_first) / (now - t_first) if step > s_first and now > t_first else sps
            eta = _clock(max(self.total_steps - step, 0) / rate) if rate > 0 else "?"
        else:
            eta = "? (warm-up)"
        pct = 100.0 * step / max(self.total_steps, 1)
        return (f"[{_clock(now - self._start)}] {step:,}/{self.total_steps:,} ({pct:.0f}%) "
                f"{sps:,.0f} sps ETA {eta} eval {self._last_eval}")

    def close(self) -> None:
        if self._heartbeat is not None:
            self._heartbeat.stop()
        if self._progress is not None:
            self._progress.stop()
        if self._tb is not None:
            self._tb.close()
        self._file.close()


def _clock(seconds: float) -> str:
    seconds = int(max(seconds, 0))
    h, rem = divmod(seconds, 3600)
    return f"{h}:{rem // 60:02d}:{rem % 60:02d}" if h else f"{rem // 60}:{rem % 60:02d}"


class _Heartbeat:
    """Says ``still <what>`` when nothing was said for ``quiet_s`` seconds, then waits twice as
    long before it speaks again (a long chunk is not a flood of lines)."""

    def __init__(self, say, quiet_s: float):
        self.what, self._say, self._base = "starting", say, quiet_s
        self._quiet = quiet_s
        self._last = self._began = time.time()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def touch(self) -> None:
        self._last, self._quiet = time.time(), self._base

    def _run(self) -> None:
        while not self._stop.wait(min(1.0, self._base / 2)):
            if time.time() - self._last >= self._quiet:
                quiet = self._quiet * 2
                self._say(f"[{_clock(time.time() - self._began)}] still {self.what} ...")
                self._last, self._quiet = time.time(), quiet

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)


def read_metrics(path) -> list[dict]:
    """A run's ``metrics.jsonl`` rows."""
    return read_jsonl(path)


def truncate_metrics(path, env_steps: int) -> None:
    """Drops log points after ``env_steps`` (written after the checkpoint a resume starts from)."""
    path = Path(path)
    if not path.exists():
        return
    keep = [line for line in path.read_text().splitlines()
            if line.strip() and json.loads(line)["env_steps"] <= env_steps]
    write_atomic(path, "".join(line + "\n" for line in keep))
