#!/usr/bin/env python3
"""NovAtel's EDIE decoding a NovAtel file, for scripts/bench-decode.sh.

Every frame is decoded by EDIE's FileParser into its Python message object (header and body
fields); the count per type goes to stderr at the end, so the work cannot be skipped. With
--json each decoded message is also converted by EDIE to its JSON text, one per line on stdout.
"""
import collections
import sys

from novatel_edie import oem


def main():
    args = sys.argv[1:]
    as_json = "--json" in args
    path = [a for a in args if a != "--json"][0]
    counts = collections.Counter()
    out = sys.stdout.buffer
    for m in oem.FileParser(path):
        counts[type(m).__name__] += 1
        if as_json and isinstance(m, oem.Message):
            out.write(m.to_json().message)
            out.write(b"\n")
    print(dict(counts), file=sys.stderr)


if __name__ == "__main__":
    try:
        main()
    except BrokenPipeError:  # `| head`: the reader has seen enough
        sys.exit(0)
