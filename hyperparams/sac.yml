# rl-zoo3 format: python -m rl_zoo3.train --algo sac --env IiwaReachRL-v0 --gym-packages iiwa_env -conf hyperparams/sac.yml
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
  ent_coef: 'auto'
  use_sde: false
  policy_kwargs: "dict(net_arch=[256, 256])"
