#!/bin/sh
# Looped heads (OLD binary) against batched heads (NEW binary), alternating run by run, at the
# quick start's sizes (64 units, batch 64), at 128 units with batch 128 and at paper size, one
# thread and two. Usage: [SIZES="64 64,128 128,256 256"] [THREADS="1 2"] measure.sh OLD NEW PAIRS > raw.txt
old=$1 new=$2 pairs=${3:-3}
sizes=${SIZES:-64 64,128 128,256 256}
thread_counts=${THREADS:-1 2}
echo "# $(date -u +%FT%TZ) $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2) load: $(cut -d' ' -f1-3 /proc/loadavg)"
IFS=,
for size in $sizes; do
  IFS=' '
  set -- $size
  for threads in $thread_counts; do
    i=0
    while [ $i -lt "$pairs" ]; do
      for which in old new; do
        bin=$old; [ $which = new ] && bin=$new
        line=$($bin bench learner --method lfgp --hidden "$1" --disc-hidden "$1" --batch "$2" --threads "$threads" --rounds 2 2>/dev/null | tail -1)
        echo "hidden=$1 batch=$2 threads=$threads heads=$which $line"
      done
      i=$((i + 1))
    done
  done
done
