# Table III: lifting teams with every comparison encoding of intention (base and ours come from foraging.yaml).
# Run: python recipes/dqn/dqn.py --config recipes/dqn/config/comparisons.yaml [--experiments ...] [--seeds ...] [key=value ...]
# Every experiment's schedule (budget, warm-up, gamma, train frequency) comes from its name; `train` overrides
# any TrainConfig field for every run (see marl_agents/config.py).

family: comparisons
runs_root: runs/comparisons
seeds: [0]
train:
  network: paper      # the paper's ResNet-18 FCN; use network=fast on a CPU
  num_workers: 8      # env worker processes, as in the reference
  device: auto
evaluate:
  episodes: 20
experiments:
  - lifting_4-small_empty-binary
  - lifting_4-small_divider-binary
  - lifting_4-large_empty-binary
  - lifting_4-large_doors-binary
  - lifting_4-large_tunnels-binary
  - lifting_4-large_rooms-binary
  - lifting_4-small_empty-line
  - lifting_4-small_divider-line
  - lifting_4-large_empty-line
  - lifting_4-large_doors-line
  - lifting_4-large_tunnels-line
  - lifting_4-large_rooms-line
  - lifting_4-small_empty-circle
  - lifting_4-small_divider-circle
  - lifting_4-large_empty-circle
  - lifting_4-large_doors-circle
  - lifting_4-large_tunnels-circle
  - lifting_4-large_rooms-circle
  - lifting_4-small_empty-spatial
  - lifting_4-small_divider-spatial
  - lifting_4-large_empty-spatial
  - lifting_4-large_doors-spatial
  - lifting_4-large_tunnels-spatial
  - lifting_4-large_rooms-spatial
  - lifting_4-small_empty-nonspatial
  - lifting_4-small_divider-nonspatial
  - lifting_4-large_empty-nonspatial
  - lifting_4-large_doors-nonspatial
  - lifting_4-large_tunnels-nonspatial
  - lifting_4-large_rooms-nonspatial
  - lifting_4-small_empty-history
  - lifting_4-small_divider-history
  - lifting_4-large_empty-history
  - lifting_4-large_doors-history
  - lifting_4-large_tunnels-history
  - lifting_4-large_rooms-history
  - lifting_4-small_empty-predicted
  - lifting_4-small_divider-predicted
  - lifting_4-large_empty-predicted
  - lifting_4-large_doors-predicted
  - lifting_4-large_tunnels-predicted
  - lifting_4-large_rooms-predicted
  - lifting_4-small_empty-predicted_with_history
  - lifting_4-small_divider-predicted_with_history
  - lifting_4-large_empty-predicted_with_history
  - lifting_4-large_doors-predicted_with_history
  - lifting_4-large_tunnels-predicted_with_history
  - lifting_4-large_rooms-predicted_with_history
