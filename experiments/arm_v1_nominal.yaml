# The nominal arm's block of experiments/arm_v1_agents.yaml (see there): smaller perturbations (1e-3 fell
# below tvlqr on nominal's validation episodes, 1e-4 stayed at it) scored on 8 episodes, not 4.
ars:
  residual_base: tvlqr
  residual_history: 4
  n_envs: 1
  candidate_episodes: 8      # every candidate on the same 8 episodes: 32 000 steps an update
  n_delta: 4
  learning_rate: 1.0e-4
  delta_std: 1.0e-4
  reward: env
  n_timesteps: 128000        # 4 updates: 12-20 min a seed on 2 cores
  eval_freq: 32000           # every update
  n_eval_episodes: 10
  checkpoint_freq: 64000
