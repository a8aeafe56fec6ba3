#!/usr/bin/env bash
# The reproduction campaign of docs/reproduction.md on the paper's full budget, carried from machine to machine by
# each run's kept state (marl_agents.kept_state: a few MB a run, without the replay buffers, which are rebuilt by
# re-simulating the logged decisions). Table II is complete; this is Table I's first rows with the smooth_ego network
# (the one CPU network whose lifting teams learn to deliver: docs/reproduction.md's probes), the paper's SGD recipe.
# Two lanes run side by side, one process each with one PyTorch thread, one per core:
#   lane 1: lifting_4-small_empty-ours seed 0, the communication study's rescue_4-small_empty-ours runs (seeds 0
#           to 2 over the paper's perfect channel and over a radio that drops half the messages), lifting ours
#           seeds 1 and 2, lifting ours over that lossy radio, pushing_4-small_empty-ours seed 0 (started early, the
#           pushing probe), lifting ours seeds 3 and 4, then pushing ours seeds 1 and 2;
#   lane 2: lifting_4-small_empty-base seed 0, the study's rescue_4-small_empty-base runs (seeds 0 to 2: the line a
#           team without communication sets), lifting base seeds 1 to 4, then pushing_4-small_empty-base seeds 0
#           to 2;
# seed-major (seeds 0..2 of both first), so every method advances together, and the lifting row's five seeds before
# the pushing row's later ones (pushing seed 0 delivered no more than a random team for 110,000 decisions:
# docs/reproduction.md). The lanes never share an experiment, so
# never a run folder. The study's runs (docs/communication.md) keep roots of their own (RUNS_ROOT/radio/<radio>,
# benchmarks/runs/radio/<radio>, benchmarks/results/communication/trained/<radio>): the suite refuses a result of
# another method in place of the one asked for, and the tables never pool them with the paper's.
#
#     bash benchmarks/campaign.sh start [--take-over]   # run (or resume) both lanes in the background
#     bash benchmarks/campaign.sh start --lane 1        # only lane 1 (its core trained something else meanwhile)
#     bash benchmarks/campaign.sh pause                 # stop them cleanly: each run checkpoints, keeps, releases
#     bash benchmarks/campaign.sh status                # what runs, and each kept run's decision
#
# Where things live: run folders (with the 150 MB checkpoints, the fast path while the machine lives) under
# RUNS_ROOT (default ~/sim-runs/paper); each run's kept state under benchmarks/runs/<experiment>/<network>/seed_<s>/
# in this clone (commit it: git add benchmarks/runs benchmarks/results && git commit); results under
# benchmarks/results/paper. A run resumes from its checkpoint when its run folder is there, else from its kept state;
# its kept folder is removed when its result lands. Every run trains from a worktree of one commit
# (~/sim-campaign-<commit>), reading and writing this clone's benchmarks/runs and benchmarks/results, so that a
# commit made while the lanes run changes no run: a kept state resumes only under the commit that wrote it, and a
# run that starts afresh starts under the commit HEAD was at `start`. Each kept folder's claim.json names the
# machine that advances the run; `pause` releases the claims, and a run claimed by a machine that is gone (one that
# was not paused) is resumed only with --take-over.
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$(pwd)"
runs_root="${RUNS_ROOT:-$HOME/sim-runs/paper}"
keep_root="$repo/benchmarks/runs"
results="$repo/benchmarks/results/paper"
radio_results="$repo/benchmarks/results/communication/trained"
take_over=()
state_dir="$HOME/sim-runs"
network=smooth_ego
seeds=3  # the communication study's, a radio
lifting_seeds=5
pushing_seeds=3

