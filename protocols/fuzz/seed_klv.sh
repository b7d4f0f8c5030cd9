#!/bin/sh
# Seed the klv corpus from the public KLV vectors (read in place, never committed).
#   protocols/fuzz/seed_klv.sh [corpus-dir]     (default: protocols/fuzz/corpus/klv)
set -eu
here=$(cd "$(dirname "$0")" && pwd)
data=${PODD_TESTDATA:-$here/../../../shared/testdata}/klv
out=${1:-$here/corpus/klv}
mkdir -p "$out"
for f in "$data"/*.bin; do
    [ -f "$f" ] || continue
    cp "$f" "$out/$(basename "$f")"
done
echo "seeded $(ls "$out" | wc -l) inputs into $out"
