# rl-baselines3-zoo layout: top-level key = env id, one file per algorithm (usable as `rl_zoo3.train -conf`).
# 3.5e5 steps, 5 epochs: what ~25 min of wall time on the shared (heavily loaded) 2-core machine
# allows (1.2e5 steps left the agent 9 s outside the e_y bound on the paper road).
# Episodes are 1200 steps (30 s at 25 ms); gamma 0.99 gives a ~2.5 s credit horizon, the time
# scale of the curvature changes.  Trained on the "random" roads (|γ| <= 0.0025 1/m).
LateralTracking-v0:
  n_timesteps: !!float 3.5e5
  policy: 'MlpPolicy'
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 256
  batch_size: 256
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
