#!/bin/sh
# Build the podd Debian package (podd, podctl, their man pages, the unit, the configuration,
# sysusers.d and udev files; see [package.metadata.deb] in daemon/Cargo.toml) from binaries
# already built, with cargo-deb (`cargo install cargo-deb --version 3.8.0 --locked`).
#
#   packaging/build-deb.sh [--profile release|dev] [--output DIR]
#
# Build the binaries first, as the package should carry them — the production daemon has no
# simulator: `cargo build --release -p podd --no-default-features --bins`. The man pages come
# from each binary's own clap command (`BIN --generate-man-pages DIR`, clap_mangen).
# podsim is not in the package (a bench tool, not the pod's); its man page is written beside
# the others (target/PROFILE/man/podsim*.1) when target/PROFILE/podsim exists.
set -eu
cd "$(dirname "$0")/.."
profile=release
output=target/debian
while [ $# -gt 0 ]; do
    case "$1" in
        --profile) profile=$2; shift 2 ;;
        --output) output=$2; shift 2 ;;
        *) echo "usage: $0 [--profile release|dev] [--output DIR]" >&2; exit 2 ;;
    esac
done
case "$profile" in
    dev) dir=debug ;;
    *) dir=$profile ;;
esac
bin="${CARGO_TARGET_DIR:-target}/$dir"
for b in podd podctl; do
    [ -x "$bin/$b" ] || { echo "$bin/$b not built (cargo build --profile $profile -p podd --no-default-features --bins)" >&2; exit 1; }
done
man="$bin/man"
rm -rf "$man"
mkdir -p "$man"
"$bin/podd" --generate-man-pages "$man"
"$bin/podctl" --generate-man-pages "$man"
if [ -x "$bin/podsim" ]; then
    "$bin/podsim" --generate-man-pages "$man" >/dev/null
fi
gzip -9n "$man"/*
# --no-build: package exactly the binaries above; --strip: debug info out of the package.
cargo deb -p podd --no-build --profile "$profile" --strip --output "$output"
