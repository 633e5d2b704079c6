# rl-baselines3-zoo layout: top-level key = env id, one file per algorithm (usable as `rl_zoo3.train -conf`).
# Trained on the "random" string family (N = 6: leader + 5 followers, tau 0.1-0.5 s, mu 0.4-1,
# constant or time-gap spacing, leader profiles with hard braking; dt = 50 ms, 20 s episodes).
Platoon-v0:
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
