"""The run schema: one frozen dataclass, parsed once at the edge, validated, never mutated.

Sources, later ones winning: the defaults below < ``configs/env/<env>.yaml`` <
``configs/regime/<regime>.yaml`` < ``configs/algo/<algo>.yaml`` < ``key=value`` overrides.
OmegaConf merges them (it type-checks each value against the dataclass and reads YAML);
we turn its errors, and our own range checks, into one-line :class:`ConfigError` messages.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, fields
from pathlib import Path

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from dea_mjx.aggregation import RULES

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


class ConfigError(ValueError):
    """Bad user input: the message names the bad value and what is allowed."""


@dataclass(frozen=True)
class Config:
    # What to train.
    env: str = "cartpole-balance"
    backend: str = ""  # "" = the task's default backend ("mjx" where it exists)
    algo: str = "dea"  # dea | redq | sac: the aggregation rule (paper Table 1)
    regime: str = ""  # "" | interactive | sample_efficient | massive (configs/regime/)
    # Scale.
    parallel_envs: int = 2  # envs per seed
    seeds: int = 1  # independent seeds trained together (vmapped)
    seed: int = 0  # seed i of a run uses seed + i
    total_steps: int = 20_000  # env steps per seed
    warmup_steps: int = 5_000  # uniform-random env steps per seed before learning
    updates_per_step: int = 1  # gradient updates per vector env step (paper's UTD at 1 env)
    batch_size: int = 256
    buffer_size: int = 1_000_000  # transitions per seed
    # The learner (see dea_mjx/learner.py).
    ensemble_size: int = 2
    hidden_sizes: tuple[int, ...] = (256, 256)
    critic_layer_norm: bool = False
    gamma: float = 0.99
    tau: float = 0.005
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    alpha_lr: float = 3e-4
    kappa_lr: float = 3e-4
    alpha_init: float = 1.0
    target_entropy: float | None = None  # None = −|A|
    kappa_bar_init: float = -0.8
    kappa_init: float = 0.0
    learn_kappa: bool = True
    kappa_critics: str = "updated"  # updated | pre_update (see learner docstring)
    policy_delay: int = 1
    redq_subset_size: int = 2
    normalize_obs: bool = False
    reward_scale: float = 1.0  # rewards are multiplied by this before they enter the replay
    # Task overrides (0 = the task's own).
    episode_length: int = 0
    action_repeat: int = 0
    # Evaluation, logging, outputs.
    eval_every: int = 10_000  # env steps per seed; 0 = only at the end
    eval_episodes: int = 5
    log_every: int = 2_000  # env steps per seed between log points
    out_dir: str = ""  # "" = runs/<env>-<algo>-<time>
    progress: bool = True
    # Reliability.
    checkpoint_every: int = 0  # env steps per seed; 0 = only at the end
    keep: int = 2
    resume: bool = False
    # Devices (strategy "seeds" shards the seed axis over devices).
    devices: int = 0  # 0 = all local devices
    device_strategy: str = "seeds"

    @property
    def rule(self) -> str:
        return self.algo

    @property
    def vector_steps(self) -> int:
        """Vector env steps per seed to cover ``total_steps``."""
        return -(-self.total_steps // self.parallel_envs)

    @property
    def warmup_vector_steps(self) -> int:
        return -(-self.warmup_steps // self.parallel_envs)

    @property
    def replay_ratio(self) -> float:
        """Gradient samples per collected transition: updates × batch / transitions."""
        return self.updates_per_step * self.batch_size / self.parallel_envs

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


KEYS = tuple(f.name for f in fields(Config))
ALGOS = RULES
REGIMES = ("interactive", "sample_efficient", "massive")


def _one_line(err: Exception) -> str:
    return str(err).strip().splitlines()[0]


def _parse_overrides(args: list[str]) -> dict:
    out = {}
    for arg in args:
        if "=" not in arg:
            raise ConfigError(f"bad argument {arg!r}: expected key=value (see --help for keys)")
        key, value = arg.split("=", 1)
        key = key.lstrip("+").strip()
        if key not in KEYS:
            hint = difflib.get_close_matches(key, KEYS, n=1)
            extra = f"; did you mean {hint[0]!r}?" if hint else "; see --help for the keys"
            raise ConfigError(f"unknown key {key!r}{extra}")
        out[key] = OmegaConf.from_dotlist([f"v={value}"])["v"] if value != "" else ""
    return out


def _load_preset(kind: str, name: str, choices: tuple[str, ...] | list[str]) -> dict:
    if name not in choices:
        raise ConfigError(f"unknown {kind} {name!r}; choose one of: {', '.join(choices)}")
    path = CONFIG_DIR / kind / f"{name}.yaml"
    if not path.exists():
        return {}
    data = OmegaConf.to_container(OmegaConf.load(path)) or {}
    unknown = set(data) - set(KEYS)
    if unknown:
        raise ConfigError(f"preset {path.name} has unknown keys: {', '.join(sorted(unknown))}")
    return data


def load_config(args: list[str] | None = None, base: dict | None = None) -> Config:
    """Parses ``key=value`` arguments (and an optional dict of values) into a checked Config."""
    from envs import TASKS

    overrides = {**(base or {}), **_parse_overrides(list(args or []))}
    env = overrides.get("env", Config.env)
    algo = overrides.get("algo", Config.algo)
    regime = overrides.get("regime", Config.regime)
    layers = [OmegaConf.structured(Config)]
    try:
        layers.append(_load_preset("env", str(env), list(TASKS)))
        if regime:
            layers.append(_load_preset("regime", str(regime), REGIMES))
        layers.append(_load_preset("algo", str(algo), ALGOS))
        for key, value in overrides.items():  # checked one by one, to name the bad key
            try:
                OmegaConf.merge(layers[0], {key: value})
            except OmegaConfBaseException as err:
                raise ConfigError(f"bad value for {key}: {_one_line(err)}") from None
        merged = OmegaConf.merge(*layers, overrides)
        cfg = Config(**{k: (tuple(v) if k == "hidden_sizes" else v)
                        for k, v in OmegaConf.to_container(merged).items()})
    except OmegaConfBaseException as err:
        raise ConfigError(_one_line(err)) from None
    validate(cfg)
    return cfg


def _require(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


def validate(cfg: Config) -> None:
    """Range and consistency checks; each failure names the value and what is allowed."""
    from envs import TaskError, get_task, resolve_backend

    try:
        resolve_backend(get_task(cfg.env), cfg.backend)
    except TaskError as err:
        raise ConfigError(str(err)) from None
    _require(cfg.algo in ALGOS, f"unknown algo {cfg.algo!r}; choose one of: {', '.join(ALGOS)}")
    for key in ("parallel_envs", "seeds", "total_steps", "updates_per_step", "batch_size",
                "buffer_size", "eval_episodes", "log_every", "keep", "policy_delay"):
        value = getattr(cfg, key)
        _require(value > 0, f"{key} must be a positive integer, got {value}")
    for key in ("warmup_steps", "eval_every", "checkpoint_every", "episode_length",
                "action_repeat", "devices"):
        value = getattr(cfg, key)
        _require(value >= 0, f"{key} must be >= 0, got {value}")
    _require(cfg.ensemble_size >= 2, f"ensemble_size must be >= 2, got {cfg.ensemble_size}")
    _require(cfg.batch_size <= cfg.buffer_size,
             f"batch_size={cfg.batch_size} is larger than buffer_size={cfg.buffer_size}")
    _require(cfg.buffer_size >= cfg.parallel_envs,
             f"buffer_size={cfg.buffer_size} must hold one vector step of parallel_envs={cfg.parallel_envs}")
    _require(cfg.algo != "redq" or 1 <= cfg.redq_subset_size <= cfg.ensemble_size,
             f"redq_subset_size must be in [1, ensemble_size={cfg.ensemble_size}], got {cfg.redq_subset_size}")
    for key in ("kappa_bar_init", "kappa_init"):
        value = getattr(cfg, key)
        _require(-1.0 < value < 1.0, f"{key} must lie in (-1, 1) (κ = tanh ρ), got {value}")
    _require(0.0 <= cfg.gamma < 1.0, f"gamma must lie in [0, 1), got {cfg.gamma}")
    _require(0.0 < cfg.tau <= 1.0, f"tau must lie in (0, 1], got {cfg.tau}")
    _require(math.isfinite(cfg.reward_scale) and cfg.reward_scale > 0,
             f"reward_scale must be a finite number > 0, got {cfg.reward_scale}")
    _require(cfg.alpha_init > 0, f"alpha_init must be > 0, got {cfg.alpha_init}")
    for key in ("actor_lr", "critic_lr", "alpha_lr", "kappa_lr"):
        value = getattr(cfg, key)
        _require(value >= 0, f"{key} must be >= 0, got {value}")
    _require(cfg.kappa_critics in ("updated", "pre_update"),
             f"kappa_critics must be 'updated' or 'pre_update', got {cfg.kappa_critics!r}")
    _require(len(cfg.hidden_sizes) > 0 and all(h > 0 for h in cfg.hidden_sizes),
             f"hidden_sizes must be a non-empty list of positive widths, got {list(cfg.hidden_sizes)}")
    _require(cfg.device_strategy in ("seeds", "data"),
             f"device_strategy must be 'seeds' or 'data', got {cfg.device_strategy!r}")


def help_text() -> str:
    from envs import TASKS

    lines = ["usage: python -m dea_mjx.run [key=value ...]", "", "keys (default):"]
    for f in fields(Config):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        lines.append(f"  {f.name:<20} {default!r}")
    lines += ["", "presets:",
              f"  algo=    {', '.join(ALGOS)}",
              f"  regime=  {', '.join(REGIMES)}",
              f"  env=     {', '.join(TASKS)}",
              "", "python -m envs prints the task table (backends, sizes, sources)."]
    return "\n".join(lines)
