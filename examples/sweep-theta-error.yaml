# The shipped residual PPO (chainedform/configs/manipulator.yaml, block ppo: 16 native sub-envs,
# 8000 steps per update) on theta-error over 3 training seeds, each scored on the same 100 held-out
# episodes. Reduced: 400k steps per seed instead of the shipped 3M (2/15), so that the whole sweep
# fits in about 25 min on one core of a shared 2-core machine; docs/sweeps.md has its table.
#   chainedform sweep --config examples/sweep-theta-error.yaml --out results/sweep-theta-error --max-concurrent 1
env: Manipulator-v0             # -v0: the sweep whose results results/reference holds (0.2.0); -v1 is the default
scenario: theta-error
algo: ppo
base: expert
seeds: 3
hyperparameters:
  n_timesteps: 400000     # the shipped config: 3000000
evaluation:
  episodes: 100
  seed: 10000
max_failures: 1