run() {  # run NETWORK EXPERIMENT --seeds N
  local net="$1" tree
  shift
  tree="$(tree_for "$keep_root/$1")"
  # numerics=portable: the same numbers on every x86-64 CPU model, so a run moves from session to session (whose CPU
  # models differ) bit for bit; the pins must be set before Python starts (marl_agents.numerics).
  cd "$tree"  # no subshell: pause signals the lane's own children
  python -m marl_agents.numerics python -m benchmarks.paper --experiments "$@" network="$net" torch_threads=1 \
      numerics=portable --runs-root "$runs_root" --results "$results" --keep-root "$keep_root" "${take_over[@]}"
}
radio_run() {  # radio_run RADIO_NAME NETWORK EXPERIMENT --seeds N [env.communication=...]
  local name="$1" net="$2" tree
  shift 2
  tree="$(tree_for "$keep_root/radio/$name/$1")"
  cd "$tree"
  python -m marl_agents.numerics python -m benchmarks.paper --experiments "$@" network="$net" torch_threads=1 \
      numerics=portable --runs-root "$runs_root/radio/$name" --results "$radio_results/$name" \
      --keep-root "$keep_root/radio/$name" "${take_over[@]}"
}
keep_policies() {  # keep_policies RUNS RESULTS DEST: each finished run's (its result in RESULTS) config, episode log
  # and final policy, copied from its run folder under RUNS to DEST/<experiment>/<network>/seed_<s>/, in this clone:
  # the communication study evaluates them, and the run folders stay on this machine.
  local runs="$1" results="$2" dest="$3" result rel run to
  for result in "$results"/*/*/seed_*.json; do
    [ -f "$result" ] || continue
    rel="${result#"$results"/}"
    run="$runs/${rel%.json}"
    to="$dest/${rel%.json}"
    if [ -d "$to" ] || ! compgen -G "$run/policies/policy_*.pt" > /dev/null; then continue; fi
    mkdir -p "$to/policies"
    cp "$run/config.yaml" "$run/episodes.csv" "$to/"
    cp "$(find "$run/policies" -name 'policy_*.pt' | sort | tail -n 1)" "$to/policies/"
  done
}
study_runs="$repo/benchmarks/results/communication/runs"
keep_radio_policies() {  # keep_radio_policies RADIO_NAME
  keep_policies "$runs_root/radio/$1" "$radio_results/$1" "$study_runs/trained/$1"
}
lossy='env.communication={drop: 0.5}'
paper_run() {  # paper_run EXPERIMENT --seeds N: a Table I run of the campaign's network, its final policy then kept
  run "$network" "$@"
  keep_policies "$runs_root" "$results" "$study_runs/paper"  # every full-budget policy, for the study
}
lane_1() {
  paper_run lifting_4-small_empty-ours --seeds 1
  # Rescue trains the fast network (Table II's); three seeds a radio, all of one commit and portable numerics.
  radio_run perfect fast rescue_4-small_empty-ours --seeds "$seeds"
  keep_radio_policies perfect
  radio_run drop0.5 fast rescue_4-small_empty-ours --seeds "$seeds" "$lossy"
  keep_radio_policies drop0.5
  for s in 2 3; do  # --seeds N: seeds 0 to N-1, the finished ones skipped
    paper_run lifting_4-small_empty-ours --seeds "$s"
  done
  radio_run drop0.5 "$network" lifting_4-small_empty-ours --seeds 1 "$lossy"
  keep_radio_policies drop0.5
  paper_run pushing_4-small_empty-ours --seeds 1
  for s in $(seq 4 "$lifting_seeds"); do
    paper_run lifting_4-small_empty-ours --seeds "$s"
  done
  for s in $(seq 2 "$pushing_seeds"); do
    paper_run pushing_4-small_empty-ours --seeds "$s"
  done
}
lane_2() {
  paper_run lifting_4-small_empty-base --seeds 1
  radio_run perfect fast rescue_4-small_empty-base --seeds "$seeds"
  keep_radio_policies perfect
  for s in $(seq 2 "$lifting_seeds"); do
    paper_run lifting_4-small_empty-base --seeds "$s"
  done
  for s in $(seq 1 "$pushing_seeds"); do
    paper_run pushing_4-small_empty-base --seeds "$s"
  done
}

kept_commits() {  # kept_commits DIR: the commits that the kept states under DIR were written by, one a line
  # (the probes' kept states, under benchmarks/runs/probes, are not the campaign's); none where DIR is not there
  [ -d "$1" ] || return 0
  find "$1" -name kept_state.pt -not -path "$keep_root/probes/*" | sort | python -c '
import sys

import torch

for path in sys.stdin.read().split():
    print(torch.load(path, map_location="cpu", weights_only=True)["code"]["commit"])
'
}

worktree() {  # worktree COMMIT: the checkout of COMMIT the lanes run from, made once
  local tree="$HOME/sim-campaign-${1:0:12}"
  [ -d "$tree" ] || git -C "$repo" worktree add --detach "$tree" "$1" >&2
  echo "$tree"
}

