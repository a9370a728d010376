"""The run schema: one frozen dataclass, parsed once at the edge, validated, never mutated.

Sources, later ones winning: the defaults below < ``configs/profile/<profile>.yaml`` <
``configs/regime/<regime>.yaml`` < ``configs/env/`` (the regime's settings for one suite of
tasks, then for one task) < ``configs/algo/<algo>.yaml`` (where it exists) < ``key=value``
overrides: a profile sets the learner's switches, a regime its sizes and step sizes, and a
regime's own value of a key wins over its profile's (massive: α's step size); a task's file
says where one task learns best with other sizes or step sizes under a regime.
OmegaConf merges them (it type-checks each value against the dataclass and reads YAML); we
turn its errors, and our own range checks, into one-line :class:`ConfigError` messages.
Each key's facts live beside it (``key(default, "meaning", ...)``): its one-line meaning
(``--help`` and the README read it here), its allowed values, whether a resume may change it
(``resumable``) and whether it enters a compiled program (``program``; the compilation
cache's key is made of those).

Two rules fill in what a command leaves out:

* **scale**: an mjx task asked for with ``parallel_envs`` ≥ ``MASSIVE_ENVS`` and no
  ``regime`` takes the massive preset's learning settings (``regime=massive``), so
  ``python -m dea_mjx.run env=ant parallel_envs=1024`` is a real run, not the CPU demo;
* **resume**: ``resume=true out_dir=RUN`` starts from ``RUN/config.yaml``; on the command
  line only the resumable keys may change (a longer ``total_steps``, cadences, progress).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, fields
from pathlib import Path

from typing import Callable

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from dea_mjx.backends import BACKENDS
from dea_mjx.backends import resolve as resolve_backend
from dea_mjx.networks import MATMUL_DTYPES
from dea_mjx.replay import REPLAYS
from dea_mjx.rules import RULES

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
MASSIVE_ENVS = 128  # Playground's SAC preset runs 128 envs; fewer is a CPU-sized run


class ConfigError(ValueError):
    """Bad user input: the message names the bad value and what is allowed."""


REGIMES = ("interactive", "sample_efficient", "massive")
PROFILES = ("none", "brax")
# Suites of tasks with settings of their own under a regime (configs/env/<suite>.yaml), each
# with the test of a task's membership on its backend; a task's own file is read over its suite's.
ENV_SUITES: dict[str, Callable[[object, str], bool]] = {
    "dm_control_suite": lambda task, backend: backend == "mjx" and task.playground_name is not None,
}


def key(default, meaning: str, *, choices: tuple | Callable[[], tuple] | None = None,
        resumable: bool = False, program: bool = True, switch: bool = False):
    """A schema field and its facts: the one-line meaning (``--help``), the allowed values
    (a tuple, or a function giving the names of a table that may grow), whether a resume may
    change it, whether it enters a compiled program (else the host loop alone reads it), and
    whether it is one of the switches where SAC implementations differ (what a profile sets)."""
    return dataclasses.field(default=default, metadata={
        "help": meaning, "choices": choices, "resumable": resumable, "program": program, "switch": switch})


def switch(ours: str, theirs: str, meaning: str):
    """A choice between our reading (the default) and another implementation's."""
    return key(ours, meaning, choices=(ours, theirs), switch=True)


def _names(table: dict) -> Callable[[], tuple]:
    return lambda: tuple(table)


