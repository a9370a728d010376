"""Run outputs: ``metrics.jsonl`` (one JSON object per log point), TensorBoard, progress."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np


def to_json_value(value):
    """Scalars stay scalars; a per-seed vector becomes a list; NaN becomes null."""
    arr = np.asarray(value)
    if arr.ndim == 0:
        x = arr.item()
        return None if isinstance(x, float) and not math.isfinite(x) else x
    return [to_json_value(v) for v in arr]


class MetricsLogger:
    def __init__(self, out_dir: Path, total_steps: int, seeds: int, progress: bool, append: bool = False):
        self.path = Path(out_dir) / "metrics.jsonl"
        self.seeds = seeds
        self.total_steps = total_steps
        self._file = open(self.path, "a" if append else "w")
        self._tb = None
        try:
            from tensorboardX import SummaryWriter

            self._tb = SummaryWriter(str(Path(out_dir) / "tb"))
        except ImportError:  # TensorBoard output is optional; metrics.jsonl is the record
            pass
        self._progress = None
        self._start = time.time()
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

    def log(self, record: dict) -> None:
        if self.seeds == 1:  # one seed: plain scalars, not one-element lists
            record = {k: np.asarray(v).reshape(-1)[0] if np.size(v) == 1 else v for k, v in record.items()}
        record = {k: to_json_value(v) for k, v in record.items()}
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()
        step = int(record["env_steps"])
        if self._tb is not None:
            for key, value in record.items():
                values = value if isinstance(value, list) else [value]
                finite = [v for v in values if isinstance(v, (int, float)) and v is not None]
                if key != "env_steps" and finite:
                    self._tb.add_scalar(key, float(np.mean(finite)), step)
        ret = record.get("eval/return")
        ret_text = "-" if ret is None else f"{np.mean(ret):.1f}"
        sps = f"{record.get('time/sps', 0):,.0f}"
        if self._progress is not None:
            self._progress.update(self._task, completed=step, sps=sps, ret=ret_text)
        else:
            elapsed = time.time() - self._start
            print(f"[{elapsed:7.1f}s] env_steps={step:,} sps={sps} eval/return={ret_text}",
                  flush=True)

    def close(self) -> None:
        if self._progress is not None:
            self._progress.stop()
        if self._tb is not None:
            self._tb.close()
        self._file.close()


def read_metrics(path) -> list[dict]:
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def truncate_metrics(path, env_steps: int) -> None:
    """Drops log points after ``env_steps`` (written after the checkpoint a resume starts from)."""
    path = Path(path)
    if not path.exists():
        return
    keep = [line for line in path.read_text().splitlines()
            if line.strip() and json.loads(line)["env_steps"] <= env_steps]
    tmp = path.with_suffix(".jsonl.tmp")
    tmp.write_text("".join(line + "\n" for line in keep))
    tmp.replace(path)
