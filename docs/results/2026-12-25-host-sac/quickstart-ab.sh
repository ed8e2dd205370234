#!/bin/sh
# The README's quick start (embedded defaults) with main before this change (HEAD) and with this
# change (NEW), back to back, on the same machine. Usage: quickstart-ab.sh HEAD NEW OUTDIR
head=$1 new=$2 out=$3
mkdir -p "$out"
for which in head new; do
  eval bin=\$$which
  echo "# $(date -u +%FT%TZ) $which load: $(cut -d' ' -f1-3 /proc/loadavg)"
  rm -rf "$out/$which"
  /usr/bin/time -f "wall_s=%e" "$bin" launch --out "$out/$which" > "$out/$which.out" 2> "$out/$which.err"
  tail -1 "$out/$which.out"; tail -1 "$out/$which.err"
done
echo "# $(date -u +%FT%TZ) done"
