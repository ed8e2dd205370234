#!/bin/sh
# The SAC losses in a fused host pass, measured against the two mains before it, alternating
# run by run: OLD (f60f292, main before the learner work: the base of the "today"),
# HEAD (143da39, main before this change) and NEW (this change), at 64/64, 128/128 and paper
# size, one thread and two, then NEW's two threads against one at paper size.
# Usage: series.sh OLD HEAD NEW OUTDIR PAIRS   (release builds of the three)
old=$1 head=$2 new=$3 out=$4 pairs=${5:-3}
header() { echo "# $(date -u +%FT%TZ) $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2) load: $(cut -d' ' -f1-3 /proc/loadavg)"; }
run() { # run SIZE BATCH THREADS
  i=0
  while [ $i -lt "$pairs" ]; do
    for which in old head new; do
      eval bin=\$$which
      line=$($bin bench learner --method lfgp --hidden "$1" --disc-hidden "$1" --batch "$2" --threads "$3" --rounds 2 2>/dev/null | tail -1)
      echo "hidden=$1 batch=$2 threads=$3 code=$which $line"
    done
    i=$((i + 1))
  done
}
{ header; for t in 1 2; do run 64 64 $t; run 128 128 $t; done; } > "$out/small.txt" 2>&1
pairs=2
{ header; for t in 1 2; do run 256 256 $t; done; } > "$out/paper.txt" 2>&1
{
  header
  "$new" bench learner --method lfgp --threads 2 --rounds 3 2>&1 | grep -E "round|^learner"
} > "$out/threads.txt" 2>&1
