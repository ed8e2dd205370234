#!/usr/bin/env bash
# Back-to-back timings of the redesign against the main it started from, on one machine.
#   measure.sh OLD_COMMIT NEW_COMMIT   (run from a scratch directory; clones this repository)
# 1. `.ci/run` on a fresh clone of each (fresh target directory and venv; crates and pip
#    packages already in the machine's caches);
# 2. `cargo build --release --locked -p lfgp` into a fresh target directory for each;
# 3. `lfgp bench sim|dds|bag|learner|loop` with both release binaries, alternating, three rounds.
set -u
repo=${REPO:-$(git -C "$(dirname "$0")" rev-parse --show-toplevel)}
old=$1 new=$2
timed() { local name=$1; shift; local s; s=$(date +%s.%N); "$@" >"$name.log" 2>&1; local rc=$?
  echo "$name rc=$rc seconds=$(echo "$(date +%s.%N) - $s" | bc) start=$(date -u -d @"${s%.*}" +%H:%M:%S) load=$(cut -d' ' -f1-3 /proc/loadavg)" >>times.txt; }
for which in old new; do rm -rf "ci-$which"; git clone -q "$repo" "ci-$which"; git -C "ci-$which" checkout -q "${!which}"; done
timed ci-old bash -c "cd ci-old && CI=true bash .ci/run"
timed ci-new bash -c "cd ci-new && CI=true bash .ci/run"
timed rel-new bash -c "cd ci-new && CARGO_TARGET_DIR=$PWD/rel-new-target cargo build --release --locked -p lfgp"
timed rel-old bash -c "cd ci-old && CARGO_TARGET_DIR=$PWD/rel-old-target cargo build --release --locked -p lfgp"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
for round in 1 2 3; do
  for which in old new; do
    for b in sim dds bag learner loop; do
      line=$(ROS_DOMAIN_ID=$((40 + round)) timeout 300 "rel-$which-target/release/lfgp" bench "$b" 2>/dev/null | tail -1)
      echo "round=$round build=$which bench=$b load=$(cut -d' ' -f1 /proc/loadavg) $line" >>bench.txt
    done
  done
done
