# rl-baselines3-zoo layout: top-level key = env id, one file per algorithm.  `pretrain` is a
# train.py entry (rl_zoo3 does not know it): behaviour cloning of the reference controller
# before PPO (README "Platoon-v0 agent"; pure PPO did not get past the zero action's collision
# rate in 350k steps under five configurations, see there).
# Trained on the "random" string family (N = 6: leader + 5 followers, tau 0.1-0.5 s, mu 0.4-1,
# constant or time-gap spacing, leader profiles with hard braking; dt = 50 ms, 20 s episodes).
Platoon-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  # imitate the centralized `mpc` on 40k steps (DART noise 0.1), then PPO from there
  pretrain: "dict(controller='mpc', steps=40000, epochs=20, noise=0.1)"
  n_steps: 256
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-4
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  # small exploration noise (std 0.05 = 0.2-0.4 m/s^2): at 1-5 m gaps larger noise alone collides
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-3.0)"
