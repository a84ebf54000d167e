# The residual PPO over tvlqr on every scenario where the model is wrong, three training
# seeds each, every trial scored on the same 100 held-out episodes as tvlqr itself: the table
# "Residuals over tvlqr, as a sweep" of docs/results.md is this sweep's sweep.md (one row per scenario).
#   chainedform sweep --config examples/sweep-over-tvlqr.yaml --out results/sweep-over-tvlqr --max-concurrent 1
env: Manipulator-v0             # -v0: the sweep whose results results/reference holds (0.2.0); -v1 is the default
scenario: [mismatch, actuator, damping, noisy, impulse, theta-error+damping+mismatch+noisy]
algo: ppo
base: tvlqr
seeds: 3
config: ../experiments/over_tvlqr.yaml    # the shipped PPO block with the over-tvlqr keys changed
evaluation:
  episodes: 100
  seed: 10000
max_failures: 1
