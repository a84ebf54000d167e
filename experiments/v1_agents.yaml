# The shipped -v1 residuals (Manipulator-v1: drawn starts, targets and magnitudes), one per scenario that
# had a shipped agent in 0.2.0, each over the strongest base it can take (tvlqr with the scenario's
# tvlqr-tuned weights on -v1, chainedform/configs/chosen/Manipulator-v1.json), three seeds each:
#   python experiments/v1_agents.py train      # every scenario x seeds 0, 1, 2, one after the other
#   python experiments/v1_agents.py ship       # the best seed on validation of each, into chainedform/pretrained
# The block is experiments/family.yaml's ARS (history features, 32 plants per update) with fewer updates.
ars:
  residual_base: tvlqr       # overridden by --base
  residual_history: 4        # the last 4 tracking errors and inputs
  n_envs: 32
  candidate_episodes: 32     # every candidate of an update on the same 32 episodes, new ones each update
  n_delta: 8                 # 16 candidates: 512 episodes, 256 000 steps an update
  learning_rate: 1.0e-2
  delta_std: 1.0e-2
  reward: env
  n_timesteps: 2560000       # 10 updates
  eval_freq: 256000          # every update
  n_eval_episodes: 20
  checkpoint_freq: 1280000
