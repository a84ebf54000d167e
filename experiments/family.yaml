# The residual for the whole family of plants (scenario `family`), with history features, over tvlqr with
# tvlqr-tuned's family weights (the strongest non-oracle policy on family's validation episodes; a
# config names a base without settings, so the command line gives them):
#   chainedform train --env Manipulator-v0 --scenario family --algo ars \
#       --base tvlqr:Q=1.0:R=0.1:Qf=10000000.0 --config experiments/family.yaml --seed S --out runs/family/sS
# (the shipped manipulator-family-ars-over-tvlqr is seed 2 of 0-2, the best on validation; with --base tvlqr
# the same config trains over tvlqr's default weights). Evaluated by experiments/family_residual.py. Each
# block is the package's block of chainedform/configs/manipulator.yaml with these keys changed.
ars:
  residual_base: tvlqr       # overridden by --base above
  residual_history: 4        # the last 4 tracking errors and inputs: family's delay holds up to 3 inputs in flight
  n_envs: 32
  candidate_episodes: 32     # every candidate of an update on the same 32 plants, new ones each update
  n_delta: 8                 # 16 candidates: 512 episodes, 256 000 steps an update
  learning_rate: 1.0e-2
  delta_std: 1.0e-2
  reward: env                # the log of the terminal distance, position and velocity (the default weights:
                             # the success tolerance is on both)
  n_timesteps: 3840000       # 15 updates: 5-6 min a seed on 2 cores
  eval_freq: 256000          # every update
  n_eval_episodes: 20        # family's episodes differ widely: 20 validation episodes, not 10
  checkpoint_freq: 1280000
ppo:                         # experiments/over_tvlqr.yaml's PPO residual with family's history: on family its
  residual_base: tvlqr       # validation return fell below tvlqr's over 600k steps (and with learning_rate
  residual_history: 4        # 3e-5, log_std_init -4, 64 sub-envs), so the family residual is searched by ARS
  log_std_init: -3.0
  gamma: 0.99
  gae_lambda: 0.95
  n_timesteps: 600000
  eval_freq: 40000
  n_eval_episodes: 20
