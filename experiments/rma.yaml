# The RMA residual on Manipulator-v1 `family`: experiments/v1_agents.yaml's ARS residual (history features, 32 plants
# per update) over tvlqr-tuned, with the episode's true plant vector last in its observation (residual_plant),
# run at evaluation with the shipped adaptation module's estimate in its place. Three seeds:
#   python experiments/rma.py train      # seeds 0, 1, 2 at once (one process each)
#   python experiments/rma.py ship       # the best seed on validation, named with its estimator
ars:
  residual_base: tvlqr-tuned
  residual_history: 4        # the last 4 tracking errors and inputs
  residual_plant: true       # the privileged plant vector (9 entries) ends the observation
  n_envs: 32
  candidate_episodes: 32     # every candidate of an update on the same 32 episodes, new ones each update
  n_delta: 8                 # 16 candidates: 512 episodes, 256 000 steps an update
  learning_rate: 1.0e-2
  delta_std: 1.0e-2
  reward: env
  n_timesteps: 1280000       # 5 updates: 2 cores shared with 6 other engineers, three seeds at once: ~30 min a seed
  eval_freq: 256000          # every update
  n_eval_episodes: 20
  checkpoint_freq: 1280000
