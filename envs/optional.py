"""Imports without the optional integrations a library probes for and this project never uses.

Playground (its PyTorch wrapper for rsl_rl) and tensorboardX (to accept PyTorch tensors, and
for Comet and s3:// folders) import these at their own import when they are installed. Where
PyTorch is installed, as on many GPU machines, that alone costs seconds of every run's start.
"""

from __future__ import annotations

import contextlib
import sys

UNUSED = ("torch", "tensordict", "rsl_rl", "comet_ml", "boto3")


@contextlib.contextmanager
def without_unused_integrations():
    """Within the block, ``import torch`` (and the others of ``UNUSED``) fails at once, as for
    a package that is not installed; one imported before is left alone, and after the block
    each is importable again."""
    hidden = [name for name in UNUSED if name not in sys.modules]
    for name in hidden:
        sys.modules[name] = None  # the import system's mark for "not importable"
    try:
        yield
    finally:
        for name in hidden:
            if sys.modules.get(name, False) is None:
                del sys.modules[name]


def playground_registry():
    """MuJoCo Playground's task registry, imported without the integrations of ``UNUSED``."""
    with without_unused_integrations():
        from mujoco_playground import registry
    return registry
