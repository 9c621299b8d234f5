#!/bin/bash
# The long runs of docs/pamdp-original.md, one after another, niced, one core each; rerun the
# same command to go on: a finished run is skipped, an interrupted one resumes from its last
# checkpoint (every 500 episodes; ours: every 2000). Two such streams at most on 2 cores.
#   benchmarks/pamdp_original_runs.sh "orig platform 0" "orig goal 0" "ours platform" ...
# "orig ENV SEED [STOP [FLAG]]": cycraig/MP-DQN's MP-DQN, 20 000 episodes (or up to episode STOP,
#   0 = all, to go on later) -> runs/pamdp-original/ENV/seed-SEED; FLAG an ablation of
#   pamdp_original.py (--act-after-update, --time-limit-bootstraps; --our-env, --our-env64 and
#   --our-agent run in .venv-hybrid, make install-hybrid) -> runs/pamdp-original/ENV-FLAG/
# "ours ENV": bester-mpdqn, paper preset, seeds 0-9 -> runs/ENV-paper/bester-mpdqn
# Needs .venv (make install), .venv-orig (make install-original) and the checkouts in
# MPDQN_REPO, GYM_PLATFORM_REPO, GYM_GOAL_REPO. Logs: runs/logs/.
set -u
cd "$(dirname "$0")/.."
mkdir -p runs/logs
export OMP_NUM_THREADS=1
for job in "$@"; do
  set -- $job
  case "$1" in
    orig)
      name=$2${5:+-${5#--}}
      out=runs/pamdp-original/$name/seed-$3
      if [ -f "$out/summary.json" ]; then echo "$out: finished, skipped"; continue; fi
      stop=${4:-0}
      [ "$stop" = 0 ] && stop=
      venv=.venv-orig
      case "${5:-}" in --our-*) venv=.venv-hybrid ;; esac  # ours beside theirs: jax too
      /usr/bin/time -f "wall %e s" nice -n 10 $venv/bin/python benchmarks/pamdp_original.py \
        train --env "$2" --seed "$3" --out "$out" ${stop:+--stop-at "$stop"} ${5:-} \
        >> "runs/logs/orig-$name-$3.log" 2>&1 ;;
    ours)
      XLA_FLAGS="--xla_cpu_multi_thread_eigen=false" /usr/bin/time -f "wall %e s" nice -n 10 \
        .venv/bin/pdgn experiment --env "$2" --preset paper --seeds 10 --algos bester-mpdqn \
        --no-progress --no-report >> "runs/logs/ours-$2.log" 2>&1 ;;
    *) echo "unknown job: $job (orig ENV SEED | ours ENV)" >&2; exit 2 ;;
  esac
  echo "$job: exit $?"
done
