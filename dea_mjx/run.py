"""The CLI: ``python -m dea_mjx.run [key=value ...]`` (``--help`` lists keys, presets, tasks).

With no arguments it runs the embedded default: a short DEA run on ``cartpole-balance``
(MJX, 2 envs) that finishes in minutes on a CPU and prints its evaluation return.
"""

from __future__ import annotations

import sys

import numpy as np

from dea_mjx.config import ConfigError, help_text, load_config
from envs import quiet_upstream

def describe_return(value) -> str:
    """The final evaluation as a number (mean over seeds, with the spread when several)."""
    if value is None:
        return "no evaluation (the run ended inside warm-up)"
    arr = np.atleast_1d(np.asarray(value, float))
    text = f"{arr.mean():.1f}" + (f" (seeds {arr.min():.1f}..{arr.max():.1f})" if arr.size > 1 else "")
    return text


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help", "help") for a in argv):
        print(help_text())
        return 0
    quiet_upstream()
    try:
        cfg = load_config(argv)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    from dea_mjx.parallel import maybe_initialize_distributed
    from dea_mjx.reliability import DivergenceError, StopRequested
    from dea_mjx.runner import train

    try:
        maybe_initialize_distributed()
        summary = train(cfg)
    except ConfigError as err:  # found once the task is known: preflight, resume checks
        print(f"error: {err}", file=sys.stderr)
        return 2
    except DivergenceError as err:
        print(f"error: {err}", file=sys.stderr)
        return 3
    except StopRequested as err:
        print(str(err), file=sys.stderr)
        return 130
    except OSError as err:  # a full disk or a folder gone mid-run: the last checkpoint stays
        print(f"error: cannot write {err.filename or 'the run outputs'}: {err.strerror or err}",
              file=sys.stderr)
        return 2
    scale = scale_note(cfg)
    print(f"done: {summary['env_steps']:,} env steps per seed in {summary['wall_s']:.0f} s; "
          f"final eval return {describe_return(summary.get('eval_return'))}{scale}; "
          f"outputs in {summary['out_dir']}")
    return 0


def scale_note(cfg) -> str:
    """A word on what a return means where the scale is known: dm_control rewards lie in
    [0, 1] per step, so an episode earns at most its length."""
    from envs import get_task

    task = get_task(cfg.env)
    if task.dm_control is None:
        return ""
    return f" (dm_control: at most {cfg.episode_length or task.episode_length} per episode)"


if __name__ == "__main__":
    sys.exit(main())
