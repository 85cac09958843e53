# rl-zoo3 format (needs sb3-contrib): python -m rl_zoo3.train --algo tqc --env IiwaReachRL-v0 --gym-packages iiwa_env -conf hyperparams/tqc.yml
IiwaReachRL-v0:
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  tau: 0.02
  learning_starts: 5000
  train_freq: 4
  gradient_steps: 2
  policy_kwargs: "dict(net_arch=[256, 256], n_critics=2)"
