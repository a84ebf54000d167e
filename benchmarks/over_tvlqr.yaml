# The residual over tvlqr (issue 9), trained by benchmarks/over_tvlqr.py: the shipped PPO block of
# chainedform/configs/manipulator.yaml, with these keys changed.
ppo:
  residual_base: tvlqr     # both inputs gated in (tvlqr corrects every coordinate)
  residual_history: 3      # the last 3 tracking errors and inputs: a parameter error shows over samples, not in one
  log_std_init: -3.0       # exploration std 0.05·s = 0.15 m/s²: tvlqr's errors are ~1e-3, the expert's ~1e-2
  n_timesteps: 300000
  eval_freq: 40000
  n_eval_episodes: 10
