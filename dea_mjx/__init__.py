"""Directional Ensemble Aggregation (DEA) for continuous control, in JAX.

``python -m dea_mjx.run [key=value ...]`` trains; ``dea_mjx.load_policy(RUN_DIR)`` gives back a
run's policy as a function; ``python -m dea_mjx.play RUN_DIR`` rolls it out, prints its returns
and writes a video.
"""

from dea_mjx import xla_options

xla_options.apply()  # before any JAX backend starts: XLA reads its options once (xla_options.py)

__all__ = ["load_policy"]


def load_policy(run_dir, checkpoint=None, seed_index: int = 0):
    """A run's trained policy (``dea_mjx.runs.load_policy``; imported at first call, so that
    importing the package stays as light as its modules)."""
    from dea_mjx.runs import load_policy as load

    return load(run_dir, checkpoint, seed_index)
