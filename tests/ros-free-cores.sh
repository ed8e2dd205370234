#!/usr/bin/env bash
# The core libraries know nothing of ROS: for each of them, none of the DDS, async-runtime,
# command-line or progress-bar crates may be in its normal dependency tree. Prints the path
# that pulls one in and fails, or prints one line per core crate.
set -euo pipefail
cd "$(dirname "$0")/.."

cores=(lfgp-core lfgp-sim lfgp-policy lfgp-learner lfgp-bags lfgp-expert lfgp-report lfgp-lerobot)
forbidden=(ros2-client rustdds tokio futures mio clap indicatif)

errors=$(mktemp)
trap 'rm -f "$errors"' EXIT
status=0
for crate in "${cores[@]}"; do
    for name in "${forbidden[@]}"; do
        # `cargo tree -i` prints the inverted tree from $name up to $crate, or fails with "did
        # not match any packages" when $name is not in $crate's tree at all. Any other failure
        # is a failure of this check.
        if tree=$(cargo tree --locked -e normal -p "$crate" -i "$name" 2>"$errors"); then
            echo "$crate depends on $name, through:"
            echo "$tree" | sed 's/^/    /'
            status=1
        elif ! grep -q "did not match any packages" "$errors"; then
            echo "cannot check $crate for $name:"
            cat "$errors"
            exit 2
        fi
    done
    echo "$crate: checked for ${forbidden[*]}"
done
exit "$status"
