#!/bin/sh
# Paper size, one thread: looped heads (OLD) and batched heads (NEW) alternating, PAIRS times.
old=$1 new=$2 pairs=${3:-6}
echo "# $(date -u +%FT%TZ) $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2) load: $(cut -d' ' -f1-3 /proc/loadavg)"
i=0
while [ $i -lt "$pairs" ]; do
  for which in old new; do
    bin=$old; [ $which = new ] && bin=$new
    echo "heads=$which $($bin bench learner --method lfgp --threads 1 --rounds 1 --updates 15 2>/dev/null | tail -1)"
  done
  i=$((i + 1))
done
