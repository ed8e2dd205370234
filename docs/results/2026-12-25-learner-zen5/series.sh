#!/bin/sh
# The learner's figures re-measured on a second CPU (25 Dec 2026): OLD (f60f292, main before the
# learner work) against NEW, alternating run by run, at 64/64 and 128/128 (three pairs) and paper
# size (two pairs), one thread and two; then NEW's two threads against one, update by update.
# Usage: series.sh OLD NEW OUTDIR   (from the repository root, with release builds of both)
old=$1 new=$2 out=$3
measure=docs/results/2026-12-24-batched-heads/measure.sh
SIZES="64 64,128 128" sh $measure "$old" "$new" 3 > "$out/small.txt" 2>&1
SIZES="256 256" sh $measure "$old" "$new" 2 > "$out/paper.txt" 2>&1
{
  echo "# $(date -u +%FT%TZ) load: $(cut -d' ' -f1-3 /proc/loadavg)"
  "$new" bench learner --method lfgp --threads 2 --rounds 3 2>&1 | grep -E "round|^learner"
} > "$out/threads.txt" 2>&1
