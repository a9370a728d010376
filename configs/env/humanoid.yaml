# humanoid: Brax envs, backend=mjx
backend: mjx
episode_length: 1000
action_repeat: 1
