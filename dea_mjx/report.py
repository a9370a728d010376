"""Tables and plots from run outputs: ``python -m dea_mjx.report RUN_DIR... --out DIR``.

For each task × algorithm (grouped from each run's config.yaml): final return, IQM across
seeds with a percentile-bootstrap 95% interval, AULC (the area under the learning curve
over env steps, normalised by its length: each evaluation stands for the steps since the one
before, so an untrained step-0 point counts nothing and runs on other schedules compare),
average ranks per metric as in the paper's Table 3, and each row's gap to the peer (Brax SAC)
where it ran on that task: the difference of seed means with Welch's interval and p-value, on
the same evaluation episodes where the peer logged them. Plots: learning curves (mean and min-max
band per algorithm), κ̄ and κ trajectories per seed (the paper's Fig. 1), ensemble
disagreement over training. ``--until STEPS`` reads every run only up to that many env steps,
so runs of different lengths (a study cell cut short, named by its ``.partial`` folder, beside
finished ones) compare at one budget. Without it, a named ``.partial`` cell is reported on the
seeds that finished (those with a ``summary.json``), and the others are named as left out.
"""

from __future__ import annotations

import argparse
import csv
import functools
import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import yaml

from dea_mjx.config import CONFIG_DIR, DEFAULTS, SWITCHES
from dea_mjx.rules import RULES, unread_keys
from dea_mjx.study import calls


def read_run(run_dir: Path) -> dict:
    cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if line.strip()]
    return {"dir": run_dir, "cfg": cfg, "rows": rows, "card": card_of(run_dir)}


def until(run: dict, steps: int) -> dict:
    """The run as it stood at ``steps`` env steps: its metric rows up to there, no later."""
    return run | {"rows": [r for r in run["rows"] if r["env_steps"] <= steps]}


def card_of(run_dir: Path) -> tuple[str, ...]:
    """The card (or cards) a run ran on: its own study cell's ``cell.json`` (every card of its
    calls, where a cell went on over several), else the device its ``summary.json`` names (the
    peer's seeds: each ran whole in one call, so a cell's seeds may name different cards), else
    the cell above its folder; none when none says. A CPU is named with its model and cores
    where the run's summary records them. A study's cells may run on different cards (or CPUs),
    and their wall seconds mean nothing side by side without it."""
    summary = json.loads((run_dir / "summary.json").read_text()) if (run_dir / "summary.json").exists() else {}
    cards = []
    if (run_dir / "cell.json").exists():
        cell = json.loads((run_dir / "cell.json").read_text())
        cards = [call.get("card") for call in calls(cell)]
    if not any(cards):
        cards = [summary.get("device_kind")]
    if not any(cards) and (run_dir.parent / "cell.json").exists():
        cards = [call.get("card") for call in calls(json.loads((run_dir.parent / "cell.json").read_text()))]
    return tuple(name_card(card, summary.get("host")) for card in dict.fromkeys(cards) if card)


def name_card(card: str, host: dict | None) -> str:
    if card == "cpu" and host:
        return f"cpu ({host['cpu']}, {host['cores']} cores)"
    return card.removeprefix("NVIDIA ")


# Config keys that make two runs of one env and algorithm different experiments: where they
# differ, the runs are reported apart, labelled ``algo (key=value, ...)`` with the short names
# of ``SHORT`` (the paper's symbols where it has one).
VARIANT_KEYS = ("regime", "total_steps", "ensemble_size", "updates_per_step", "batch_size", "parallel_envs",
                "normalize_obs", "critic_layer_norm", "kappa_critics", "learn_kappa", "kappa_bar_init",
                "kappa_init", "target_entropy", "backend", "matmul_dtype", "critic_lr", "alpha_lr", "buffer_size",
                "profile",
                *SWITCHES)
PEERS = ("brax-sac",)
# A peer's own settings (Brax's names) that make two of its cells different experiments.
PEER_VARIANT_KEYS = {"grad_updates_per_step": "U", "num_envs": "envs", "batch_size": "batch",
                     "max_replay_size": "replay", "learning_rate": "lr"}
# The same settings under our names: which of the peer's cells a row of ours compares with.
PEER_AS_OURS = {"grad_updates_per_step": "updates_per_step", "num_envs": "parallel_envs",
                "batch_size": "batch_size", "max_replay_size": "buffer_size", "learning_rate": "critic_lr"}
LINESTYLES = {"dea": "-", "sac": "--", "redq": ":", "brax-sac": "-."}  # the rule is told by the line's style
SHORT = {"ensemble_size": "N", "updates_per_step": "U", "batch_size": "batch", "parallel_envs": "envs",
         "total_steps": "steps", "normalize_obs": "obs norm", "critic_layer_norm": "LN",
         "kappa_critics": "κ reads", "learn_kappa": "learn κ", "kappa_bar_init": "κ̄₀", "kappa_init": "κ₀",
         "target_entropy": "H_target", "matmul_dtype": "matmul", "critic_lr": "lr", "alpha_lr": "α lr",
         "buffer_size": "replay"}
