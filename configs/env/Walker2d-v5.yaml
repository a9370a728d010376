# Walker2d-v5: Gymnasium 1.x MuJoCo v5
backend: host
episode_length: 1000
action_repeat: 1
