#!/usr/bin/env bash
# A test video muxed with podd's KLV into one MPEG-TS (STANAG 4609 style: H.264 + async KLV),
# one video frame per exposure, each frame stamped with its exposure's PTS, using only FFmpeg
# (Debian's ffmpeg/ffprobe) and coreutils.
#
#   podctl export --format ts-sync REC.mcap --out klv.ts
#   scripts/klv-video.sh klv.ts video+klv.ts [WIDTHxHEIGHT]
#
# The input must be the synchronous form (`ts-sync`: stream type 0x15, metadata AU cells):
# FFmpeg's TS muxer (libavformat/mpegtsenc.c) writes asynchronous KLV (stream_id 0xBD) without
# a PTS, so re-muxing `--format ts` would lose the time stamps; the synchronous form keeps them.
# The output carries the KLV synchronously too (FFmpeg writes its own AU cells), H.264 video.
#
# How the frames get the exposures' PTS: podd's TS stamps each KLV packet with
# PTS = floor(mid_gps_ns · 9 / 10⁵) mod 2³³ (daemon/src/klv/ts.rs). The script reads those PTS
# back with ffprobe, renders one `testsrc` frame per packet as a PNG, and sets each PNG's
# modification time to ceil(PTS · 10⁵ / 9) ns — a time that the image2 demuxer
# (`-ts_from_file 2`, nanosecond timestamps) gives back and the TS muxer rescales to exactly
# that PTS. `-copyts` keeps the input timestamps (video and KLV), `-fps_mode passthrough`
# keeps one frame per exposure (no frame rate conversion), `-enc_time_base 1/90000` lets the
# encoder keep the 90 kHz stamps, `-muxdelay 0 -muxpreload 0` stops the muxer shifting them.
# A live encoder does the same by stamping each frame from the exposure schedule with the
# formula above.
#
# Limits: a stream that crosses a PTS wrap (every 2³³ ticks, 26.5 h of GPS time) must be split
# first; H.264 without B-frames (`-bf 0`) keeps PTS = DTS.
set -euo pipefail
[ $# -ge 2 ] || { echo "usage: $0 KLV.ts OUT.ts [WIDTHxHEIGHT]" >&2; exit 2; }
in=$1
out=$2
size=${3:-640x360}
for t in ffmpeg ffprobe; do
  command -v "$t" >/dev/null || { echo "$t not found: apt-get install ffmpeg" >&2; exit 1; }
done
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

ffprobe -v error -select_streams d -show_entries packet=pts -of csv=p=0 "$in" \
  | tr -d ' \r' | cut -d, -f1 | grep -v '^$' > "$work/pts.txt"
n=$(wc -l < "$work/pts.txt")
[ "$n" -gt 0 ] || { echo "$in: no KLV packets" >&2; exit 1; }

ffmpeg -v error -f lavfi -i "testsrc=size=$size:rate=25" -frames:v "$n" "$work/f%06d.png"
i=0
while read -r pts; do
  case $pts in
    '' | *[!0-9]*) echo "$in: packet $((i + 1)) has no PTS ($pts)" >&2; exit 1 ;;
  esac
  i=$((i + 1))
  ns=$(((pts * 100000 + 8) / 9))
  touch -d "@$((ns / 1000000000)).$(printf %09d $((ns % 1000000000)))" \
    "$work/$(printf 'f%06d.png' "$i")"
done < "$work/pts.txt"

ffmpeg -y -v error -copyts \
  -f image2 -ts_from_file 2 -i "$work/f%06d.png" \
  -i "$in" \
  -map 0:v -map 1:d \
  -c:v libx264 -bf 0 -pix_fmt yuv420p -fps_mode passthrough -enc_time_base 1/90000 \
  -c:d copy \
  -muxdelay 0 -muxpreload 0 -f mpegts "$out"
echo "$out: $n video frames and $n KLV packets" >&2
