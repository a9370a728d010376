"""The extension points: a rule and a backend, each defined in this file alone, registered in
one line, and trained through the CLI."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import merged

from dea_mjx import aggregation as agg
from dea_mjx.backends import BACKENDS, Backend, register as register_backend
from dea_mjx.drivers.host import HostDriver
from dea_mjx.rules import RULES, Rule, register as register_rule
from dea_mjx.run import main
from envs.tasks import TASK_SOURCES
from envs.types import EnvStep, Task

SMALL = ["parallel_envs=2", "total_steps=160", "warmup_steps=64", "batch_size=16", "hidden_sizes=[16]",
         "log_every=32", "eval_every=160", "eval_episodes=2", "progress=false"]


class MeanMinusHalfSpread(Rule):
    """A toy rule: both references m − δ/2 (for N = 2 that is the min: SAC's)."""

    name = "toy-mean"

    def target_reference(self, cfg, q_next, state, key):
        return agg.dea(q_next, -0.5)

    def actor_reference(self, cfg, q, state):
        return agg.dea(q, -0.5)

    def metrics(self, state):
        return {"toy/rule": jnp.ones(())}


@pytest.fixture
def toy_rule():
    register_rule(MeanMinusHalfSpread())
    yield
    RULES.pop("toy-mean")


def test_a_rule_defined_here_trains_through_the_cli(toy_rule, tmp_path, capsys):
    import json

    assert main(["env=cartpole-balance", "algo=toy-mean", *SMALL, f"out_dir={tmp_path}"]) == 0
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert rows[-1]["toy/rule"] == 1.0 and np.isfinite(rows[-1]["critic/loss"])
    assert "kappa/bar" not in rows[-1]
    assert "algo=toy-mean" not in capsys.readouterr().err  # no complaint about a missing preset


class LineEnv:
    """A toy vector env in NumPy: a point on a line, pushed by the action, rewarded for
    staying near 0; episodes end at the time limit."""

    def __init__(self, task, seeds, episode_length=None, action_repeat=None):
        self.num_envs, self.episode_length = len(seeds), episode_length or task.episode_length
        self.obs_size, self.action_size = 1, 1
        self.rng = [np.random.default_rng(s) for s in seeds]
        self.x, self.t = np.zeros(self.num_envs), np.zeros(self.num_envs, int)

    def reset(self, seeds=None):
        if seeds is not None:
            self.rng = [np.random.default_rng(s) for s in seeds]
        self.x = np.array([r.uniform(-1, 1) for r in self.rng])
        self.t[:] = 0
        return self.x[:, None].astype(np.float32)

    def step(self, action):
        next_x = self.x + 0.1 * np.clip(np.asarray(action)[:, 0], -1, 1)
        self.t += 1
        truncated = self.t >= self.episode_length
        reward = -(next_x ** 2)
        obs = next_x.copy()
        for i in np.flatnonzero(truncated):
            obs[i], self.t[i] = self.rng[i].uniform(-1, 1), 0
        self.x = obs
        return EnvStep(obs[:, None].astype(np.float32), next_x[:, None].astype(np.float32),
                       reward.astype(np.float32), np.zeros(self.num_envs, bool), truncated)

    def get_state(self):
        return {"x": self.x.copy(), "t": self.t.copy(), "rng": [r.bit_generator.state for r in self.rng]}

    def set_state(self, state):
        self.x, self.t = state["x"].copy(), state["t"].copy()
        for r, s in zip(self.rng, state["rng"]):
            r.bit_generator.state = s

    def close(self):
        pass


class LineDriver(HostDriver):
    """The host driver's loop over envs of this file's own kind."""

    @staticmethod
    def make_env(task, seeds, workers, **lengths):
        return LineEnv(task, seeds, **lengths)


LINE = Task("toy-line", ("toy",), 1, 1, "this test file", episode_length=20)


@pytest.fixture
def toy_backend():
    backend = register_backend(Backend("toy", LineDriver, tasks=lambda name: LINE if name == LINE.name else None))
    yield
    BACKENDS.pop("toy")
    TASK_SOURCES.remove(backend.tasks)


def test_a_backend_defined_here_trains_and_resumes_through_the_cli(toy_backend, tmp_path):
    import json

    args = ["env=toy-line", "algo=sac", *SMALL[1:], "parallel_envs=2", "checkpoint_every=64"]
    assert main([*args, f"out_dir={tmp_path}"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["backend"] == "toy" and summary["env_steps"] == 160
    assert main(["total_steps=224", "resume=true", f"out_dir={tmp_path}"]) == 0  # its own checkpoints
    assert json.loads((tmp_path / "summary.json").read_text())["env_steps"] == 224
    assert main(merged(args, ["env_workers=2", f"out_dir={tmp_path / 'w'}"])) == 2  # its envs are no processes
