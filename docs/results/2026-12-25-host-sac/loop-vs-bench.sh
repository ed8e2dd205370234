#!/bin/bash
# The in-process loop against the bare update after the host pass, as on 24 Dec
# (docs/results/2026-12-24-update-threads/loop-vs-bench.sh): bench learner at 64/64 on one thread,
# then the shortened LfGP run of that day (short.yaml: 2,000 warm-up steps, then 5,000 steps
# with one update each) on an expert bag of the quick start's, alternating, three times.
# Usage: loop-vs-bench.sh LFGP BAG (BAG: an expert bag of the quick start, e.g. runs/quickstart/expert_bag)
set -e
bin=$1 bag=$2
mkdir -p runs/loop
sed "s#expert_bags: \[runs/quickstart/expert_bag\]#expert_bags: [$bag]#; s#out_dir: runs/loop-timing#out_dir: runs/loop/timing#" \
  docs/results/2026-12-24-update-threads/short.yaml > runs/loop/short.yaml
for rep in 1 2 3; do
  echo "# rep $rep $(date -u +%T) load=$(cut -d' ' -f1-3 /proc/loadavg)"
  "$bin" bench learner --method lfgp --hidden 64 --disc-hidden 64 --batch 64 --threads 1 --rounds 3 2>&1 | tail -1
  rm -rf runs/loop/timing
  "$bin" launch runs/loop/short.yaml 2>&1 | grep "^launch method"
done
