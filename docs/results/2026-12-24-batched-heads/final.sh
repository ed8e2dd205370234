#!/bin/sh
# The figures of 24 Dec 2026 for batched heads: OLD (main before) against NEW (batched heads,
# allocator thresholds, Estrin tanh, batched multitask BC), then NEW against PyTorch.
# Usage: final.sh OLD NEW OUTDIR
old=$1 new=$2 out=$3
here=$(dirname "$0")
SIZES="64 64,128 128" "$here/measure.sh" "$old" "$new" 4 > "$out/final-small.txt" 2>&1
SIZES="256 256" "$here/measure.sh" "$old" "$new" 3 > "$out/final-paper.txt" 2>&1
{
  echo "# $(date -u +%FT%TZ) $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2) load: $(cut -d' ' -f1-3 /proc/loadavg)"
  for i in 1 2 3; do
    for which in old new; do
      bin=$old; [ $which = new ] && bin=$new
      echo "heads=$which $($bin bench learner --method bc --rounds 2 2>/dev/null | tail -1)"
    done
  done
} > "$out/final-bc.txt" 2>&1
{
  echo "# $(date -u +%FT%TZ) load: $(cut -d' ' -f1-3 /proc/loadavg)"
  for threads in 1 2; do
    "$new" bench learner --method lfgp --vs-torch --threads $threads --rounds 4 2>&1 | grep -E "round|^learner"
  done
} > "$out/final-torch.txt" 2>&1
