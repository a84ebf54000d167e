# The residuals over tvlqr on the full arm with drawn starts and targets (chainedform/Arm3Link-v1) on
# damping, trained and shipped by experiments/arm_v1_agents.py (nominal: arm_v1_nominal.yaml). The block
# is the package's ARS block of chainedform/configs/arm3link.yaml with these keys changed; PPO's block
# (experiments/over_tvlqr_arm.yaml's, 80k steps in 7 min on 2 cores) did not beat tvlqr on
# nominal's validation episodes, and ARS steps about 4x faster.
ars:
  residual_base: tvlqr
  residual_history: 4        # the last 4 tracking errors and inputs
  n_envs: 1                  # no native vector env (n_envs > 1 needs one)
  candidate_episodes: 4      # every candidate of an update on the same 4 episodes, new ones each update
  n_delta: 4                 # 8 candidates: 32 episodes, 16 000 steps an update
  learning_rate: 1.0e-3      # 1e-2 (the manipulator's) fell below tvlqr on validation; 1e-3 rose on damping's
  delta_std: 1.0e-3
  reward: env
  n_timesteps: 128000        # 8 updates: 7-18 min a seed on 2 cores
  eval_freq: 32000           # every 2 updates
  n_eval_episodes: 10
  checkpoint_freq: 64000
