# Brax SAC's choices (brax 0.14.2, training/agents/sac/{losses,train,networks}.py,
# training/networks.py, training/distribution.py, envs/wrappers/training.py) for every switch
# where our learner and Brax's differ, so that our SAC rule at N = 2 computes what Brax SAC
# computes (tests/test_peer.py checks one update to float32 tolerance). Under a regime: the
# sizes, step sizes and replay stay the regime's, α's step size too where the regime sets one.
target_entropy_scale: 0.5      # losses.py: target_entropy = -0.5 * action_size
alpha_loss: alpha              # losses.py: alpha * stop_gradient(-log pi - H_target)
alpha_sample: own              # the alpha loss draws its own action (key_alpha)
alpha_lr: 0.0003               # train.py: optax.adam(learning_rate=3e-4) for alpha, whatever learning_rate is
layer_norm_at: post_activation # networks.py MLP: Dense -> activation -> LayerNorm
actor_critics: pre_update      # train.py sgd_step: the actor loss reads training_state.q_params
critic_loss: half_mean         # losses.py: 0.5 * mean(square(q_error)) over batch and both critics
policy_std: softplus           # distribution.py NormalTanhDistribution: softplus(scale) + 0.001
kernel_init: lecun_uniform     # make_sac_networks: lecun_uniform for policy and Q kernels
autoreset: first_state         # wrappers/training.py AutoResetWrapper: back to the cached first state
truncation: mask               # losses.py: q_error *= 1 - truncation
warmup_actions: policy         # train.py prefill_replay_buffer: actions of the (untrained) policy
