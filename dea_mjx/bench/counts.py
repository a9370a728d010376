"""Kernels per update, ours and Brax SAC's, counted with one counter in the compiled programs.

Each side's program is ``lax.scan`` over U of its own update on minibatches of the massive
preset's shape (ant's sizes: 27 observations, 8 actions; batch 512; U = 8), compiled for the
default backend; ``kernels.launches`` counts what the scan's body launches (one update).
Counting needs no timing, so a CPU answers "did this change add launches?" (its count is
XLA:CPU's, a GPU's is XLA:GPU's: compare counts within one backend). Each row also carries the
update's arithmetic (``flops``, XLA's cost analysis of the same program; fusion does not change
it) and what its kernels read and write (``bytes``, which fusion does change): what a kernel
count cannot say, how much work the launches do between them.
"""

from __future__ import annotations

import gzip
import re
import sys
from pathlib import Path

import jax
import jax.numpy as jnp

from dea_mjx.bench.kernels import launches

OBS, ACT = 27, 8  # ant's
# name -> (settings of ours, batch, U). The critics in the form ``auto`` picks on an
# accelerator (on a CPU with LayerNorm it loops them, N matmul chains instead of one batched one).
SHAPES = {
    "massive sac N=2": (["regime=massive", "algo=sac", "ensemble_size=2", "critic_members=batched"], 512, 8),
    "massive dea N=10": (["regime=massive", "algo=dea", "ensemble_size=10", "critic_members=batched"], 512, 8),
    "faithful dea N=10": (["regime=sample_efficient", "algo=dea", "ensemble_size=10", "critic_members=batched"], 256, 20),
}


def batches(batch: int, updates: int, obs: int = OBS, act: int = ACT):
    """Stand-in minibatches [U, B, ...] (their values do not change what is launched)."""
    from dea_mjx.learner import Batch

    k = jax.random.split(jax.random.PRNGKey(0), 5)
    shape = (updates, batch)
    return Batch(obs=jax.random.normal(k[0], shape + (obs,)), action=jnp.tanh(jax.random.normal(k[1], shape + (act,))),
                 reward=jax.random.normal(k[2], shape), next_obs=jax.random.normal(k[3], shape + (obs,)),
                 terminated=jnp.zeros(shape), truncated=jnp.zeros(shape))


def ours_program(settings: list[str], batch: int, updates: int):
    """The compiled program (``.as_text()``: its optimised HLO) of our learning block as a
    chunk runs it (``dea_mjx.train``: U·B rows drawn from the replay, then the scan of U
    updates), on a small replay."""
    from dea_mjx.config import load_config
    from dea_mjx.train import make_core

    cfg = load_config(["env=ant", "backend=mjx", *settings, f"batch_size={batch}", f"updates_per_step={updates}",
                       f"buffer_size={4 * batch * updates}"])
    core = make_core(cfg, OBS, ACT)
    state = core.init_state(jax.random.PRNGKey(0), None, jnp.zeros((1, OBS)))
    state = state.replace(replay=state.replay.replace(size=jnp.int32(cfg.buffer_size)))
    return jax.jit(lambda s, k: core.learn(s, k)).lower(state, jax.random.PRNGKey(1)).compile()


def brax_program(batch: int, updates: int, layer_norm: bool = True, hidden: tuple[int, ...] = (256, 256)):
    """The compiled program of U of Brax SAC's updates in a scan (``dea_mjx.brax_sac.brax_update``:
    Brax's own losses and update functions), obs normalisation on as in our massive preset."""
    from brax.training.acme import running_statistics
    from brax.training.agents.sac import networks as sac_networks

    from dea_mjx.brax_sac import brax_transitions, brax_update

    network = sac_networks.make_sac_networks(OBS, ACT, preprocess_observations_fn=running_statistics.normalize,
                                             hidden_layer_sizes=hidden, q_network_layer_norm=layer_norm)
    init, step = brax_update(network, ACT, learning_rate=3e-4, discounting=0.99, tau=0.005)
    stats = running_statistics.init_state(jax.ShapeDtypeStruct((OBS,), jnp.float32))
    k_policy, k_q = jax.random.split(jax.random.PRNGKey(0))
    state = init(network.policy_network.init(k_policy), network.q_network.init(k_q), stats)

    def run(state, data, key):
        def body(s, xs):
            rows, k = xs
            k_alpha, k_critic, k_actor = jax.random.split(k, 3)
            return step(s, brax_transitions(rows), (k_alpha, k_critic, k_actor))
        return jax.lax.scan(body, state, (data, jax.random.split(key, updates)))

    return jax.jit(run).lower(state, batches(batch, updates), jax.random.PRNGKey(1)).compile()


