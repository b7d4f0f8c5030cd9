#!/usr/bin/env bash
# Whole-process decode speed, side by side in ONE hyperfine run, CPU time (user + sys) compared:
# - podctl decode vs gpsd's gpsdecode on the same ~50 MB NMEA file: the gpsd regression logs of
#   ../shared/testdata (header comments stripped) concatenated until it reaches 50 MB;
# - podctl decode (writing its JSON lines) vs NovAtel's EDIE (novatel-edie from PyPI, in a venv
#   under $TMPDIR) decoding every frame to its message objects without JSON, and with JSON, on a
#   ~100 MB NovAtel file: the OEM7 captures of ../shared/testdata (novatel_oem7_driver_*.gps)
#   concatenated until it reaches 100 MB.
# Prints the ratios (issue 18, goal 4: >= 30x gpsdecode, >= 5x EDIE without JSON).
# RUNS (default 5) sets the runs per command; PODCTL_BEFORE=path/to/an/older/podctl adds its two
# decodes to the same run (before/after figures).
set -euo pipefail
cd "$(dirname "$0")/.."
testdata=${PODD_TESTDATA:-../shared/testdata}
work=${TMPDIR:-/tmp}/podd-bench-decode
mkdir -p "$work"
big=$work/gpsd-50MB.nmea
if [ ! -s "$big" ]; then
  one=$work/one.nmea
  : > "$one"
  for f in "$testdata"/nmea/*.log; do grep -av '^#' "$f" >> "$one" || true; done
  : > "$big"
  while [ "$(stat -c %s "$big")" -lt 50000000 ]; do cat "$one" >> "$big"; done
fi
nov=$work/oem7-100MB.gps
if [ ! -s "$nov" ]; then
  one=$work/one.gps
  cat "$testdata"/novatel/novatel_oem7_driver_*.gps > "$one"
  : > "$nov"
  while [ "$(stat -c %s "$nov")" -lt 100000000 ]; do cat "$one" >> "$nov"; done
fi
venv=$work/edie-venv
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import novatel_edie' 2>/dev/null; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q novatel-edie==2.10.11
fi
cargo build --release -q -p podd --bin podctl
command -v gpsdecode >/dev/null || { echo "gpsdecode not found: apt-get install gpsd-tools" >&2; exit 1; }
command -v hyperfine >/dev/null || { echo "hyperfine not found: apt-get install hyperfine" >&2; exit 1; }
ls -l "$big" "$nov"
edie="$venv/bin/python -W ignore scripts/edie-decode.py"
before=()
if [ -n "${PODCTL_BEFORE:-}" ]; then
  before=(-n "before: podctl decode nmea" "$PODCTL_BEFORE decode --format nmea $big > /dev/null"
    -n "before: podctl decode novatel" "$PODCTL_BEFORE decode --format novatel $nov > /dev/null")
fi
hyperfine --warmup 1 --runs "${RUNS:-5}" --export-json "$work/hyperfine.json" \
  -n gpsdecode "gpsdecode < $big > /dev/null" \
  -n "podctl decode nmea" "target/release/podctl decode --format nmea $big > /dev/null" \
  -n "edie, no JSON" "$edie $nov > /dev/null 2>&1" \
  -n "edie, JSON" "$edie --json $nov > /dev/null 2>&1" \
  -n "podctl decode novatel" "target/release/podctl decode --format novatel $nov > /dev/null" \
  "${before[@]}"
python3 - "$work/hyperfine.json" "$(stat -c %s "$big")" "$(stat -c %s "$nov")" <<'PY'
import json, sys
res = {r["command"]: r for r in json.load(open(sys.argv[1]))["results"]}
cpu = {k: r["user"] + r["system"] for k, r in res.items()}
size = {k: int(sys.argv[2]) for k in cpu if k == "gpsdecode" or "nmea" in k}
for k in cpu:
    size.setdefault(k, int(sys.argv[3]))
print("\nCPU time (user + sys, mean of the runs), whole process:")
for k, t in cpu.items():
    print(f"  {k:32s} {t:7.3f} s  {size[k] / t / 1e6:7.1f} MB/s")
print(f"podctl / gpsdecode (NMEA, 50 MB):                 {cpu['gpsdecode'] / cpu['podctl decode nmea']:5.1f}x  (goal 30x)")
print(f"podctl with JSON / EDIE without JSON (100 MB):    {cpu['edie, no JSON'] / cpu['podctl decode novatel']:5.1f}x  (goal 5x)")
print(f"podctl with JSON / EDIE with JSON (100 MB):       {cpu['edie, JSON'] / cpu['podctl decode novatel']:5.1f}x")
if "before: podctl decode nmea" in cpu:
    print(f"before: podctl / gpsdecode:                       {cpu['gpsdecode'] / cpu['before: podctl decode nmea']:5.1f}x")
    print(f"before: podctl with JSON / EDIE without JSON:     {cpu['edie, no JSON'] / cpu['before: podctl decode novatel']:5.1f}x")
PY
