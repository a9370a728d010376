"""Our SAC rule with ``profile=brax`` is Brax SAC: one update at a time, against Brax's own losses.

Brax SAC's update (``brax.training.agents.sac``: ``losses.make_losses``,
``gradients.gradient_update_fn``, in ``train.py``'s ``sgd_step`` order, rebuilt by
``dea_mjx.brax_sac.brax_update``) and ours, from the same parameters (ours mapped into Brax's
tree), the same minibatches (terminal and time-limit rows among them), the same observation
statistics and the same noise (each side's keys split from one key the way each side splits
it), compute the same critic, actor and α losses and the same parameters, update after update.
Flipping any one switch of the profile back to our default breaks the match.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import merged

from dea_mjx.config import load_config
from dea_mjx.learner import make_learner, update_keys
from dea_mjx.brax_sac import brax_transitions, brax_update

OBS, ACT, HIDDEN, BATCH, UPDATES = 7, 3, (32, 32), 64, 3
SETTINGS = ["profile=brax", "algo=sac", "ensemble_size=2", "critic_layer_norm=true", "normalize_obs=true",
            f"hidden_sizes=[{','.join(map(str, HIDDEN))}]", f"batch_size={BATCH}", "gamma=0.97", "tau=0.01"]
# Each switch of the profile with our default: with it, the two updates differ.
OURS = ["target_entropy_scale=1.0", "alpha_loss=log_alpha", "alpha_sample=actor", "layer_norm_at=pre_activation",
        "actor_critics=updated", "critic_loss=sum", "policy_std=exp_clip", "truncation=bootstrap"]


def to_brax(ours_actor, ours_critic) -> tuple[dict, dict]:
    """Our parameter trees in Brax's layout: the actor's ``MLP_0/Dense_i`` are the policy's
    ``hidden_i``; critic member m's ``Dense_i`` / ``LayerNorm_i`` are ``MLP_m``'s ``hidden_i`` /
    ``LayerNorm_i``."""
    actor = {f"hidden_{i}": layer for i, layer in enumerate(
        ours_actor["params"]["MLP_0"][f"Dense_{j}"] for j in range(len(HIDDEN) + 1))}
    members = ours_critic["params"]["members"]["MLP_0"]
    critic = {}
    for m in range(2):
        mlp = {f"hidden_{i}": jax.tree.map(lambda x: x[m], members[f"Dense_{i}"]) for i in range(len(HIDDEN) + 1)}
        mlp |= {f"LayerNorm_{i}": jax.tree.map(lambda x: x[m], members[f"LayerNorm_{i}"]) for i in range(len(HIDDEN))}
        critic[f"MLP_{m}"] = mlp
    return {"params": actor}, {"params": critic}


def batches(key):
    """``UPDATES`` minibatches with terminal and (other) time-limit rows, and observations far
    from zero mean and unit scale, so that the normalisation matters."""
    from dea_mjx.learner import Batch

    out = []
    for k in jax.random.split(key, UPDATES):
        k = jax.random.split(k, 6)
        terminated = (jax.random.uniform(k[4], (BATCH,)) < 0.15).astype(jnp.float32)
        truncated = (jax.random.uniform(k[5], (BATCH,)) < 0.15).astype(jnp.float32) * (1 - terminated)
        out.append(Batch(obs=3.0 + 2.0 * jax.random.normal(k[0], (BATCH, OBS)),
                         action=jnp.tanh(jax.random.normal(k[1], (BATCH, ACT))),
                         reward=jax.random.normal(k[2], (BATCH,)),
                         next_obs=3.0 + 2.0 * jax.random.normal(k[3], (BATCH, OBS)),
                         terminated=terminated, truncated=truncated))
    return out


def run_both(settings):
    from brax.training.acme import running_statistics
    from brax.training.agents.sac import networks as sac_networks

    cfg = load_config(settings)
    ours = make_learner(cfg, OBS, ACT)
    state = ours.init(jax.random.PRNGKey(0))
    data = batches(jax.random.PRNGKey(1))
    stats = running_statistics.init_state(jax.ShapeDtypeStruct((OBS,), jnp.float32))
    for batch in data:
        stats = running_statistics.update(stats, batch.obs)
    network = sac_networks.make_sac_networks(OBS, ACT, preprocess_observations_fn=running_statistics.normalize,
                                             hidden_layer_sizes=HIDDEN, q_network_layer_norm=True)
    init, step = brax_update(network, ACT, learning_rate=cfg.critic_lr, discounting=cfg.gamma, tau=cfg.tau)
    brax = init(*to_brax(state.actor_params, state.critic_params), stats)
    ours_update, brax_step = jax.jit(ours.update), jax.jit(step)
    rows = []
    for i, batch in enumerate(data):
        key = jax.random.PRNGKey(100 + i)
        normalized = batch._replace(obs=running_statistics.normalize(batch.obs, stats),
                                    next_obs=running_statistics.normalize(batch.next_obs, stats))
        state, metrics = ours_update(state, normalized, key)
        keys = update_keys(key)  # Brax's sgd_step draws with key_alpha, key_critic, key_actor
        brax, losses = brax_step(brax, brax_transitions(batch), (keys.alpha, keys.next, keys.actor))
        rows.append((state, metrics, brax, losses))
    return rows


def gaps(rows) -> dict:
    """The largest difference, over the updates, of each loss (relative) and parameter group."""
    out = {"critic_loss": 0.0, "actor_loss": 0.0, "alpha_loss": 0.0, "actor": 0.0, "critic": 0.0,
           "target": 0.0, "log_alpha": 0.0}
    for state, metrics, brax, losses in rows:
        for ours_key, brax_key in (("critic/loss", "critic_loss"), ("actor/loss", "actor_loss"),
                                   ("alpha/loss", "alpha_loss")):
            a, b = float(metrics[ours_key]), float(losses[brax_key])
            out[brax_key] = max(out[brax_key], abs(a - b) / max(abs(b), 1e-3))
        actor, critic = to_brax(state.actor_params, state.critic_params)
        _, target = to_brax(state.actor_params, state.target_params)
        for name, a, b in (("actor", actor, brax.policy_params), ("critic", critic, brax.q_params),
                           ("target", target, brax.target_q_params),
                           ("log_alpha", state.log_alpha, brax.alpha_params)):
            diff = jax.tree.map(lambda x, y: float(jnp.max(jnp.abs(x - y))), a, b)
            out[name] = max(out[name], *jax.tree.leaves(diff))
    return out


@pytest.fixture(scope="module")
def profile_gaps():
    return gaps(run_both(SETTINGS))


def test_with_the_brax_profile_one_update_after_another_is_brax_sacs(profile_gaps):
    # Float32 tolerance: the two sides sum in other orders. A parameter moves by about the
    # learning rate (3e-4) per Adam step, so 1e-6 is a third of a per cent of one step.
    for name in ("critic_loss", "actor_loss", "alpha_loss"):
        assert profile_gaps[name] < 1e-5, (name, profile_gaps)
    for name in ("actor", "critic", "target", "log_alpha"):
        assert profile_gaps[name] < 1e-6, (name, profile_gaps)


@pytest.mark.parametrize("switch", OURS)
def test_each_switch_flipped_to_ours_breaks_the_match(switch, profile_gaps):
    flipped = gaps(run_both(merged(SETTINGS, [switch])))
    worst_loss = max(flipped[k] for k in ("critic_loss", "actor_loss", "alpha_loss"))
    worst_param = max(flipped[k] for k in ("actor", "critic", "target", "log_alpha"))
    assert worst_loss > 1e-3 or worst_param > 1e-5, (switch, flipped)


def test_lecun_uniform_kernels_follow_brax_sacs_init_law():
    """``kernel_init=lecun_uniform`` (the profile's) draws every kernel as Brax SAC's networks
    do: uniform on ±sqrt(3 / fan_in); flax's lecun_normal (ours) reaches past that bound."""
    from brax.training.agents.sac import networks as sac_networks

    brax_q = sac_networks.make_sac_networks(OBS, ACT, hidden_layer_sizes=(256, 256)).q_network.init(jax.random.PRNGKey(0))
    for init, inside in (("lecun_uniform", True), ("lecun_normal", False)):
        learner = make_learner(load_config(merged(SETTINGS, [f"kernel_init={init}", "hidden_sizes=[256,256]"])), OBS, ACT)
        state = learner.init(jax.random.PRNGKey(0))
        kernel = state.critic_params["params"]["members"]["MLP_0"]["Dense_1"]["kernel"]
        bound = np.sqrt(3.0 / kernel.shape[-2])
        assert (float(jnp.max(jnp.abs(kernel))) <= bound) == inside, init
        brax_kernel = brax_q["params"]["MLP_0"]["hidden_1"]["kernel"]
        assert float(jnp.max(jnp.abs(brax_kernel))) <= bound
        np.testing.assert_allclose(float(jnp.std(kernel)), float(jnp.std(brax_kernel)), rtol=0.02)


def test_warmup_actions_are_the_untrained_policys_samples_with_the_profile():
    from dea_mjx.train import make_core, uniform_actions

    obs, key = jax.random.normal(jax.random.PRNGKey(4), (6, OBS)), jax.random.PRNGKey(5)
    for setting, expected in (("warmup_actions=policy", "policy"), ("warmup_actions=uniform", "uniform")):
        core = make_core(load_config(merged(SETTINGS, [setting])), OBS, ACT)
        state = core.init_state(jax.random.PRNGKey(0), None, obs)
        want = core.policy(state, obs, key) if expected == "policy" else uniform_actions(key, 6, ACT)
        np.testing.assert_array_equal(core.warmup_action(state, obs, key), want)


def test_a_run_with_the_brax_profile_trains_on_mjx(tmp_path):
    """The profile's env-side switches (first-state auto-reset, policy warm-up, masked
    time-limit rows) inside the compiled chunk: a tiny run ends, its config records them."""
    import yaml

    from dea_mjx.run import main

    assert main(["env=cartpole-balance", "profile=brax", "algo=sac", "parallel_envs=2", "total_steps=96",
                 "warmup_steps=32", "batch_size=16", "hidden_sizes=[16]", "episode_length=20", "log_every=32",
                 "eval_episodes=1", "progress=false", f"out_dir={tmp_path}"]) == 0
    saved = yaml.safe_load((tmp_path / "config.yaml").read_text())
    assert (saved["autoreset"], saved["warmup_actions"], saved["truncation"]) == ("first_state", "policy", "mask")


def test_the_peer_keeps_its_presets_replay_unless_a_setting_names_another():
    # Playground's SAC preset holds 4M rows on the DM Control tasks, as our cells there do;
    # a study cell that ran with 1M says so with --set.
    import argparse

    from dea_mjx.peer import run_config
    from envs import get_task

    def args(*sets):
        return argparse.Namespace(set=list(sets), steps=0, num_envs=0, num_evals=0, min_replay=0, eval_episodes=10)

    assert run_config(get_task("cheetah-run"), args())["max_replay_size"] == 4_194_304
    assert run_config(get_task("cheetah-run"), args("max_replay_size=1000000"))["max_replay_size"] == 1_000_000
    ant = run_config(get_task("ant"), args())
    assert ant["max_replay_size"] == 1_000_000 and ant["deterministic_eval"] and ant["num_eval_envs"] == 10


def test_the_peers_training_metrics_are_logged_under_our_names():
    # Brax SAC reports α and its losses as training/<name>; our report draws alpha/value etc.
    from dea_mjx.peer import progress_row

    first = progress_row(0, {"eval/episode_reward": 12.5}, 3.0)
    assert first == {"env_steps": 0, "time/elapsed": 3.0, "eval/return": 12.5}
    later = progress_row(4096, {"eval/episode_reward": 40.0, "training/sps": 900.0, "training/alpha": 0.25,
                                "training/alpha_loss": 1.5, "training/critic_loss": 0.1,
                                "training/actor_loss": -3.0, "training/walltime": 9.0}, 30.0)
    assert later == {"env_steps": 4096, "time/elapsed": 30.0, "eval/return": 40.0, "time/sps": 900.0,
                     "alpha/value": 0.25, "alpha/loss": 1.5, "critic/loss": 0.1, "actor/loss": -3.0}
