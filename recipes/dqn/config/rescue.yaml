# Table II: search and rescue with 4 rescue robots, base vs ours.
# Run: python recipes/dqn/dqn.py --config recipes/dqn/config/rescue.yaml [--experiments ...] [--seeds ...] [key=value ...]
# Every experiment's schedule (budget, warm-up, gamma, train frequency) comes from its name; `train` overrides
# any TrainConfig field for every run (see marl_agents/config.py).

family: rescue
runs_root: runs/rescue
seeds: [0]
train:
  network: paper      # the paper's ResNet-18 FCN; use network=fast on a CPU
  num_workers: 8      # env worker processes, as in the reference
  device: auto
evaluate:
  episodes: 20
experiments:
  - rescue_4-small_empty-base
  - rescue_4-large_empty-base
  - rescue_4-small_empty-ours
  - rescue_4-large_empty-ours
