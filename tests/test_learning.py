"""Learning test: DEA solves InvertedPendulum-v5 (host backend) within a CPU budget of minutes."""

import numpy as np
import pytest

from dea_mjx.config import load_config
from dea_mjx.logger import read_metrics
from dea_mjx.runner import train


@pytest.mark.slow
def test_dea_reaches_near_maximal_return_on_inverted_pendulum(tmp_path):
    # Three vmapped seeds, so the test does not rest on one lucky seed. One seed at 12k steps
    # reached 1000 on seed 0 only (seeds 1 and 2 got 225 and 190; alone they reached 1000 at
    # 16k and 22k steps). Seen on a 2-core CPU with these settings (~7 minutes): seeds 0-2 all
    # at 1000 from 16k steps on, seeds 3-5 from 18k. A broken learner stays at 100-300 on
    # every seed; asking two seeds of three for the maximum leaves room for one slow seed.
    cfg = load_config(["env=InvertedPendulum-v5", "parallel_envs=1", "seeds=3", "total_steps=24000",
                       "warmup_steps=1000", "eval_every=2000", "log_every=2000", "eval_episodes=3",
                       "progress=false", f"out_dir={tmp_path}"])
    train(cfg)
    rows = read_metrics(tmp_path / "metrics.jsonl")
    returns = np.array([r["eval/return"] for r in rows if r.get("eval/return") is not None])
    assert returns.shape[1] == 3, returns.shape  # evaluations × seeds
    best = returns.max(axis=0)
    assert np.sum(best >= 900) >= 2, returns.tolist()
    kappa_bar = np.array([r["kappa/bar"] for r in rows if "kappa/bar" in r])
    assert np.all(np.isfinite(kappa_bar)) and not np.allclose(kappa_bar[-1], -0.8)
