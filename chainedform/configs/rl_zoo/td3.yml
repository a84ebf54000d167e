# rl-baselines3-zoo hyperparameters of residual TD3 agents, keyed by env id:
#   python -m rl_zoo3.train --algo td3 --env chainedform/Manipulator-v1 --gym-packages chainedform \
#     --conf-file chainedform/configs/rl_zoo/td3.yml
# Derived from chainedform/configs/*.yaml by chainedform.agents.rl.rl_zoo.zoo_hyperparameters; do not
# edit, rewrite with `python -m chainedform.agents.rl.rl_zoo` (tests/test_zoo.py checks they agree).
# Left out (see rl_zoo.NOT_IN_ZOO): actor_delay, actor_learning_rate, eval_freq, n_eval_episodes, checkpoint_freq, normalize_episodes.
chainedform/ChainedForm-v0:
  batch_size: 256
  buffer_size: 300000
  env_wrapper: chainedform.agents.rl.rl_zoo.residual_env
  gamma: 0.9
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 10000
  n_timesteps: 300000
  noise_std: 0.1
  noise_type: normal
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  target_noise_clip: 0.1
  target_policy_noise: 0.05
  tau: 0.005
  train_freq: 1
chainedform/Manipulator-v0:
  batch_size: 256
  buffer_size: 300000
  env_wrapper: chainedform.agents.rl.rl_zoo.residual_env
  gamma: 0.9
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 10000
  n_timesteps: 300000
  noise_std: 0.1
  noise_type: normal
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  target_noise_clip: 0.1
  target_policy_noise: 0.05
  tau: 0.005
  train_freq: 1
chainedform/Arm3Link-v0:
  batch_size: 256
  buffer_size: 300000
  env_wrapper:
  - chainedform.agents.rl.rl_zoo.residual_env:
      base: expert-theta
      gate: none
  gamma: 0.9
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 10000
  n_timesteps: 300000
  noise_std: 0.1
  noise_type: normal
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  target_noise_clip: 0.1
  target_policy_noise: 0.05
  tau: 0.005
  train_freq: 1
chainedform/ChainedForm-v1:
  batch_size: 256
  buffer_size: 300000
  env_wrapper: chainedform.agents.rl.rl_zoo.residual_env
  gamma: 0.9
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 10000
  n_timesteps: 300000
  noise_std: 0.1
  noise_type: normal
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  target_noise_clip: 0.1
  target_policy_noise: 0.05
  tau: 0.005
  train_freq: 1
chainedform/Manipulator-v1:
  batch_size: 256
  buffer_size: 300000
  env_wrapper: chainedform.agents.rl.rl_zoo.residual_env
  gamma: 0.9
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 10000
  n_timesteps: 300000
  noise_std: 0.1
  noise_type: normal
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  target_noise_clip: 0.1
  target_policy_noise: 0.05
  tau: 0.005
  train_freq: 1
chainedform/Arm3Link-v1:
  batch_size: 256
  buffer_size: 300000
  env_wrapper:
  - chainedform.agents.rl.rl_zoo.residual_env:
      base: expert-theta
      gate: none
  gamma: 0.9
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 10000
  n_timesteps: 300000
  noise_std: 0.1
  noise_type: normal
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  target_noise_clip: 0.1
  target_policy_noise: 0.05
  tau: 0.005
  train_freq: 1
