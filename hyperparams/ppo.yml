# rl-zoo3 format: python -m rl_zoo3.train --algo ppo --env IiwaReachRL-v0 --gym-packages iiwa_env -conf hyperparams/ppo.yml
IiwaReachRL-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: true
  n_envs: 1
  n_steps: 2048
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.0)"
