#!/usr/bin/env bash
# The reproduction campaign of docs/reproduction.md, resumable, all on the paper's full budget: Table II with the fast
# network, Table I's headline row with fast_fullview (fast's lifting_4 runs collapse into a dither that avoids
# collisions, in small_empty too; fast_fullview's did later; whether either learns the row within the full budget is
# open: docs/reproduction.md). A lifting_4 run takes 4 to 6 hours of a core without native bfloat16, so the row needs
# a machine that keeps ~/sim-runs between sessions. Two lanes run side by side, one process each with one PyTorch
# thread, one per core:
#   lane 1: Table II (rescue_4, both rooms, ours and base) with 5 seeds, then lifting_4-large_doors-base with 3;
#   lane 2: lifting_4-large_doors-ours with 3 seeds.
# The lanes never share an experiment, so never a run folder. Within a lane the order is seed-major, so every method
# advances together; a finished run is skipped and an interrupted one resumes from its checkpoint, so run it again
# after any interruption.
#
#     bash benchmarks/campaign.sh [RUNS_ROOT]        (default ~/sim-runs/paper; results in benchmarks/results/paper)
#
# One PyTorch thread per process: two threads beside other work make every update wait (see
# marl_agents.trainer.learner_threads), while two one-thread processes on two cores each keep their speed alone
# (measured: rescue_4-large_empty at 21.9 decisions/s beside a lifting_4 run, 17 to 19 alone).
set -euo pipefail
runs_root="${1:-$HOME/sim-runs/paper}"
mkdir -p "$runs_root"
runs_root="$(cd "$runs_root" && pwd)"  # absolute: the lanes run from the repository root
cd "$(dirname "$0")/.."
run() {  # run NETWORK EXPERIMENT... --seeds N
  local network="$1"
  shift
  python -m benchmarks.paper --experiments "$@" network="$network" torch_threads=1 --runs-root "$runs_root" \
      --results benchmarks/results/paper
}
lane_1() {
  for seeds in 1 2 3 4 5; do
    run fast rescue_4-small_empty-ours rescue_4-small_empty-base rescue_4-large_empty-ours \
        rescue_4-large_empty-base --seeds "$seeds"
  done
  for seeds in 1 2 3; do
    run fast_fullview lifting_4-large_doors-base --seeds "$seeds"
  done
}
lane_2() {
  for seeds in 1 2 3; do
    run fast_fullview lifting_4-large_doors-ours --seeds "$seeds"
  done
}
lane_1 > "$runs_root/lane_1.log" 2>&1 &
first=$!
lane_2 > "$runs_root/lane_2.log" 2>&1 &
second=$!
echo "campaign lanes running: logs in $runs_root/lane_1.log and $runs_root/lane_2.log"
status=0
wait "$first" || status=$?
wait "$second" || status=$?
[ "$status" -eq 0 ] || { echo "a campaign lane failed (exit $status): see its log" >&2; exit "$status"; }
python -m benchmarks.tables
