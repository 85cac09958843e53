# rl-zoo3 format: python -m rl_zoo3.train --algo td3 --env IiwaReachRL-v0 --gym-packages iiwa_env -conf hyperparams/td3.yml
IiwaReachRL-v0:
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  learning_starts: 5000
  train_freq: 4
  gradient_steps: 2
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[256, 256])"