# What a null setting means, for labels (no "|": labels go into markdown tables).
# A key missing from an older run's config.yaml is its default then.
NULL_MEANS = {"target_entropy": "-dim(A)", "matmul_dtype": "float32", "profile": "none"}


def label_variants(runs: list[dict]) -> None:
    """Sets ``run["label"]``: the algorithm, plus the variant keys that set apart runs of that
    algorithm on one env (a peer's by its own settings' names, ``PEER_VARIANT_KEYS``). A key the
    rule does not read (another rule's own, ``unread_keys``) sets nothing apart."""
    groups, peers = defaultdict(list), defaultdict(list)
    for run in runs:
        (peers if run["cfg"]["algo"] in PEERS else groups)[(run["cfg"]["env"], run["cfg"]["algo"])].append(run)
    for members in peers.values():
        differ = [k for k in PEER_VARIANT_KEYS if len({str(m["cfg"].get(k)) for m in members}) > 1]
        for run in members:
            extra = ", ".join(f"{PEER_VARIANT_KEYS[k]}={run['cfg'].get(k)}" for k in differ)
            run["label"] = run["cfg"]["algo"] + (f" ({extra})" if extra else "")
    for (_, algo), members in groups.items():
        # A key missing from an older run's config.yaml meant the schema's default then.
        value = lambda run, k: shown(k, run["cfg"].get(k, DEFAULTS.get(k)), run["cfg"])  # noqa: E731
        unread = unread_keys(algo) if algo in RULES else frozenset()
        differ = [k for k in VARIANT_KEYS if k not in unread and len({value(m, k) for m in members}) > 1
                  and not (k in SWITCHES and all(by_profile(m, k) for m in members))]
        if "target_entropy" in differ:  # H_target's label says the scale it was made of
            differ = [k for k in differ if k != "target_entropy_scale"]
        for run in members:
            extra = ", ".join(f"{SHORT.get(k, k)}={value(run, k)}" for k in differ)
            run["label"] = run["cfg"]["algo"] + (f" ({extra})" if extra else "")


@functools.cache
def profile_preset(profile: str) -> dict:
    """What ``configs/profile/<profile>.yaml`` sets ({} for none, or one not found)."""
    path = CONFIG_DIR / "profile" / f"{profile}.yaml"
    return (yaml.safe_load(path.read_text()) or {}) if profile and path.exists() else {}


def by_profile(run: dict, key: str) -> bool:
    """Whether the run's value of a switch is what its profile (or, with none, the default)
    sets: then the label's ``profile=`` says it already."""
    want = profile_preset(run["cfg"].get("profile") or "").get(key, DEFAULTS[key])
    return str(run["cfg"].get(key, DEFAULTS[key])) == str(want)


def shown(key: str, value, cfg: dict | None = None) -> str:
    """A variant key's value as a label shows it (a null or an empty text as what it means; a
    null H_target as the −scale · dim(A) the run's ``target_entropy_scale`` makes of it)."""
    if key == "target_entropy" and value is None:
        scale = float((cfg or {}).get("target_entropy_scale", DEFAULTS["target_entropy_scale"]))
        return NULL_MEANS[key] if scale == 1.0 else f"-{scale:g}·dim(A)"
    if value is None or value == "":
        return NULL_MEANS.get(key, "None")
    return str(value)


def per_seed(value, seeds: int) -> np.ndarray:
    """A metric as [seeds] (scalars are one seed; nulls become NaN)."""
    arr = np.asarray([np.nan if v is None else v for v in (value if isinstance(value, list) else [value])], float)
    return arr if arr.size == seeds else np.full(seeds, np.nan)


