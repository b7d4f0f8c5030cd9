#!/usr/bin/env bash
# The soak benchmark (issue 17): podd --config against a live `podsim run` at 10x the nominal
# rig's rates (POS 2 kHz, SYNC 2 kHz, 250 fps, GNSS 10 Hz; ~8,800 input messages a second) for
# 10 minutes, with 50 slow clients (?WATCH json, never read) and one reading watcher. Prints a
# table (stderr) and a JSON summary (stdout, and $OUT): podd's CPU, RSS slope and max, exposures
# lost against podsim's truth and the recording, EO latency p50/p99/max, context switches per
# message, the load average. Options go to the program (daemon/benches/soak.rs), e.g.
#   scripts/bench-soak.sh --duration-s 120          # a short run
#   scripts/bench-soak.sh --scale 1                 # the nominal rig, for comparison
#   scripts/bench-soak.sh --keep /tmp/soak          # keep config, logs, recording, truth
# The machine's load is part of the result: run it on a quiet machine, or read the load average
# it prints.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p podd --bin podd -p podsim --bin podsim
target=${CARGO_TARGET_DIR:-target}
out=${OUT:-${TMPDIR:-/tmp}/podd-bench-soak.json}
cargo bench -q -p podd --bench soak -- --podsim "$target/release/podsim" --out "$out" "$@"
echo "summary: $out" >&2
