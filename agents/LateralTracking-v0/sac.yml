# rl-baselines3-zoo layout: top-level key = env id, one file per algorithm (usable as `rl_zoo3.train -conf`).
# Configuration only: no SAC agent is shipped for this env (the PPO one is).
LateralTracking-v0:
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.99
  tau: 0.01
  train_freq: 4
  gradient_steps: 4
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64])"
