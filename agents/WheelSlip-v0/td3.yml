# rl-baselines3-zoo layout: top-level key = env id, one file per algorithm.  `pretrain` is a
# train.py entry (rl_zoo3 does not know it): behaviour cloning of the reference `mpc` into the
# TD3 actor (its target actor is set to the clone), as the PPO config does, then off-policy
# fine tuning.  A short budget on purpose: SAC/TD3 do one gradient step per few env steps, ~200
# env steps/s on one thread (README "Shipped agents: distribution over seeds"), so 3e4 steps is
# what a 5-seed sweep affords on 2 cores; the clone already stops on every held-out seed, and a
# small learning rate (3e-5) and exploration noise (std 0.05 = 75 N m) keep TD3 near it.
WheelSlip-v0:
  n_timesteps: !!float 3e4
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  pretrain: "dict(controller='mpc', steps=50000, epochs=20, noise=0.1)"
  learning_rate: !!float 3e-5
  buffer_size: 100000
  batch_size: 256
  # the clone collects from the first step (no uniform-random warm-up: random torque locks wheels)
  learning_starts: 0
  gamma: 0.995
  tau: 0.005
  train_freq: 4
  gradient_steps: 2
  policy_delay: 2
  noise_type: 'normal'
  noise_std: 0.05
  policy_kwargs: "dict(net_arch=[64, 64])"
