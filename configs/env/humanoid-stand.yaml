# humanoid-stand: Playground dm_control_suite (mjx) / dm_control suite (host)
backend: mjx
episode_length: 1000
action_repeat: 1
