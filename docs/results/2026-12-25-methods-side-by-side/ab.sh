#!/bin/sh
# The quick start (seed 1) with its three methods one at a time, then two at a time, with the
# same release binary, back to back. Usage, from the repository root: ab.sh [LFGP] [OUTDIR]
bin=${1:-target/release/lfgp} out=${2:-runs/qs-lanes}
mkdir -p "$out"
for lanes in 1 2; do
  echo "# $(date -u +%FT%TZ) lanes=$lanes load: $(cut -d' ' -f1-3 /proc/loadavg)"
  rm -rf "$out/l$lanes"
  /usr/bin/time -f "wall_s=%e" "$bin" launch --out "$out/l$lanes" --ros-args -p launch:parallel_runs:=$lanes \
    > "$out/l$lanes.out" 2> "$out/l$lanes.err"
  tail -1 "$out/l$lanes.out"; tail -1 "$out/l$lanes.err"
done
for m in lfgp dac multitask_bc; do
  for f in eval.csv actor.safetensors; do
    cmp -s "$out/l1/$m/$f" "$out/l2/$m/$f" && echo "$m/$f: the same" || echo "$m/$f: DIFFERS"
  done
done
echo "# $(date -u +%FT%TZ) done"
