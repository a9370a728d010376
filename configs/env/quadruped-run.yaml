# quadruped-run: dm_control suite
backend: host
episode_length: 1000
action_repeat: 1
