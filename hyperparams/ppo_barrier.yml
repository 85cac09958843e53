# PPO on the barrier reward with the learning rate annealed linearly to 0 at n_timesteps, which is set to the
# steps a 58-minute run reaches on this 2-core machine (about 12 M at 16 MuJoCo arms), so the last update is the
# smallest. The constant-rate entry is hyperparams/ppo_random.yml.
IiwaReachRL-v0:
  n_timesteps: !!float 1.2e7
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.0)"
