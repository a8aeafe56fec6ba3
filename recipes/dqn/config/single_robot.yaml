# The 1-robot base experiments (the paper's single-agent reference points).
# Run: python recipes/dqn/dqn.py --config recipes/dqn/config/single_robot.yaml [--experiments ...] [--seeds ...] [key=value ...]
# Every experiment's schedule (budget, warm-up, gamma, train frequency) comes from its name; `train` overrides
# any TrainConfig field for every run (see marl_agents/config.py).

family: single_robot
runs_root: runs/single_robot
seeds: [0]
train:
  network: paper      # the paper's ResNet-18 FCN; use network=fast on a CPU
  num_workers: 8      # env worker processes, as in the reference
  device: auto
evaluate:
  episodes: 20
experiments:
  - lifting_1-small_empty-base
  - lifting_1-small_divider-base
  - lifting_1-large_empty-base
  - lifting_1-large_doors-base
  - lifting_1-large_tunnels-base
  - lifting_1-large_rooms-base
  - pushing_1-small_empty-base
  - pushing_1-small_divider-base
  - pushing_1-large_empty-base
  - rescue_1-small_empty-base
  - rescue_1-large_empty-base
