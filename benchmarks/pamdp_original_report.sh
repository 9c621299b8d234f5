#!/bin/bash
# docs/pamdp-original.md's reports: ours (runs/ENV-paper/bester-mpdqn) beside the original
# (runs/pamdp-original/ENV[-ABLATION]/seed-*), every run cut at a budget AT that all of them
# have reached (benchmarks/pamdp_original.py truncate; AT = 20000 is the whole run, final
# evaluation of 1000 episodes). The original's seeds are packed into
# docs/results/pamdp-original/ENV-AT.npz (committed), then unpacked beside ours.
#   benchmarks/pamdp_original_report.sh ENV AT [ABLATION...]      e.g. platform 3000 act-after
# TAG=NAME names a second set of runs at the same budget (packs ENV[-ABLATION]-AT-NAME.npz,
# report docs/results/ENV-original-AT-NAME), so that an earlier set's packs stay as they are.
# SEEDS="0 1 2 3 4" takes only those seeds of the original (default: every seed-* there), so
# that seeds still short of AT can stay where they are. Where runs/pamdp-original/ENV is not on
# this machine, the committed pack is the original's side.
set -eu
cd "$(dirname "$0")/.."
env=$1 at=$2
shift 2
tag=${TAG:+-$TAG}
work=runs/pamdp-compare/$env-$at$tag
rm -rf "$work"
for name in "" "$@"; do
  src=runs/pamdp-original/$env${name:+-$name}
  packed=docs/results/pamdp-original/$env${name:+-$name}-$at$tag.npz
  if [ ! -d "$src" ] && [ -f "$packed" ]; then
    # The original's runs are not on this machine (a new one): its committed pack stands.
    echo "$src: not here; the original's seeds come from $packed" >&2
  else
    if [ -n "${SEEDS:-}" ]; then
      seeds=()
      for s in $SEEDS; do seeds+=("$src/seed-$s"); done
    else
      seeds=("$src"/seed-*)
    fi
    for seed in "${seeds[@]}"; do
      .venv/bin/python benchmarks/pamdp_original.py truncate "$seed" --at "$at" \
        --out "$work/cut${name:+-$name}/$(basename "$seed")" > /dev/null
    done
    .venv/bin/python benchmarks/pamdp_original.py pack "$work/cut${name:+-$name}" --to "$packed"
  fi
  .venv/bin/python benchmarks/pamdp_original.py unpack "$packed" \
    --out "$work/report/original-mpdqn${name:+-$name}" > /dev/null
done
.venv/bin/python benchmarks/pamdp_original.py truncate "runs/$env-paper/bester-mpdqn" --at "$at" \
  --out "$work/report/bester-mpdqn" > /dev/null
out=docs/results/$env-original-$at$tag
.venv/bin/pdgn report "$work/report" --out "$out"