def program_cost(compiled) -> dict:
    """XLA's cost analysis of a compiled program, which counts a loop's body once (so: one
    update, plus the little around the loop): ``flops``, and ``bytes``, what its kernels read
    and write in all (after fusion: on a GPU the device-memory traffic a memory-bound update's
    time follows)."""
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost
    return {"flops": float(cost["flops"]), "bytes": float(cost.get("bytes accessed", 0.0))}


def without_folders(hlo: str) -> str:
    """The program's source file names relative to the folder they were imported from (this
    repository, a site-packages, the standard library), so a kept program names no folder of
    the machine that compiled it."""
    hlo = re.sub(r'"/[^"]*?/(?:site|dist)-packages/', '"', hlo)
    roots = {str(Path(__file__).resolve().parents[2]), *(p for p in sys.path if p.startswith("/"))}
    for root in sorted(roots, key=len, reverse=True):
        hlo = hlo.replace(f'"{root.rstrip("/")}/', '"')
    return hlo


def keep_hlo(folder: Path | None, shape: str, compiled) -> None:
    """The optimised program's HLO text, gzipped, as ``folder/<shape>.hlo.txt.gz`` (to read
    what a GPU launched on a machine without one); nothing without ``folder``."""
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
        name = re.sub(r"[^\w]+", "_", shape).strip("_")
        with gzip.open(folder / f"{name}.hlo.txt.gz", "wt") as fp:
            fp.write(without_folders(compiled.as_text()))


def overridden(settings: list[str], sets: list[str]) -> list[str]:
    """A shape's settings less those ``sets`` give anew (``--set critic_members=batched``
    replaces the shapes' ``vmap``; a key given twice is an error of the config)."""
    named = {item.partition("=")[0] for item in sets}
    return [item for item in settings if item.partition("=")[0] not in named]


def update_launch_rows(sets: list[str] = (), hidden: tuple[int, ...] = (256, 256),
                       hlo: Path | None = None) -> list[dict]:
    """Per update: the launches of ours at each of ``SHAPES`` and of Brax SAC at the massive
    preset's shape, with the count by opcode, the arithmetic and the memory traffic
    (``program_cost``); ``sets`` are extra settings for ours; ``hlo``, a folder for each
    program's optimised HLO. The count does not depend on the widths (``hidden``); the time,
    the arithmetic and the traffic do."""
    platform = jax.default_backend()
    rows = []
    widths = f"hidden_sizes=[{','.join(map(str, hidden))}]"
    for name, (settings, batch, updates) in SHAPES.items():
        settings = overridden(settings, sets)
        compiled = ours_program([*settings, widths, *sets], batch, updates)
        keep_hlo(hlo, f"ours {name}", compiled)
        counted = launches(compiled.as_text())
        rows.append({"kind": "launches", "side": "ours", "shape": name, "platform": platform,
                     "batch_size": batch, "updates_per_step": updates, "settings": [*settings, *sets],
                     "per_update": counted["largest_loop_body"], **program_cost(compiled),
                     "by_opcode": counted["largest_loop_body_by_opcode"]})
    compiled = brax_program(512, 8, hidden=hidden)
    keep_hlo(hlo, "brax massive brax-sac N=2", compiled)
    counted = launches(compiled.as_text())
    rows.append({"kind": "launches", "side": "brax", "shape": "massive brax-sac N=2", "platform": platform,
                 "batch_size": 512, "updates_per_step": 8, "per_update": counted["largest_loop_body"],
                 **program_cost(compiled), "by_opcode": counted["largest_loop_body_by_opcode"]})
    return rows
