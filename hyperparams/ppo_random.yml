# PPO with many envs in one process on random goals (39 % of 100 random-goal episodes
# at 1 kHz after 55 min, 5.5 M steps):
#   python scripts/train.py --algo ppo --n-envs 16 --vec-env dummy --env-kwargs '{"goal_sampling": "random"}' \
#       --hyperparams hyperparams/ppo_random.yml --max-wall-minutes 55 --eval-freq 500000 --eval-episodes 20 --threads 1
IiwaReachRL-v0:
  n_timesteps: !!float 2e7
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.0)"
