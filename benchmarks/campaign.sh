#!/usr/bin/env bash
# The reproduction campaign of docs/reproduction.md, resumable: Table II (rescue_4, both rooms, ours and base) with
# 5 seeds, then Table I's headline row (lifting_4-large_doors, ours and base) with 3 seeds, all on the paper's full
# budget with the fast network. Seed-major, so every method advances together; a finished run is skipped and an
# interrupted one resumes from its checkpoint, so run it again after any interruption.
#
#     bash benchmarks/campaign.sh [RUNS_ROOT]        (default ~/sim-runs/paper; results in benchmarks/results/paper)
#
# One process at a time, each with one PyTorch thread: two processes on two cores, or PyTorch threads beside other
# work, make every update wait (see marl_agents.trainer.learner_threads).
set -euo pipefail
runs_root="${1:-$HOME/sim-runs/paper}"
cd "$(dirname "$0")/.."
run() {
  python -m benchmarks.paper --experiments "$@" network=fast torch_threads=1 --runs-root "$runs_root" \
      --results benchmarks/results/paper
}
for seeds in 1 2 3 4 5; do
  run rescue_4-small_empty-ours rescue_4-small_empty-base rescue_4-large_empty-ours rescue_4-large_empty-base \
      --seeds "$seeds"
done
for seeds in 1 2 3; do
  run lifting_4-large_doors-ours lifting_4-large_doors-base --seeds "$seeds"
done
python -m benchmarks.tables
