# Table I: foraging with homogeneous and heterogeneous 4-robot teams, no intention maps (base) vs spatial intention maps (ours).
# Run: python recipes/dqn/dqn.py --config recipes/dqn/config/foraging.yaml [--experiments ...] [--seeds ...] [key=value ...]
# Every experiment's schedule (budget, warm-up, gamma, train frequency) comes from its name; `train` overrides
# any TrainConfig field for every run (see marl_agents/config.py).

family: foraging
runs_root: runs/foraging
seeds: [0]
train:
  network: paper      # the paper's ResNet-18 FCN; use network=fast on a CPU
  num_workers: 8      # env worker processes, as in the reference
  device: auto
evaluate:
  episodes: 20
experiments:
  - lifting_4-small_empty-base
  - lifting_4-small_divider-base
  - lifting_4-large_empty-base
  - lifting_4-large_doors-base
  - lifting_4-large_tunnels-base
  - lifting_4-large_rooms-base
  - pushing_4-small_empty-base
  - pushing_4-small_divider-base
  - pushing_4-large_empty-base
  - lifting_2_pushing_2-large_empty-base
  - lifting_2_pushing_2-large_doors-base
  - lifting_2_pushing_2-large_rooms-base
  - lifting_2_throwing_2-large_empty-base
  - lifting_2_throwing_2-large_doors-base
  - lifting_4-small_empty-ours
  - lifting_4-small_divider-ours
  - lifting_4-large_empty-ours
  - lifting_4-large_doors-ours
  - lifting_4-large_tunnels-ours
  - lifting_4-large_rooms-ours
  - pushing_4-small_empty-ours
  - pushing_4-small_divider-ours
  - pushing_4-large_empty-ours
  - lifting_2_pushing_2-large_empty-ours
  - lifting_2_pushing_2-large_doors-ours
  - lifting_2_pushing_2-large_rooms-ours
  - lifting_2_throwing_2-large_empty-ours
  - lifting_2_throwing_2-large_doors-ours
