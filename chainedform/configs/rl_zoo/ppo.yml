# rl-baselines3-zoo hyperparameters of residual PPO agents, keyed by env id:
#   python -m rl_zoo3.train --algo ppo --env chainedform/Manipulator-v1 --gym-packages chainedform \
#     --conf-file chainedform/configs/rl_zoo/ppo.yml
# Derived from chainedform/configs/*.yaml by chainedform.agents.rl.rl_zoo.zoo_hyperparameters; do not
# edit, rewrite with `python -m chainedform.agents.rl.rl_zoo` (tests/test_zoo.py checks they agree).
# Left out (see rl_zoo.NOT_IN_ZOO): actor_delay, actor_learning_rate, eval_freq, n_eval_episodes, checkpoint_freq, normalize_episodes.
chainedform/ChainedForm-v0:
  batch_size: 2000
  clip_range: 0.2
  ent_coef: 0.0
  env_wrapper: chainedform.agents.rl.rl_zoo.residual_env
  gae_lambda: 0.9
  gamma: 0.9
  learning_rate: 0.0001
  n_envs: 16
  n_epochs: 5
  n_steps: 500
  n_timesteps: 3000000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-2.0)
chainedform/Manipulator-v0:
  batch_size: 2000
  clip_range: 0.2
  ent_coef: 0.0
  env_wrapper: chainedform.agents.rl.rl_zoo.residual_env
  gae_lambda: 0.9
  gamma: 0.9
  learning_rate: 0.0001
  n_envs: 16
  n_epochs: 5
  n_steps: 500
  n_timesteps: 3000000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-2.0)
chainedform/Arm3Link-v0:
  batch_size: 500
  clip_range: 0.2
  ent_coef: 0.0
  env_wrapper:
  - chainedform.agents.rl.rl_zoo.residual_env:
      base: expert-theta
      gate: none
  gae_lambda: 0.9
  gamma: 0.9
  learning_rate: 0.0001
  n_envs: 1
  n_epochs: 5
  n_steps: 2000
  n_timesteps: 3000000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-2.0)
chainedform/ChainedForm-v1:
  batch_size: 2000
  clip_range: 0.2
  ent_coef: 0.0
  env_wrapper: chainedform.agents.rl.rl_zoo.residual_env
  gae_lambda: 0.9
  gamma: 0.9
  learning_rate: 0.0001
  n_envs: 16
  n_epochs: 5
  n_steps: 500
  n_timesteps: 3000000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-2.0)
chainedform/Manipulator-v1:
  batch_size: 2000
  clip_range: 0.2
  ent_coef: 0.0
  env_wrapper: chainedform.agents.rl.rl_zoo.residual_env
  gae_lambda: 0.9
  gamma: 0.9
  learning_rate: 0.0001
  n_envs: 16
  n_epochs: 5
  n_steps: 500
  n_timesteps: 3000000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-2.0)
chainedform/Arm3Link-v1:
  batch_size: 500
  clip_range: 0.2
  ent_coef: 0.0
  env_wrapper:
  - chainedform.agents.rl.rl_zoo.residual_env:
      base: expert-theta
      gate: none
  gae_lambda: 0.9
  gamma: 0.9
  learning_rate: 0.0001
  n_envs: 1
  n_epochs: 5
  n_steps: 2000
  n_timesteps: 3000000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-2.0)
