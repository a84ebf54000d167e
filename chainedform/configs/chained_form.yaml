# Hyperparameters for chainedform/ChainedForm-v0, in the rl-baselines3-zoo style: one block per
# algorithm; the keys are the algorithm's constructor arguments plus the chainedform ones listed in
# chainedform.agents.training.EXTRA_KEYS (n_timesteps, residual_scale, theta_aware, reward,
# eval_freq, n_eval_episodes, checkpoint_freq, log_std_init). `chainedform train --config FILE`
# overrides them key by key.
sac:
  n_timesteps: 300000
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  learning_starts: 10000   # 20 expert episodes with the residual held at zero (critic warm-up)
  ent_coef: auto_0.01      # the shaped reward is ~1e-3 per step: an entropy weight of 1 would drown it
  policy_kwargs:
    net_arch: [256, 256]
  log_std_init: -1.0       # residual exploration std ≈ 0.37 s at the start
  eval_freq: 10000
  n_eval_episodes: 20
  checkpoint_freq: 25000
td3:
  n_timesteps: 300000
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  learning_starts: 10000
  action_noise_std: 0.2
  policy_kwargs:
    net_arch: [256, 256]
  eval_freq: 10000
  n_eval_episodes: 20
  checkpoint_freq: 25000
ppo:
  n_timesteps: 500000
  policy: MlpPolicy
  n_steps: 2000
  batch_size: 250
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  log_std_init: -1.5
  policy_kwargs:
    net_arch: [128, 128]
  eval_freq: 10000
  n_eval_episodes: 20
  checkpoint_freq: 25000
