"""Directional Ensemble Aggregation (DEA) for continuous control, in JAX.

``python -m dea_mjx.run [key=value ...]`` trains; ``load_policy(RUN_DIR)`` gives back a run's
policy; ``python -m dea_mjx.play RUN_DIR`` rolls it out, prints its returns and writes a video.
"""


def load_policy(run_dir, checkpoint=None, seed_index: int = 0):
    """A run's trained policy (``dea_mjx.policy.load_policy``), imported at first use."""
    from dea_mjx.policy import load_policy as load

    return load(run_dir, checkpoint, seed_index)
