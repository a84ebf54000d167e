# A smoke sweep: 2 scenarios x 2 training seeds = 4 Ray Tune trials of a few thousand steps each
# (tiny networks, short budgets: it checks the machinery, it does not train useful agents).
#   chainedform sweep --config examples/sweep-smoke.yaml --out results/sweep-smoke --max-concurrent 2
env: Manipulator-v1
scenario: [nominal, theta-error]
algo: ppo
base: expert
seeds: 2
hyperparameters:          # keys of chainedform/configs/manipulator.yaml (ppo), overriding it
  n_timesteps: 2000
  n_envs: 4
  n_steps: 250            # 1000 steps per update
  batch_size: 250
  n_epochs: 1
  policy_kwargs:
    net_arch: [16]
  normalize: false
  eval_freq: 1000         # a validation evaluation, and a checkpoint, every update
  n_eval_episodes: 2
  checkpoint_freq: 1000
evaluation:
  episodes: 10            # held-out episodes per trial (and for the base), from seed 10000
max_failures: 1
