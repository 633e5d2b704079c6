# rl-baselines3-zoo layout: top-level key = env id, one file per algorithm (usable as `rl_zoo3.train -conf`).
# `pretrain` is a train.py entry (rl_zoo3 does not know it): behaviour cloning of the reference
# controller before PPO (README "Shipped agents: distribution over seeds").  Pure PPO (the earlier
# config: log_std_init -1, ent_coef 0.01, 1e6 steps) coasted from the zero-torque start on 4 of
# evaluate.py's 20 held-out seeds: its deterministic action sat below -1 there (torque 0, a fixed
# point).  The `mpc` clone starts braking like the slip controller, and PPO fine tunes from there.
# gamma 0.999 (the stop takes 1.5-14 s; with 0.99 the agent under-brakes).
WheelSlip-v0:
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  # imitate the fixed-target `mpc` (spec §4.3's lambda_d = 0.1, the reward's target) on 50k steps
  # (DART noise 0.1), then PPO from there
  pretrain: "dict(controller='mpc', steps=50000, epochs=20, noise=0.1)"
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.98
  # lr 2e-5 and clip 0.1: with lr 1e-4 / clip 0.2 PPO drifted off the clone on 4 of 5 seeds
  # (held-out failures 0.05-0.25: light braking that decays to torque 0, coasting; README)
  learning_rate: !!float 2e-5
  # no entropy bonus and a small exploration noise (std 0.05 = 75 N m): a wider Gaussian lets
  # PPO drift away from the clone (the earlier std 0.37 + entropy bonus is what coasted)
  ent_coef: 0.0
  clip_range: 0.1
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-3.0)"
