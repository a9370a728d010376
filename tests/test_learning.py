"""Learning test: DEA solves InvertedPendulum-v5 (host backend) within a CPU budget of minutes."""

import numpy as np
import pytest

from dea_mjx.config import load_config
from dea_mjx.logger import read_metrics
from dea_mjx.runner import train


@pytest.mark.slow
def test_dea_reaches_near_maximal_return_on_inverted_pendulum(tmp_path):
    # Seen on a 2-core CPU: eval return 1000 (the maximum) from 10k env steps on, ~2 minutes.
    cfg = load_config(["env=InvertedPendulum-v5", "parallel_envs=1", "total_steps=12000",
                       "warmup_steps=1000", "eval_every=2000", "log_every=2000", "eval_episodes=3",
                       "progress=false", f"out_dir={tmp_path}"])
    train(cfg)
    rows = read_metrics(tmp_path / "metrics.jsonl")
    returns = [r["eval/return"] for r in rows if r.get("eval/return") is not None]
    assert max(returns) >= 900, returns
    kappa_bar = [r["kappa/bar"] for r in rows if "kappa/bar" in r]
    assert np.all(np.isfinite(kappa_bar)) and kappa_bar[-1] != pytest.approx(-0.8)