@dataclass(frozen=True)
class Config:
    # What to train.
    env: str = key("cartpole-balance", "task name (python -m envs lists them)")
    backend: str = key("", "mjx | host; empty = the task's own default", choices=_names(BACKENDS))
    algo: str = key("dea", "aggregation rule: dea | redq | sac (paper Table 1)", choices=_names(RULES))
    regime: str = key("", "preset: interactive | sample_efficient | massive (configs/regime/)",
                      choices=REGIMES, program=False)
    profile: str = key("", "learner profile, the regime's own keys read over it: brax = Brax SAC's choices "
                           "for every switch below, none = the defaults (the paper's reading); empty = the "
                           "regime's (massive: brax) (configs/profile/)", choices=PROFILES, program=False)
    # Scale.
    parallel_envs: int = key(2, "envs per seed (mjx: one batched program; host: CPU MuJoCo envs)")
    seeds: int = key(1, "independent seeds trained together (vmapped)")
    seed: int = key(0, "seed i of the run uses seed + i", program=False)
    total_steps: int = key(20_000, "env steps per seed", resumable=True, program=False)
    warmup_steps: int = key(5_000, "env steps per seed before learning (see warmup_actions)", program=False)
    updates_per_step: int = key(1, "gradient updates per vector env step (the paper's UTD at 1 env)")
    batch_size: int = key(256, "minibatch size of each gradient update")
    update_unroll: int = key(1, "the U updates of a vector step run as a loop (1) or unrolled this many to "
                                "an iteration (>= U: straight-line code, no loop; the same updates, a "
                                "longer compile)")
    buffer_size: int = key(1_000_000, "replay rows per seed")
    replay: str = key("uniform", "replay kind (dea_mjx/replay.py)", choices=_names(REPLAYS))
    # The learner (see dea_mjx/learner.py).
    ensemble_size: int = key(2, "N, critics in the ensemble (>= 2)")
    hidden_sizes: tuple[int, ...] = key((256, 256), "MLP widths of actor and critics")
    critic_layer_norm: bool = key(False, "LayerNorm in each critic hidden layer")
    critic_members: str = key("auto", "how the N critics run: vmap (one batched matmul per layer, the "
                                      "first layer one matmul over all members' kernels) | batched (the "
                                      "inputs broadcast per member: no kernel transposes on a GPU) | loop "
                                      "(member by member) | auto (on a CPU loop with critic_layer_norm, else vmap; "
                                      "batched on an accelerator)",
                              choices=("auto", "vmap", "batched", "loop"))
    critic_kernel: str = key("xla", "how the critic passes run: xla | fused (the passes that need no gradient "
                                    "of the critics' parameters, the target, the rule's inputs and the actor's, "
                                    "as Pallas kernels, the activations on chip; two hidden layers, no LayerNorm; "
                                    "a GPU option, the same function up to float rounding) | fused_all (those "
                                    "and the critic step's own pass)",
                             choices=("xla", "fused", "fused_all"))
    adam_layout: str = key("auto", "how Adam steps the actor's and the critics' parameters: flat (one "
                                   "raveled vector per group: a few fused passes, but on every step a "
                                   "concatenation of the gradients) | leaves (leaf by leaf, no "
                                   "concatenation) | auto (leaves for vmapped seeds on an accelerator, "
                                   "else flat); the same arithmetic element by element",
                           choices=("auto", "flat", "leaves"))
    matmul_dtype: str = key("float32", "operands of the networks' matmuls: float32 | bfloat16 (float32 "
                                       "accumulation; changes the numerics, an accelerator option)",
                            choices=MATMUL_DTYPES)
    gamma: float = key(0.99, "discount")
    tau: float = key(0.005, "Polyak rate of the target critics")
    actor_lr: float = key(3e-4, "Adam step size of the actor")
    critic_lr: float = key(3e-4, "Adam step size of the critics")
    alpha_lr: float = key(3e-4, "Adam step size of log alpha")
    kappa_lr: float = key(3e-4, "Adam step size of rho-bar and rho (kappa = tanh rho)")
    alpha_init: float = key(1.0, "initial entropy weight alpha")
    target_entropy: float | None = key(None, "H_target of the alpha step; null = -target_entropy_scale * |A|")
    kappa_bar_init: float = key(-0.8, "DEA: initial kappa-bar (critic target), in (-1, 1)")
    kappa_init: float = key(0.0, "DEA: initial kappa (actor reference), in (-1, 1)")
    learn_kappa: bool = key(True, "DEA: learn kappa-bar and kappa (false = fixed aggregation)")
    kappa_critics: str = key("updated", "DEA: kappa steps see the critics updated | pre_update",
                             choices=("updated", "pre_update"))
    policy_delay: int = key(1, "actor and alpha step every k-th update (1 = Algorithm 1)")
    redq_subset_size: int = key(2, "REDQ: target critics in the random subset")
    normalize_obs: bool = key(False, "running mean/std observation normalisation")
    reward_scale: float = key(1.0, "rewards are multiplied by this before they enter the replay")
    # The switches where SAC implementations differ (profile=brax sets each to Brax SAC's choice;
    # the first value is ours, the paper's reading).
    target_entropy_scale: float = key(1.0, "H_target = -scale * |A| when target_entropy is null (Brax: 0.5)",
                                      switch=True)
    alpha_loss: str = switch("log_alpha", "alpha", "alpha step's loss: log_alpha (log a * gap, gradient gap) | "
                                                    "alpha (a * gap, gradient a * gap; Brax)")
    alpha_sample: str = switch("actor", "own", "log pi of the alpha step: the actor step's sample | own (a "
                                               "fresh sample; Brax)")
    layer_norm_at: str = switch("pre_activation", "post_activation", "critic LayerNorm: Dense -> LN -> ReLU "
                                "(pre_activation) | Dense -> ReLU -> LN (post_activation; Brax)")
    actor_critics: str = switch("updated", "pre_update", "the actor step reads the critics updated by this "
                                                         "update's critic step | pre_update (Brax)")
    critic_loss: str = switch("sum", "half_mean", "critic loss: sum over members of the batch mean (REDQ's) | "
                                                  "half_mean (1/2 of the mean over members and batch; Brax)")
    policy_std: str = switch("exp_clip", "softplus", "policy scale: exp(clip(log sigma, -20, 2)) | softplus "
                                                     "(softplus + 0.001; Brax)")
    kernel_init: str = switch("lecun_normal", "lecun_uniform", "initialiser of every Dense kernel: lecun_normal "
                                                               "(flax's) | lecun_uniform (Brax)")
    autoreset: str = switch("fresh", "first_state", "mjx: a finished env restarts from a fresh random reset | "
                                                    "first_state (its own first state again; Brax's wrappers)")
    truncation: str = switch("bootstrap", "mask", "a time-limit row: bootstrap from its true last observation | "
                                                  "mask (left out of the critic loss; Brax)")
    warmup_actions: str = switch("uniform", "policy", "warm-up actions: uniform random | policy (the untrained "
                                                      "policy's samples; Brax's prefill)")
    # Task overrides (0 = the task's own).
    episode_length: int = key(0, "agent steps per episode; 0 = the task's")
    action_repeat: int = key(0, "physics steps per agent step; 0 = the task's")
    env_workers: int = key(0, "host backend: processes stepping the training envs; 0 = this process",
                           resumable=True, program=False)
    eval_workers: int = key(0, "host backend: processes stepping the evaluation envs; 0 = this process",
                            resumable=True, program=False)
    # Evaluation, logging, outputs.
    eval_every: int = key(10_000, "env steps per seed between deterministic evaluations; 0 = at the end",
                          resumable=True, program=False)
    eval_episodes: int = key(5, "episodes per seed and evaluation")
    log_every: int = key(2_000, "env steps per seed between log points", resumable=True, program=False)
    out_dir: str = key("", "output folder; empty = runs/<env>-<algo>-<time>", resumable=True, program=False)
    progress: bool = key(True, "progress bar on a terminal, progress lines otherwise", resumable=True,
                         program=False)
    compile_cache: str = key("on", "persistent compilation cache: on | off | a folder", resumable=True,
                             program=False)
    # Reliability.
    checkpoint_every: int = key(0, "env steps per seed between checkpoints; 0 = at the end",
                                resumable=True, program=False)
    keep: int = key(2, "newest checkpoints kept", resumable=True, program=False)
    resume: bool = key(False, "continue the run in out_dir from its newest checkpoint", resumable=True,
                       program=False)
    # Devices (strategy "seeds" shards the seed axis over devices).
    devices: int = key(0, "devices used; 0 = every local GPU (one on CPU)")
    device_strategy: str = key("seeds", "seeds (split seeds over devices) | data (split envs, replay, batch)",
                               choices=("seeds", "data"))

    @property
    def vector_steps(self) -> int:
        """Vector env steps per seed to cover ``total_steps``."""
        return -(-self.total_steps // self.parallel_envs)

    @property
    def warmup_vector_steps(self) -> int:
        return min(-(-self.warmup_steps // self.parallel_envs), self.vector_steps)

    @property
    def replay_ratio(self) -> float:
        """Gradient samples per collected transition: updates × batch / transitions."""
        return self.updates_per_step * self.batch_size / self.parallel_envs

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


KEYS = tuple(f.name for f in fields(Config))
FACTS = {f.name: f.metadata for f in fields(Config)}
# What a resume may change: how far the run goes and how it reports, not what it computes.
RESUMABLE = tuple(k for k in KEYS if FACTS[k]["resumable"])
# What the host loop alone reads: these never enter a compiled program (nor its cache key).
HOST_ONLY = tuple(k for k in KEYS if not FACTS[k]["program"])
SWITCHES = tuple(k for k in KEYS if FACTS[k]["switch"])  # what a profile (configs/profile/) sets
DEFAULTS = {f.name: f.default for f in fields(Config)}
CHANGEABLE = ", ".join(k for k in RESUMABLE if k not in ("resume", "out_dir"))  # as messages list them
EXAMPLES = {int: "batch_size=256", float: "tau=0.005", bool: "learn_kappa=false",
            str: "algo=sac", tuple: "hidden_sizes=[256,256]"}


def _one_line(err: Exception) -> str:
    return str(err).strip().splitlines()[0]


def _field_type(name: str) -> type:
    default = next(f.default for f in fields(Config) if f.name == name)
    return type(default) if default is not None else float


def _parse_overrides(args: list[str]) -> dict:
    out = {}
    for arg in args:
        if "=" not in arg:
            raise ConfigError(f"bad argument {arg!r}: expected key=value (see --help for keys)")
        name, value = arg.split("=", 1)
        name = name.lstrip("+").strip()
        if name not in KEYS:
            hint = difflib.get_close_matches(name, KEYS, n=1)
            extra = f"; did you mean {hint[0]!r}?" if hint else "; see --help for the keys"
            raise ConfigError(f"unknown key {name!r}{extra}")
        if name in out:
            raise ConfigError(f"key {name!r} given twice ({name}={out[name]} and {arg}); give it once")
        out[name] = _parse_value(name, value)
    return out


def _parse_value(name: str, value: str):
    """A command-line value as YAML reads it (numbers, lists, booleans, null), except for a
    text key, which keeps the text as written: YAML 1.1 reads ``off`` and ``on`` as booleans,
    and ``compile_cache=off`` must not become a folder named ``False``."""
    if value == "" or _field_type(name) is str:
        return value
    return OmegaConf.to_container(OmegaConf.from_dotlist([f"v={value}"]))["v"]


def _load_preset(kind: str, name: str, choices: tuple[str, ...], optional: bool = False) -> dict:
    """``configs/<kind>/<name>.yaml`` as a dict; an ``optional`` preset may be missing (a rule
    registered in code alone has no YAML)."""
    if name not in choices:
        raise ConfigError(f"unknown {kind} {name!r}; choose one of: {', '.join(choices)}")
    path = CONFIG_DIR / kind / f"{name}.yaml"
    if optional and not path.is_file():
        return {}
    data = OmegaConf.to_container(OmegaConf.load(path)) or {}
    unknown = set(data) - set(KEYS)
    if unknown:
        raise ConfigError(f"preset {path.name} has unknown keys: {', '.join(sorted(unknown))}")
    return data


def saved_config(out_dir: str) -> dict:
    """The resolved config a run wrote (``out_dir/config.yaml``), without its derived values."""
    if not out_dir:
        raise ConfigError("resume=true needs the out_dir of the run to continue")
    path = Path(out_dir) / "config.yaml"
    if not path.is_file():
        raise ConfigError(f"resume=true but {out_dir} has no checkpoint to resume from")
    saved = OmegaConf.to_container(OmegaConf.load(path)) or {}
    return {k: v for k, v in saved.items() if k in KEYS}


def _resume_base(overrides: dict) -> dict:
    """``RUN/config.yaml`` with the command line's resumable keys on top; any other key that
    differs from the saved run is refused in one line (it would change what the run computes)."""
    saved = saved_config(str(overrides.get("out_dir", "")))
    norm = lambda v: list(v) if isinstance(v, (list, tuple)) else v  # noqa: E731
    changed = [k for k in KEYS if k in overrides and k not in RESUMABLE
               and norm(overrides[k]) != norm(saved.get(k))]
    if changed:
        diffs = ", ".join(f"{k}: {norm(saved.get(k))} -> {norm(overrides[k])}" for k in changed)
        raise ConfigError(f"resume=true cannot change {diffs} (a resume may change only "
                          f"{CHANGEABLE}); start a new out_dir instead")
    return {**saved, **overrides}  # saved values win over the presets they came from


def _task_backend(overrides: dict):
    """The task a command names and the backend it runs on, or None where either is bad
    (validate() then names it)."""
    from envs import TaskError, get_task

    try:
        task = get_task(str(overrides.get("env", Config.env)))
        return task, resolve_backend(task, str(overrides.get("backend", "")))
    except TaskError:
        return None


def _scale_regime(overrides: dict) -> str:
    """The regime a command asks for, by the scale rule when it names none (module docstring)."""
    if "regime" in overrides or int(overrides.get("parallel_envs", 0) or 0) < MASSIVE_ENVS:
        return str(overrides.get("regime", ""))
    found = _task_backend(overrides)
    return "massive" if found is not None and found[1].envs_in_program else ""


def env_presets(task, backend: str, regime: str) -> list[tuple[Path, dict]]:
    """The ``configs/env/`` files that set something for ``task`` under ``regime``, in order
    (its suites', then its own), each with what it sets. Each file holds one section per regime
    it changes and is checked whole, whichever regime reads it. A file may name the
    ``backends`` it holds for (a task's settings were measured on one backend's version of the
    task); on the others it is checked and not read."""
    names = [suite for suite, member in ENV_SUITES.items() if member(task, backend)] + [task.name]
    found = []
    for path in (CONFIG_DIR / "env" / f"{name}.yaml" for name in names):
        if not path.is_file():
            continue
        data = OmegaConf.to_container(OmegaConf.load(path)) or {}
        holds_for = _file_backends(path, data.pop("backends", None))
        unknown = set(data) - set(REGIMES)
        if unknown:
            raise ConfigError(f"{path.parent.name}/{path.name} has sections {', '.join(sorted(unknown))}; "
                              f"its sections are regimes: {', '.join(REGIMES)}, and backends")
        for name, section in data.items():
            if not isinstance(section or {}, dict):
                raise ConfigError(f"{path.parent.name}/{path.name}: {name} must map keys to values, got {section!r}")
            bad = set(section or {}) - set(KEYS)
            if bad:
                raise ConfigError(f"{path.parent.name}/{path.name} sets unknown keys under {name}: "
                                  f"{', '.join(sorted(bad))}")
        if data.get(regime) and (holds_for is None or backend in holds_for):
            found.append((path, data[regime]))
    return found


def _file_backends(path: Path, named) -> tuple[str, ...] | None:
    """The backends a ``configs/env/`` file names for itself (None: every backend), checked."""
    if named is None:
        return None
    names = tuple(named) if isinstance(named, list) else (named,)
    bad = [str(n) for n in names if n not in BACKENDS]
    if bad or not names:
        raise ConfigError(f"{path.parent.name}/{path.name}: backends must name some of "
                          f"{', '.join(BACKENDS)}, got {named!r}")
    return names


def _env_preset(overrides: dict, regime: str) -> dict:
    """What ``configs/env/`` sets for this command's task under ``regime``."""
    found = _task_backend(overrides) if regime else None
    if found is None:
        return {}
    return {k: v for _, section in env_presets(found[0], found[1].name, regime) for k, v in section.items()}


def load_config(args: list[str] | None = None, base: dict | None = None) -> Config:
    """Parses ``key=value`` arguments (and an optional dict of values) into a checked Config."""
    overrides = {**(base or {}), **_parse_overrides(list(args or []))}
    if overrides.get("resume") is True:
        overrides = _resume_base(overrides)
    regime = _scale_regime(overrides)
    overrides["regime"] = regime
    algo = overrides.get("algo", Config.algo)
    layers = [OmegaConf.structured(Config)]
    try:
        preset = _load_preset("regime", str(regime), REGIMES) if regime else {}
        # A regime may name the profile it learns best with (massive: brax); the command
        # line's wins, profile=none included. The regime is read on top of the profile, so
        # that what a regime chose by measurement stays its own whichever profile it runs.
        profile = overrides.get("profile") or preset.get("profile", Config.profile)
        if profile:
            layers.append(_load_preset("profile", str(profile), PROFILES))
        if regime:
            # the suite a task belongs to may hang on its backend, which the regime may name
            layers += [preset, _env_preset({"backend": preset.get("backend", ""), **overrides}, str(regime))]
        layers.append(_load_preset("algo", str(algo), tuple(RULES), optional=True))
        for name, value in overrides.items():  # checked one by one, to name the bad key
            try:
                OmegaConf.merge(layers[0], {name: value})
            except OmegaConfBaseException as err:
                example = EXAMPLES.get(_field_type(name), "")
                raise ConfigError(f"bad value for {name}: {_one_line(err)}"
                                  + (f" (for example {example})" if example else "")) from None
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


def _choices(name: str) -> tuple | None:
    allowed = FACTS[name]["choices"]
    return allowed() if callable(allowed) else allowed


def validate(cfg: Config) -> None:
    """Range and consistency checks; each failure names the value and what is allowed.
    The one place these rules live: the learner and trainer trust a validated Config."""
    from envs import TaskError, get_task

    for name in KEYS:  # keys with a list of allowed values (an empty text: the default's own)
        allowed, value = _choices(name), getattr(cfg, name)
        if allowed is not None and value not in allowed and not (value == "" and Config.__dataclass_fields__[name].default == ""):
            raise ConfigError(f"unknown {name} {value!r}; choose one of: {', '.join(map(str, allowed))}")
    try:
        backend = resolve_backend(get_task(cfg.env), cfg.backend)
    except TaskError as err:
        raise ConfigError(str(err)) from None
    for name in ("parallel_envs", "seeds", "total_steps", "updates_per_step", "batch_size",
                 "buffer_size", "eval_episodes", "log_every", "keep", "policy_delay", "update_unroll"):
        value = getattr(cfg, name)
        _require(value > 0, f"{name} must be a positive integer, got {value}")
    for name in ("warmup_steps", "eval_every", "checkpoint_every", "episode_length",
                 "action_repeat", "devices", "env_workers", "eval_workers"):
        value = getattr(cfg, name)
        _require(value >= 0, f"{name} must be >= 0, got {value}")
    for name in ("env_workers", "eval_workers"):
        _require(getattr(cfg, name) == 0 or backend.env_processes,
                 f"{name}={getattr(cfg, name)} spreads envs over processes, but env={cfg.env} runs on the "
                 f"{backend.name} backend, whose envs do not; use {name}=0 or a backend whose envs are "
                 f"processes ({', '.join(b.name for b in BACKENDS.values() if b.env_processes)})")
    _require(cfg.ensemble_size >= 2, f"ensemble_size must be >= 2, got {cfg.ensemble_size}")
    _require(cfg.batch_size <= cfg.buffer_size,
             f"batch_size={cfg.batch_size} is larger than buffer_size={cfg.buffer_size}")
    _require(cfg.buffer_size >= cfg.parallel_envs,
             f"buffer_size={cfg.buffer_size} must hold one vector step of parallel_envs={cfg.parallel_envs}")
    complaint = RULES[cfg.algo].check(cfg)
    _require(complaint is None, complaint or "")
    for name in ("kappa_bar_init", "kappa_init"):
        value = getattr(cfg, name)
        _require(-1.0 < value < 1.0, f"{name} must lie in (-1, 1) (κ = tanh ρ), got {value}")
    _require(0.0 <= cfg.gamma < 1.0, f"gamma must lie in [0, 1), got {cfg.gamma}")
    _require(0.0 < cfg.tau <= 1.0, f"tau must lie in (0, 1], got {cfg.tau}")
    _require(math.isfinite(cfg.reward_scale) and cfg.reward_scale > 0,
             f"reward_scale must be a finite number > 0, got {cfg.reward_scale}")
    _require(cfg.alpha_init > 0, f"alpha_init must be > 0, got {cfg.alpha_init}")
    _require(math.isfinite(cfg.target_entropy_scale) and cfg.target_entropy_scale >= 0,
             f"target_entropy_scale must be a finite number >= 0, got {cfg.target_entropy_scale}")
    for name in ("actor_lr", "critic_lr", "alpha_lr", "kappa_lr"):
        value = getattr(cfg, name)
        _require(value >= 0, f"{name} must be >= 0, got {value}")
    _require(len(cfg.hidden_sizes) > 0 and all(h > 0 for h in cfg.hidden_sizes),
             f"hidden_sizes must be a non-empty list of positive widths, got {list(cfg.hidden_sizes)} "
             f"(for example hidden_sizes=[256,256])")
    if cfg.critic_kernel != "xla":
        from dea_mjx.fused import supported

        complaint = supported(tuple(cfg.hidden_sizes), cfg.critic_layer_norm)
        _require(complaint is None, f"critic_kernel={cfg.critic_kernel} {complaint}; or use critic_kernel=xla")
    _require(bool(cfg.compile_cache), "compile_cache must be on, off or a folder, got ''")


def help_text() -> str:
    from envs import TASKS

    lines = ["usage: python -m dea_mjx.run [key=value ...]", "", "keys (default: meaning):"]
    for f in fields(Config):
        default = list(f.default) if isinstance(f.default, tuple) else f.default
        lines.append(f"  {f.name:<18} {str(default):<18} {f.metadata['help']}")
    lines += ["", "presets:",
              f"  algo=    {', '.join(RULES)}",
              f"  regime=  {', '.join(REGIMES)}",
              f"  profile= {', '.join(PROFILES)}",
              f"  env=     {', '.join(TASKS)}",
              "", f"an mjx task with parallel_envs >= {MASSIVE_ENVS} and no regime takes regime=massive;",
              "under a regime a task also reads configs/env/ (its suite's settings, then its own);",
              "resume=true out_dir=RUN continues RUN (only " + CHANGEABLE + " may change).",
              "python -m envs prints the task table (backends, sizes, sources)."]
    return "\n".join(lines)
