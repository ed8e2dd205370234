#!/bin/bash
# The in-process loop against the bare update at the quick start's sizes (64 units, batch 64,
# one update thread), alternating: bench learner, then the shortened quick-start LfGP (short.yaml:
# 2,000 warm-up steps, then 5,000 steps with one update each), three times.
# Run from the repository root after `cargo build --release -p lfgp` and one quick start (for
# runs/quickstart/expert_bag).
set -e
for rep in 1 2 3; do
  echo "# rep $rep $(date -u +%T) load=$(cut -d' ' -f1-3 /proc/loadavg)"
  target/release/lfgp bench learner --method lfgp --hidden 64 --disc-hidden 64 --batch 64 --threads 1 --rounds 3 2>&1 | tail -1
  rm -rf runs/loop-timing
  target/release/lfgp launch docs/results/2026-12-24-update-threads/short.yaml 2>&1 | grep "^launch method"
done