def series(run: dict, key: str, midpoints: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(env_steps[T], values[T, seeds]) for rows that have ``key``. ``midpoints``: each row at
    the middle of the steps since the row before it, for a metric that is the mean over them
    (the training metrics, ours and the peer's alike), so that two runs that log at different
    intervals line up."""
    seeds = run["cfg"]["seeds"]
    every = run["rows"]
    picked = [i for i, r in enumerate(every) if key in r and r[key] is not None]
    rows = [every[i] for i in picked]
    steps = np.asarray([(every[i - 1]["env_steps"] + every[i]["env_steps"]) / 2 if midpoints and i
                        else every[i]["env_steps"] for i in picked], float)
    values = np.stack([per_seed(r[key], seeds) for r in rows]) if rows else np.zeros((0, seeds))
    return steps, values


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% (Agarwal et al., 2021)."""
    x = np.sort(x[np.isfinite(x)])
    if x.size == 0:
        return float("nan")
    lo, hi = int(np.floor(0.25 * x.size)), int(np.ceil(0.75 * x.size))
    return float(x[lo:max(hi, lo + 1)].mean())


def bootstrap_ci(x: np.ndarray, stat=iqm, reps: int = 2000, seed: int = 0) -> tuple[float, float]:
    x = x[np.isfinite(x)]
    if x.size < 2:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    stats = [stat(rng.choice(x, x.size, replace=True)) for _ in range(reps)]
    return float(np.percentile(stats, 2.5)), float(np.percentile(stats, 97.5))


def aulc(steps: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Per seed, the mean eval return weighted by the env steps each evaluation stands for
    (those since the evaluation before it). On an even schedule that is the plain mean; a
    step-0 evaluation (Brax makes one, we do not) weighs nothing, and an end evaluated twice a
    few steps apart (an eval cadence that does not divide the run) counts once, not twice.
    A run evaluated only at step 0 falls back to that value."""
    weights = np.diff(steps, prepend=0.0)
    if weights.sum() <= 0:
        weights = np.ones_like(steps)
    weights = np.where(np.isfinite(values), weights[:, None], 0.0)
    total = weights.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, np.nansum(values * weights, axis=0) / total, np.nan)


def eval_times(run: dict) -> tuple[np.ndarray, np.ndarray]:
    """(wall seconds since the run's start, mean eval return over its seeds) per eval point."""
    rows = [r for r in run["rows"] if r.get("eval/return") is not None and "time/elapsed" in r]
    seeds = run["cfg"]["seeds"]
    elapsed = np.asarray([np.nanmax(np.asarray(r["time/elapsed"], float)) for r in rows], float)
    returns = np.asarray([np.nanmean(per_seed(r["eval/return"], seeds)) for r in rows], float)
    return elapsed, returns


def run_wall(run: dict) -> float:
    """A run's wall seconds: its last log point's ``time/elapsed`` (the clock its summary's
    ``wall_s`` reads too), NaN where it logged none."""
    elapsed = [np.nanmax(np.asarray(r["time/elapsed"], float)) for r in run["rows"] if "time/elapsed" in r]
    return float(elapsed[-1]) if elapsed else float("nan")


def cell_wall(members: list[dict]) -> float:
    """Wall seconds of all of a row's seeds: its runs ran one after another (the peer's seeds,
    one run each; our seeds, vmapped in one run or a run per seed), so their walls add up."""
    walls = [run_wall(r) for r in members]
    return float(np.sum(walls)) if walls and all(np.isfinite(walls)) else float("nan")


def time_to_reach(run: dict, target: float) -> float:
    """Wall seconds until the run's seed-mean eval return first reaches ``target`` (NaN: never)."""
    elapsed, returns = eval_times(run)
    hit = np.flatnonzero(returns >= target)
    return float(elapsed[hit[0]]) if hit.size else float("nan")


def standard_error(x: np.ndarray) -> float:
    """The standard error of the seeds' mean (NaN below two seeds)."""
    x = x[np.isfinite(x)]
    return float(np.std(x, ddof=1) / np.sqrt(x.size)) if x.size > 1 else float("nan")


def final_on_our_episodes(run: dict, finals: np.ndarray) -> np.ndarray:
    """Each seed's final return on the episodes our evaluation plays: ours are scored on them
    by definition; the peer where it logged ``eval/return_our_episodes`` (NaN where it did not),
    so that a table compares the two sides on the same episodes."""
    if run["cfg"]["algo"] not in PEERS:
        return finals
    _, values = series(run, "eval/return_our_episodes")
    return values[-1] if len(values) else np.full(finals.shape, np.nan)


def groups_of(runs: list[dict]) -> dict[tuple[str, str], list[dict]]:
    """The runs by (env, label): one table row each."""
    if any("label" not in run for run in runs):
        label_variants(runs)
    groups = defaultdict(list)
    for run in runs:
        groups[(run["cfg"]["env"], run["label"])].append(run)
    return dict(sorted(groups.items()))


def samples(members: list[dict]) -> dict[str, np.ndarray]:
    """A row's per-seed samples: the final return, the AULC, and the final return on our
    evaluation's episodes (``final_on_our_episodes``)."""
    finals, aulcs, on_ours = [], [], []
    for run in members:
        steps, values = series(run, "eval/return")
        if len(steps) == 0:
            continue
        finals.extend(values[-1])
        aulcs.extend(aulc(steps, values))
        on_ours.extend(final_on_our_episodes(run, values[-1]))
    return {"final": np.asarray(finals), "aulc": np.asarray(aulcs), "on_ours": np.asarray(on_ours)}


def summarise(runs: list[dict]) -> list[dict]:
    groups = groups_of(runs)
    table = []
    for (env, algo), members in groups.items():
        x = samples(members)
        finals, aulcs, on_ours = x["final"], x["aulc"], x["on_ours"]
        lo, hi = bootstrap_ci(finals)
        table.append({"env": env, "algo": algo, "seeds": int(np.isfinite(finals).sum()),
                      "final": float(np.nanmean(finals)) if finals.size else float("nan"),
                      "final_se": standard_error(finals),
                      "final_our_episodes": float(np.mean(on_ours)) if on_ours.size else float("nan"),
                      "iqm": iqm(finals), "iqm_lo": lo, "iqm_hi": hi,
                      "aulc": float(np.nanmean(aulcs)) if aulcs.size else float("nan"),
                      "card": ", ".join(sorted({card for r in members for card in r.get("card", ())})) or "—",
                      "wall_s": cell_wall(members)})
    finals = {(r["env"], r["algo"]): r["final"] for r in table}
    for row in table:  # wall-clock to the peer's final return, where the peer ran at these settings
        peer = peer_label(groups, row["env"], row["algo"])
        target = finals[(row["env"], peer)] if peer is not None else None
        members = groups[(row["env"], row["algo"])]
        row["s_to_peer_final"] = (float(np.median([time_to_reach(r, target) for r in members]))
                                  if target is not None else float("nan"))
    return table


def welch(ours: np.ndarray, theirs: np.ndarray, level: float = 0.90) -> dict:
    """The difference of two seed samples' means (ours − theirs) with Welch's standard error,
    a two-sided ``level`` interval and p-value on the Welch–Satterthwaite degrees of freedom:
    seeds are few and the two sides' spreads differ, so neither a normal law nor a pooled
    variance is assumed. NaN where a side has fewer than two seeds."""
    from scipy import stats

    a, b = ours[np.isfinite(ours)], theirs[np.isfinite(theirs)]
    nan = dict.fromkeys(("diff", "relative", "se", "lo", "hi", "p"), float("nan"))
    if a.size < 2 or b.size < 2:
        return nan
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    diff, se = float(a.mean() - b.mean()), float(np.sqrt(va + vb))
    relative = diff / abs(float(b.mean())) if b.mean() != 0 else float("nan")
    if se == 0:
        return nan | {"diff": diff, "relative": relative, "se": 0.0}
    df = (va + vb) ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (b.size - 1))
    half = float(stats.t.ppf(0.5 + level / 2, df)) * se
    return {"diff": diff, "relative": relative, "se": se, "lo": diff - half, "hi": diff + half,
            "p": float(2 * stats.t.sf(abs(diff) / se, df))}


def matching_peer(members: list[dict], peer_rows: dict[str, list[dict]]) -> str | None:
    """The label of the peer's row a row of ours compares with: the only one on the task, or,
    where the peer ran several (told apart by ``PEER_VARIANT_KEYS``), the one whose
    set-apart settings all equal ours (``PEER_AS_OURS``); None where none or several do."""
    if len(peer_rows) == 1:
        return next(iter(peer_rows))
    cfg = members[0]["cfg"]
    runs = [run for rows in peer_rows.values() for run in rows]
    differ = [k for k in PEER_VARIANT_KEYS if len({str(r["cfg"].get(k)) for r in runs}) > 1]
    ours = {k: cfg.get(PEER_AS_OURS[k], DEFAULTS.get(PEER_AS_OURS[k])) for k in differ}
    same = [label for label, rows in peer_rows.items()
            if all(str(rows[0]["cfg"].get(k)) == str(ours[k]) for k in differ)]
    return same[0] if len(same) == 1 else None


def peer_label(groups: dict[tuple[str, str], list[dict]], env: str, label: str) -> str | None:
    """The label of the peer's row that row ``(env, label)`` of ``groups_of`` compares with: its
    own where it is the peer's, else the one ``matching_peer`` picks; None where there is none."""
    members = groups[(env, label)]
    if members[0]["cfg"]["algo"] in PEERS:
        return label
    peer_rows = {lab: m for (e, lab), m in groups.items() if e == env and m[0]["cfg"]["algo"] in PEERS}
    return matching_peer(members, peer_rows) if peer_rows else None


def peer_gaps(runs: list[dict]) -> list[dict]:
    """Each row of ours against the peer's on its task (``matching_peer``): the final return's
    and the AULC's differences (``welch``). The finals compare on the same episodes (the
    peer's scored on ours) where every one of the peer's seeds logged them, else each side on
    its own; the AULC on each side's own (the peer's own evaluations are its curve)."""
    groups = groups_of(runs)
    rows = []
    for (env, label), members in groups.items():
        peer = peer_label(groups, env, label)
        if peer in (None, label):  # no peer at these settings, or the peer's own row
            continue
        ours, theirs = samples(members), samples(groups[(env, peer)])
        same = theirs["on_ours"].size > 0 and bool(np.isfinite(theirs["on_ours"]).all())
        final = welch(ours["final"], theirs["on_ours"] if same else theirs["final"])
        rows.append({"env": env, "algo": label, "peer": peer, "seeds": int(np.isfinite(ours["final"]).sum()),
                     "peer_seeds": int(np.isfinite(theirs["final"]).sum()),
                     "episodes": "the same" if same else "each side's own",
                     **{f"final_{k}": v for k, v in final.items()},
                     "aulc_relative": welch(ours["aulc"], theirs["aulc"])["relative"]})
    return rows


def percent(x: float) -> str:
    return "—" if not np.isfinite(x) else f"{100 * x:+.1f}%"


def gaps_markdown(gaps: list[dict]) -> str:
    lines = ["| env | algo | against | seeds, ours / the peer's | episodes | final, ours − the peer's [90% CI] "
             "| relative | SE | p (Welch) | AULC relative |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for g in gaps:
        interval = "" if not np.isfinite(g["final_lo"]) else f" [{g['final_lo']:+,.0f}, {g['final_hi']:+,.0f}]"
        diff = "—" if not np.isfinite(g["final_diff"]) else f"{g['final_diff']:+,.0f}"
        p = "—" if not np.isfinite(g["final_p"]) else f"{g['final_p']:.2f}"
        lines.append(f"| {g['env']} | {g['algo']} | {g['peer']} | {g['seeds']} / {g['peer_seeds']} | "
                     f"{g['episodes']} | {diff}{interval} | {percent(g['final_relative'])} | "
                     f"{number(g['final_se'])} | {p} | {percent(g['aulc_relative'])} |")
    return "\n".join(lines)


def average_ranks(table: list[dict]) -> dict:
    """Rank 1 = best per env and metric, averaged over envs (paper Table 3) — only among the
    algorithms that ran on every env of the table (one study's runs); {} when fewer than two."""
    envs = {r["env"] for r in table}
    complete = [a for a in {r["algo"] for r in table}
                if {r["env"] for r in table if r["algo"] == a} == envs]
    if len(complete) < 2:
        return {}
    ranks = defaultdict(lambda: defaultdict(list))
    for env in envs:
        rows = [r for r in table if r["env"] == env and r["algo"] in complete]
        for metric in ("final", "iqm", "aulc"):
            order = sorted(rows, key=lambda r: -np.nan_to_num(r[metric], nan=-np.inf))
            for rank, row in enumerate(order, 1):
                ranks[row["algo"]][metric].append(rank)
    return {algo: {m: float(np.mean(v)) for m, v in d.items()} for algo, d in ranks.items()}


def number(x: float) -> str:
    return "—" if not np.isfinite(x) else f"{x:,.0f}"


def markdown(table: list[dict], ranks: dict) -> str:
    lines = ["| env | algo | seeds | final | IQM [95% CI] | AULC | card | wall s, all seeds | s to peer final "
             "| final's SE | final, our episodes |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in table:
        interval = "—" if r["seeds"] < 2 else f"[{number(r['iqm_lo'])}, {number(r['iqm_hi'])}]"
        lines.append(f"| {r['env']} | {r['algo']} | {r['seeds']} | {number(r['final'])} | "
                     f"{number(r['iqm'])} {interval} | {number(r['aulc'])} | {r['card']} | "
                     f"{number(r['wall_s'])} | {number(r['s_to_peer_final'])} | "
                     f"{number(r['final_se'])} | {number(r['final_our_episodes'])} |")
    if ranks:
        lines += ["", "| algo | avg rank final | avg rank IQM | avg rank AULC |", "|---|---|---|---|"]
        for algo, d in sorted(ranks.items()):
            lines.append(f"| {algo} | {d['final']:.2f} | {d['iqm']:.2f} | {d['aulc']:.2f} |")
    return "\n".join(lines)


def colours(env_runs: list[dict]) -> tuple[list[str], dict, dict]:
    """An env's labels, a colour per label and a line style per label (one per rule), so that
    every figure of the env draws a run alike."""
    import matplotlib.pyplot as plt

    labels = sorted({r["label"] for r in env_runs})
    palette = plt.get_cmap("tab10").colors + plt.get_cmap("Dark2").colors
    styles = {r["label"]: LINESTYLES.get(r["cfg"]["algo"], "-") for r in env_runs}
    return labels, dict(zip(labels, palette * 2)), styles


def finish(fig, axes, env_runs: list[dict], labels: list[str], colors: dict, styles: dict, path: Path) -> Path:
    """Grid, env-step ticks and the figure's one legend below its panels; saved as ``path``."""
    import matplotlib.pyplot as plt

    steps_ticks = plt.FuncFormatter(lambda x, _: f"{x / 1e6:g}M" if abs(x) >= 1e6 else f"{x / 1e3:g}k")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_formatter(steps_ticks)
    names = legend_names(env_runs, labels)
    columns = legend_shape([names[k] for k in labels], fig.get_figwidth())[0]
    handles = [plt.Line2D([], [], color=colors[k], lw=2, ls=styles[k]) for k in labels]
    fig.legend(handles, [names[k] for k in labels], loc="outside lower center", ncol=columns, frameon=False)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_metrics(runs: list[dict], keys: list[str], out: Path) -> list[Path]:
    """One figure per env, ``<env>_metrics.png``: a panel per logged metric of ``keys`` (for
    example ``alpha/value``, ``actor/entropy``), each label's seed mean and min-max band over
    env steps, a training metric (a mean since the row before) at the middle of its steps. A
    panel whose values are all positive and span more than a factor of 20 (α does, from its
    start to its settled value) is drawn on a log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for env in sorted({r["cfg"]["env"] for r in runs}):
        env_runs = [r for r in runs if r["cfg"]["env"] == env]
        labels, colors, styles = colours(env_runs)
        names = legend_names(env_runs, labels)
        _, legend_rows, width = legend_shape([names[k] for k in labels], max(11, 5.5 * len(keys)))
        fig, axes = plt.subplots(1, len(keys), figsize=(width, 5.0 + 0.3 * max(0, legend_rows - 3)),
                                 layout="constrained", squeeze=False)
        for ax, key in zip(axes[0], keys):
            drawn = []
            for label in labels:
                for steps, values in pooled([r for r in env_runs if r["label"] == label], key,
                                            midpoints=not key.startswith("eval/")):
                    ax.plot(steps, np.nanmean(values, axis=1), color=colors[label], ls=styles[label])
                    if values.shape[1] > 1:
                        ax.fill_between(steps, np.nanmin(values, 1), np.nanmax(values, 1), color=colors[label], alpha=0.15)
                    drawn.append(values[np.isfinite(values)])
            values = np.concatenate(drawn) if drawn else np.zeros(0)
            if values.size and values.min() > 0 and values.max() > 20 * values.min():
                ax.set_yscale("log")
            ax.set(title=f"{env}: {key} (seed mean, min-max)", xlabel="env steps", ylabel=key)
        written.append(finish(fig, axes[0], env_runs, labels, colors, styles, out / f"{env}_metrics.png"))
    return written


def logged_keys(runs: list[dict]) -> set[str]:
    """Every metric some run logged with a value."""
    return {k for run in runs for row in run["rows"] for k, v in row.items() if v is not None}


def plot(runs: list[dict], out: Path) -> list[Path]:
    """One figure per env: eval return, κ̄ and κ per run and seed, atanh κ̄ + atanh κ (under
    Adam both follow one sign signal with opposite signs, so the sum stays near its start),
    and the ensemble disagreement (the κ panels only where a run learns them). One colour per
    run in every panel and one legend for the figure, below the panels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for env in sorted({r["cfg"]["env"] for r in runs}):
        env_runs = [r for r in runs if r["cfg"]["env"] == env]
        labels, colors, styles = colours(env_runs)
        videos = [v for v in (policy_video(r["dir"]) for r in env_runs) if v is not None][:1]
        kappa = any(learns_kappa(r) for r in env_runs)
        panels, width = (4, 20) if kappa else (2, 11)
        width = max(width, 14) if videos else width
        names = legend_names(env_runs, labels)
        _, legend_rows, width = legend_shape([names[k] for k in labels], width)
        grow = 0.3 * max(0, legend_rows - 3)  # room under the panels for a tall legend
        if videos:  # a row of frames of the first run's played-back policy under the curves
            fig = plt.figure(figsize=(width, 9.4 + grow), layout="constrained")
            top, bottom = fig.subfigures(2, 1, height_ratios=[5.4 + grow, 4.0])
            axes = top.subplots(1, panels)
            show_frames(bottom, videos[0])
        else:
            fig, axes = plt.subplots(1, panels, figsize=(width, 5.4 + grow), layout="constrained")
        returns, spread = axes[0], axes[-1]
        for label in labels:
            members = [r for r in env_runs if r["label"] == label]
            color, style = colors[label], styles[label]
            for steps, values in pooled(members, "eval/return"):
                returns.plot(steps, np.nanmean(values, axis=1), color=color, ls=style)
                if values.shape[1] > 1:  # a band only where there is a spread to show
                    returns.fill_between(steps, np.nanmin(values, 1), np.nanmax(values, 1), color=color, alpha=0.15)
            for steps, values in pooled(members, "ensemble/disagreement"):
                spread.plot(steps, np.nanmean(values, axis=1), color=color, ls=style)
            for run in members:
                if learns_kappa(run):
                    _plot_kappa(axes[1], axes[2], run, color)
        returns.set(title=f"{env}: eval return (seed mean, min-max)", xlabel="env steps", ylabel="return")
        if kappa:
            axes[1].set(title="DEA κ̄ (solid) and κ (dashed), per seed", xlabel="env steps", ylabel="κ̄, κ")
            axes[2].set(title="atanh κ̄ + atanh κ, per seed", xlabel="env steps", ylabel="ρ̄ + ρ")
        spread.set(title="ensemble disagreement δ (seed mean)", xlabel="env steps", ylabel="mean |Q_i − Q_j|")
        written.append(finish(fig, axes, env_runs, labels, colors, styles, out / f"{env}.png"))
    return written


def legend_names(runs: list[dict], labels: list[str]) -> dict[str, str]:
    """Each label as the legend names it: with its seeds over all its runs."""
    seeds, run_count = defaultdict(int), defaultdict(int)
    for run in runs:
        seeds[run["label"]] += run["cfg"]["seeds"]
        run_count[run["label"]] += 1
    return {k: f"{k} ({seeds[k]} seed{'s' * (seeds[k] > 1)}"
               f"{f' in {run_count[k]} runs' if run_count[k] > 1 else ''})" for k in labels}


def legend_shape(names: list[str], width_in: float) -> tuple[int, int, float]:
    """(columns, rows, figure width) of a legend of ``names`` under a figure at least
    ``width_in`` inches wide: at most three columns, as many as the longest name lets fit
    (about 0.075 inch a character at the legend's 10 points, plus the line sample), the figure
    widened where even one does not."""
    column_in = 0.075 * max(map(len, names)) + 0.8
    columns = max(1, min(len(names), 3, int(width_in // column_in)))
    return columns, -(-len(names) // columns), max(width_in, column_in)


def pooled(runs: list[dict], key: str, midpoints: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
    """``series`` of a label's runs, their seeds side by side where all runs logged ``key`` at
    the same env steps (the peer's seeds, a run each), else each run's own."""
    parts = [s for s in (series(r, key, midpoints) for r in runs) if len(s[0])]
    if len(parts) > 1 and all(np.array_equal(parts[0][0], steps) for steps, _ in parts):
        return [(parts[0][0], np.concatenate([values for _, values in parts], axis=1))]
    return parts


def learns_kappa(run: dict) -> bool:
    """Whether the run learned κ̄ and κ: it logged them and they moved (runs of rules without
    them, from older versions, logged constants; a frozen κ is no trajectory to draw)."""
    _, bar = series(run, "kappa/bar")
    return bar.size > 0 and bool(np.nanmax(bar) - np.nanmin(bar) > 1e-5)


def policy_video(run_dir: Path) -> Path | None:
    """The video ``python -m dea_mjx.play`` wrote of the run's policy, if there is one."""
    for name in ("play.gif", "play.mp4"):
        if (run_dir / name).is_file():
            return run_dir / name
    return None


def show_frames(fig, video: Path, count: int = 5) -> None:
    """``count`` frames spread over ``video``'s length, side by side, captioned."""
    import imageio.v2 as imageio

    frames = [f for f in imageio.mimread(video, memtest=False)]
    picks = np.linspace(0, len(frames) - 1, count).round().astype(int)
    for ax, i in zip(fig.subplots(1, count), picks):
        ax.imshow(frames[i])
        ax.set_axis_off()
        ax.set_title(f"frame {i + 1} of {len(frames)}", fontsize=9)
    fig.suptitle(f"the final policy, played back ({video.parent.name}/{video.name})", fontsize=11)


def _plot_kappa(ax_kappa, ax_sum, run: dict, color) -> None:
    """κ̄ and κ per seed, and their atanh sum, in the run's colour."""
    steps, bar = series(run, "kappa/bar")
    steps_k, actor = series(run, "kappa/actor")
    if not len(steps) or len(steps) != len(steps_k):
        return
    clip = lambda x: np.clip(x, -0.999999, 0.999999)
    for s in range(bar.shape[1]):
        ax_kappa.plot(steps, bar[:, s], "-", color=color, alpha=0.6)
        ax_kappa.plot(steps, actor[:, s], "--", color=color, alpha=0.6)
        ax_sum.plot(steps, np.arctanh(clip(bar[:, s])) + np.arctanh(clip(actor[:, s])), color=color, alpha=0.6)


def window_means(run: dict, key: str, windows: list[tuple[float, float]]) -> np.ndarray:
    """``[W, seeds]``: a training metric (each row a mean over the updates since the row before)
    averaged over each window ``(a, b)`` of env steps, each row's mean read as constant over its
    own steps; a window is cut to the steps the run logged (NaN where it logged none of them)."""
    every = run["rows"]
    picked = [i for i, r in enumerate(every) if key in r and r[key] is not None and i > 0]
    seeds = run["cfg"]["seeds"]
    out = np.full((len(windows), seeds), np.nan)
    if not picked:
        return out
    starts = np.asarray([every[i - 1]["env_steps"] for i in picked], float)
    ends = np.asarray([every[i]["env_steps"] for i in picked], float)
    values = np.stack([per_seed(every[i][key], seeds) for i in picked])
    for w, (a, b) in enumerate(windows):
        overlap = np.clip(np.minimum(ends, b) - np.maximum(starts, a), 0, None)
        if overlap.sum() > 0:
            out[w] = overlap @ values / overlap.sum()
    return out


def signals_table(runs: list[dict], keys: list[str]) -> str:
    """Each label's training metrics against the peer's row at its settings (``peer_label``) on
    the same steps: the peer's log windows (each of its rows a mean since the row before), the
    other label's means integrated over them; per window and metric the seed means ± their
    standard errors, the difference in % of the peer's and in standard errors of the difference
    (z). Brax logs at its evaluations, we log more often: this reads both over the same updates."""
    lines = ["| env | label | window, env steps | metric | ours ± SE (seeds) | peer ± SE (seeds) | difference | z |",
             "|---|---|---|---|---|---|---|---|"]
    groups = groups_of(runs)
    for (env, label), mine in groups.items():
        peer = peer_label(groups, env, label)
        if peer in (None, label):
            continue
        peers = groups[(env, peer)]
        logging = [r for r in peers if any(k in row for row in r["rows"] for k in keys)]
        if not logging:
            continue
        every = logging[0]["rows"]
        windows = [(every[i - 1]["env_steps"], every[i]["env_steps"]) for i, r in enumerate(every)
                   if i > 0 and any(k in r for k in keys)]
        for key in keys:
            ours = np.concatenate([window_means(r, key, windows) for r in mine], axis=1)
            theirs = np.concatenate([window_means(r, key, windows) for r in peers], axis=1)
            for (a, b), o, t in zip(windows, ours, theirs):
                o, t = o[np.isfinite(o)], t[np.isfinite(t)]
                if o.size < 2 or t.size < 2:
                    continue
                se_o, se_t = standard_error(o), standard_error(t)
                gap = o.mean() - t.mean()
                lines.append(f"| {env} | {label} | {a:,.0f}-{b:,.0f} | {key} | {o.mean():.4g} ± {se_o:.2g} ({o.size}) | "
                             f"{t.mean():.4g} ± {se_t:.2g} ({t.size}) | {100 * gap / abs(t.mean()):+.1f}% | "
                             f"{gap / np.hypot(se_o, se_t):+.1f} |")
    return "\n".join(lines)


def unfinished_cell(run: Path, named: Path) -> Path | None:
    """The unfinished study cell (``*.partial``, or ``*.running``: an attempt under way) that
    holds a run folder, looked for from the run up to the folder named on the command line
    (that folder included), or None."""
    for parent in [run, *run.parents]:
        if parent.name.endswith((".partial", ".running")):
            return parent
        if parent == named:
            return None
    return None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run directories (or parents of them)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--until", type=int, metavar="STEPS",
                        help="read each run only up to this many env steps (compare at one budget)")
    parser.add_argument("--metrics", metavar="KEY,...", type=lambda v: [k for k in v.split(",") if k],
                        default=[], help="also draw these logged metrics over env steps, a panel each, "
                        "in <env>_metrics.png (for example alpha/value,actor/entropy)")
    parser.add_argument("--signals", metavar="KEY,...", type=lambda v: [k for k in v.split(",") if k],
                        default=[], help="compare these training metrics with the peer's (brax-sac, the cell at "
                        "each row's settings) over "
                        "the peer's log windows, in signals.md (for example alpha/value,critic/loss)")
    args = parser.parse_args(argv)
    if args.until is not None and args.until <= 0:
        parser.error(f"--until must be a positive number of env steps, got {args.until}")
    found = {p.parent: d for d in args.runs for p in d.rglob("metrics.jsonl")}
    # A study cell cut short lives in ``<cell>.partial/`` until it is redone; its seeds are
    # never mixed with finished cells unless that folder itself is named.
    cells = {run: unfinished_cell(run, d) for run, d in found.items()}
    unnamed = {run for run, cell in cells.items() if cell not in (None, found[run])}
    run_dirs = sorted(cells.keys() - unnamed)
    for cell in sorted({cells[run] for run in unnamed}):
        print(f"skipped unfinished cell {cell} (name the folder itself to report it)")
    # In a named unfinished cell, a seed cut before its end (no summary.json yet) would pull the
    # cell's final return towards an earlier step: it is left out unless --until reads every
    # run to one budget.
    cut = [run for run in run_dirs if cells[run] is not None and args.until is None
           and not (run / "summary.json").exists()]
    for run in cut:
        print(f"left out {run}: cut before its end (no summary.json); --until STEPS reads it to a budget")
    run_dirs = [run for run in run_dirs if run not in cut]
    if not run_dirs:
        parser.error(f"no finished run (metrics.jsonl) under {', '.join(map(str, args.runs))}")
    runs = [read_run(d) for d in run_dirs]
    if args.until is not None:
        runs = [until(run, args.until) for run in runs]
    label_variants(runs)
    for flag, asked in (("--metrics", args.metrics), ("--signals", args.signals)):
        unknown = [k for k in asked if k not in logged_keys(runs) or k in ("env_steps", "time/learning")]
        if unknown:
            parser.error(f"{flag} {','.join(unknown)}: no run logged it; they log "
                         f"{', '.join(sorted(logged_keys(runs) - {'env_steps', 'time/learning'}))}")
    args.out.mkdir(parents=True, exist_ok=True)
    table = summarise(runs)
    ranks = average_ranks(table)
    text = markdown(table, ranks)
    gaps = peer_gaps(runs)
    if gaps:
        text += "\n\nAgainst the peer, seed means:\n\n" + gaps_markdown(gaps)
    if args.until is not None:
        text = f"Every run read up to {args.until:,} env steps (`--until`).\n\n" + text
    (args.out / "summary.md").write_text(text + "\n")
    with open(args.out / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(table[0]) if table else ["env"])
        writer.writeheader()
        writer.writerows(table)
    if gaps:
        with open(args.out / "gaps.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(gaps[0]))
            writer.writeheader()
            writer.writerows(gaps)
    plots = plot(runs, args.out) + (plot_metrics(runs, args.metrics, args.out) if args.metrics else [])
    if args.signals:
        signals = signals_table(runs, args.signals)
        (args.out / "signals.md").write_text(signals + "\n")
        print(signals)
    print(text)
    print(f"wrote {args.out / 'summary.md'}, {args.out / 'summary.csv'} and {len(plots)} plot(s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
