"""The CLI: ``python -m dea_mjx.run [key=value ...]`` (``--help`` lists keys, presets, tasks).

With no arguments it runs the embedded default: a short DEA run on ``cartpole-balance``
(MJX, 2 envs) that finishes in minutes on a CPU and prints its evaluation return.
"""

from __future__ import annotations

import sys

from dea_mjx.config import ConfigError, help_text, load_config


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help", "help") for a in argv):
        print(help_text())
        return 0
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
    ret = summary.get("eval_return")
    print(f"done: {summary['env_steps']:,} env steps per seed in {summary['wall_s']:.0f} s; "
          f"final eval return {ret}; outputs in {summary['out_dir']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