fresh_tree=""  # set by start: the worktree of HEAD's commit then, where runs without a kept state start
tree_for() {  # tree_for DIR: the checkout that the run whose kept states would be under DIR (an experiment's) trains in
  local commits
  # A failure here must stop the lane (errexit does not reach into $(...)): else the run would train other code.
  if ! commits="$(kept_commits "$1" | sort -u)"; then
    echo "campaign: cannot read the kept states under $1 (is the package's Python environment active?)" >&2
    return 2
  fi
  if [ -z "$commits" ]; then
    echo "$fresh_tree"
  elif [ "$(echo "$commits" | wc -l)" -gt 1 ]; then
    echo "campaign: the kept states under $1 name several commits ($(echo "$commits" | tr '\n' ' '))" >&2
    return 2
  else
    worktree "$commits"
  fi
}

case "${1:-}" in
  start)
    shift
    lanes=(1 2)
    while [ $# -gt 0 ]; do
      case "$1" in
        --take-over) take_over=(--take-over) ;;
        --lane)
          if [ "${2:-}" != 1 ] && [ "${2:-}" != 2 ]; then
            echo "campaign: --lane takes 1 or 2, not '${2:-}'" >&2
            exit 2
          fi
          lanes=("$2")
          shift
          ;;
        *)
          echo "campaign: unknown option '$1' of start (valid: --take-over, --lane 1|2)" >&2
          exit 2
          ;;
      esac
      shift
    done
    for lane in "${lanes[@]}"; do  # a second copy of a lane would train the same run folders twice at once
      pid_file="$state_dir/lane_$lane.pid"
      if [ -f "$pid_file" ] && kill -0 "$(cat "$pid_file")" 2> /dev/null; then
        echo "campaign: lane $lane is already running (pid $(cat "$pid_file")); pause it first" >&2
        exit 2
      fi
    done
    mkdir -p "$runs_root" "$keep_root" "$state_dir"
    if ! kept="$(kept_commits "$keep_root" | sort | uniq -c)"; then
      echo "campaign: cannot read the kept states' commits (is the package's Python environment active?)" >&2
      exit 2
    fi
    fresh_tree="$(worktree "$(git rev-parse HEAD)")"
    echo "campaign: kept states in $keep_root, by commit: ${kept:-none}"
    echo "campaign: runs without a kept state start from $fresh_tree ($(git -C "$fresh_tree" rev-parse --short HEAD))"
    for lane in "${lanes[@]}"; do
      "lane_$lane" > "$runs_root/lane_$lane.log" 2>&1 &
      echo $! > "$state_dir/lane_$lane.pid"
      echo "campaign lane $lane running: log in $runs_root/lane_$lane.log"
    done
    ;;
  pause)
    # SIGINT to each training process: it finishes the decision, checkpoints, writes its kept state and releases
    # its claim (marl_agents.trainer), then the lane's loop is stopped with it.
    for lane in 1 2; do
      pid_file="$state_dir/lane_$lane.pid"
      [ -f "$pid_file" ] || continue
      lane_pid="$(cat "$pid_file")"
      pkill -INT -P "$lane_pid" -f "benchmarks.paper" || true
      while pgrep -P "$lane_pid" -f "benchmarks.paper" > /dev/null; do sleep 1; done
      kill "$lane_pid" 2> /dev/null || true
      rm -f "$pid_file"
    done
    echo "campaign paused; commit benchmarks/runs and benchmarks/results to carry it to the next machine"
    ;;
  status)
    for lane in 1 2; do
      pid_file="$state_dir/lane_$lane.pid"
      if [ -f "$pid_file" ] && kill -0 "$(cat "$pid_file")" 2> /dev/null; then echo "lane $lane: running"; else
        echo "lane $lane: not running"; fi
    done
    find "$keep_root" -path '*/seed_*/claim.json' -not -path "$keep_root/probes/*" | sort | while read -r claim; do
      echo "${claim#"$keep_root"/}: $(tr -d '\n' < "$claim")"
    done
    ;;
  *)
    echo "usage: bash benchmarks/campaign.sh start [--take-over] [--lane 1|2] | pause | status" >&2
    exit 2
    ;;
esac
