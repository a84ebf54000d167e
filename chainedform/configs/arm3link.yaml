# Hyperparameters for chainedform/Arm3Link-v0 (the full arm in MuJoCo), in the format of
# manipulator.yaml, whose blocks these are with three changes: the residual corrects the θ-aware
# expert's torques (residual_base: expert-theta, the expert that ends within 1e-3 on the nominal
# arm; --base or a config's residual_base puts another under it), on both inputs (residual_gate: none: the plan's active input is an α, and both torques make each α), and
# on-policy blocks run one sub-env (the arm has no native vector env: n_envs: 1, n_steps: 2000).
# Untuned: a starting point, not a result.
sac:
  residual_base: expert-theta
  residual_gate: none
  n_timesteps: 300000
  policy: MlpPolicy
  learning_rate: 1.0e-3
  actor_learning_rate: 1.0e-4
  actor_delay: 10000       # critic-only gradient steps after the warm-up: the residual stays at zero
  buffer_size: 300000
  batch_size: 256
  gamma: 0.9
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  learning_starts: 10000   # 20 expert episodes with the residual held at zero
  ent_coef: auto_0.01      # the shaped reward is ~1e-2 per step: an entropy weight of 1 would drown it
  policy_kwargs:
    net_arch: [64, 64]
  log_std_init: -2.0
  normalize: true
  eval_freq: 10000
  n_eval_episodes: 10
  checkpoint_freq: 25000
td3:
  residual_base: expert-theta
  residual_gate: none
  n_timesteps: 300000
  policy: MlpPolicy
  learning_rate: 1.0e-3
  actor_learning_rate: 1.0e-4
  actor_delay: 10000
  buffer_size: 300000
  batch_size: 256
  gamma: 0.9
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  learning_starts: 10000
  action_noise_std: 0.1
  target_policy_noise: 0.05  # SB3's 0.2 smears Q over residuals far larger than the useful ones
  target_noise_clip: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  normalize: true
  eval_freq: 10000
  n_eval_episodes: 10
  checkpoint_freq: 25000
ppo:
  residual_base: expert-theta
  residual_gate: none
  n_timesteps: 3000000
  n_envs: 1
  policy: MlpPolicy
  n_steps: 2000           # four episodes per update
  batch_size: 500
  n_epochs: 5
  learning_rate: 1.0e-4
  gamma: 0.9               # the tracking reward is dense: a 10-step horizon is enough, and less noisy
  gae_lambda: 0.9
  clip_range: 0.2
  ent_coef: 0.0
  log_std_init: -2.0       # residual exploration std ≈ 0.14 s
  policy_kwargs:
    net_arch:
      pi: [64, 64]
      vf: [64, 64]
  normalize: true          # standardised observations (expert-episode statistics, stored in the model)
  eval_freq: 80000
  n_eval_episodes: 10
  checkpoint_freq: 200000
a2c:
  residual_base: expert-theta
  residual_gate: none
  n_timesteps: 3000000
  n_envs: 1
  policy: MlpPolicy
  n_steps: 2000           # four episodes per update
  learning_rate: 1.0e-4
  gamma: 0.9
  gae_lambda: 0.9
  ent_coef: 0.0
  log_std_init: -2.0
  policy_kwargs:
    net_arch:
      pi: [64, 64]
      vf: [64, 64]
  normalize: true
  eval_freq: 80000
  n_eval_episodes: 10
  checkpoint_freq: 200000
tqc:
  residual_base: expert-theta
  residual_gate: none
  n_timesteps: 300000
  policy: MlpPolicy
  learning_rate: 1.0e-3
  actor_learning_rate: 1.0e-4
  actor_delay: 10000
  buffer_size: 300000
  batch_size: 256
  gamma: 0.9
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  learning_starts: 10000
  ent_coef: auto_0.01
  top_quantiles_to_drop_per_net: 2
  policy_kwargs:
    net_arch: [64, 64]
    n_quantiles: 25
  log_std_init: -2.0
  normalize: true
  eval_freq: 10000
  n_eval_episodes: 10
  checkpoint_freq: 25000
ars:
  residual_base: expert-theta
  residual_gate: none
  n_timesteps: 1000000
  n_envs: 1
  policy: LinearPolicy
  candidate_episodes: 2
  n_delta: 4
  learning_rate: 1.0e-2
  delta_std: 1.0e-2
  reward: env
  normalize: true
  eval_freq: 40000
  n_eval_episodes: 10
  checkpoint_freq: 200000
