# rl-baselines3-zoo hyperparameters of residual SAC agents, keyed by env id:
#   python -m rl_zoo3.train --algo sac --env chainedform/Manipulator-v1 --gym-packages chainedform \
#     --conf-file chainedform/configs/rl_zoo/sac.yml
# Derived from chainedform/configs/*.yaml by chainedform.agents.rl.rl_zoo.zoo_hyperparameters; do not
# edit, rewrite with `python -m chainedform.agents.rl.rl_zoo` (tests/test_zoo.py checks they agree).
# Left out (see rl_zoo.NOT_IN_ZOO): actor_delay, actor_learning_rate, eval_freq, n_eval_episodes, checkpoint_freq, normalize_episodes.
chainedform/ChainedForm-v0:
  batch_size: 256
  buffer_size: 300000
  ent_coef: auto_0.01
  env_wrapper: chainedform.agents.rl.rl_zoo.residual_env
  gamma: 0.9
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 10000
  n_timesteps: 300000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  tau: 0.005
  train_freq: 1
chainedform/Manipulator-v0:
  batch_size: 256
  buffer_size: 300000
  ent_coef: auto_0.01
  env_wrapper: chainedform.agents.rl.rl_zoo.residual_env
  gamma: 0.9
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 10000
  n_timesteps: 300000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  tau: 0.005
  train_freq: 1
chainedform/Arm3Link-v0:
  batch_size: 256
  buffer_size: 300000
  ent_coef: auto_0.01
  env_wrapper:
  - chainedform.agents.rl.rl_zoo.residual_env:
      base: expert-theta
      gate: none
  gamma: 0.9
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 10000
  n_timesteps: 300000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  tau: 0.005
  train_freq: 1
chainedform/ChainedForm-v1:
  batch_size: 256
  buffer_size: 300000
  ent_coef: auto_0.01
  env_wrapper: chainedform.agents.rl.rl_zoo.residual_env
  gamma: 0.9
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 10000
  n_timesteps: 300000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  tau: 0.005
  train_freq: 1
chainedform/Manipulator-v1:
  batch_size: 256
  buffer_size: 300000
  ent_coef: auto_0.01
  env_wrapper: chainedform.agents.rl.rl_zoo.residual_env
  gamma: 0.9
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 10000
  n_timesteps: 300000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  tau: 0.005
  train_freq: 1
chainedform/Arm3Link-v1:
  batch_size: 256
  buffer_size: 300000
  ent_coef: auto_0.01
  env_wrapper:
  - chainedform.agents.rl.rl_zoo.residual_env:
      base: expert-theta
      gate: none
  gamma: 0.9
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 10000
  n_timesteps: 300000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  tau: 0.005
  train_freq: 1
