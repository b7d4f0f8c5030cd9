#!/usr/bin/env python3
"""Decode podd's ST 0601 packets with two independent decoders, klvdata and pymisb, and compare
every tag with the value podd encoded (protocols/tests/klv_decoders.rs writes the inputs).

Usage: klv_decoders.py DIR   (DIR/packets.bin: the packets back to back; DIR/expected.json: per
packet, {tag: {"kind": "f"|"s"|"t"|"u"|"sec", "v": value, "tol": tolerance}}).
Prints one JSON summary on stdout; exits 1 if any packet or value disagrees.
"""
import datetime
import json
import sys

try:
    import klvdata
    import klvdata.common
    import pymisb.klvdata.common
    import pymisb.klvdata.misb0601  # registers the ST 0601 parsers with pymisb's StreamParser
    from pymisb.klvdata.streamparser import StreamParser as PymisbStreamParser
except ImportError as e:  # the Rust test turns this into a failure with the message
    print(json.dumps({"error": f"missing module: {e}"}))
    sys.exit(2)

EPOCH = datetime.datetime(1970, 1, 1, tzinfo=datetime.timezone.utc)


def value_of(el):
    v = getattr(el, "value", None)
    return getattr(v, "value", v)


def check(name, parser, checksum, data, expected):
    out = {"packets": 0, "checksums_valid": 0, "compared": 0, "not_decoded": set(),
           "worst_err_over_tol": 0.0, "failures": []}
    packets = list(parser(data))
    out["packets"] = len(packets)
    if len(packets) != len(expected):
        out["failures"].append(f"{len(packets)} packets decoded, {len(expected)} written")
    for i, (pkt, exp) in enumerate(zip(packets, expected)):
        raw = bytes(pkt)
        if checksum(raw) == raw[-2:]:
            out["checksums_valid"] += 1
        else:
            out["failures"].append(f"packet {i}: checksum {raw[-2:].hex()} != {checksum(raw).hex()}")
        for tag, e in exp.items():
            el = pkt.items.get(bytes([int(tag)]))
            if el is None:
                out["failures"].append(f"packet {i}: tag {tag} missing")
                continue
            if type(el).__name__ == "UnknownElement":
                out["not_decoded"].add(int(tag))
                continue
            kind, want = e["kind"], e["v"]
            try:
                if kind == "f":
                    got = float(value_of(el))
                    err = abs(got - want)
                    tol = e["tol"]
                    out["worst_err_over_tol"] = max(out["worst_err_over_tol"], err / tol if tol else 0.0)
                    ok = err <= tol
                elif kind == "s":
                    got = str(value_of(el))
                    ok = got == want
                elif kind == "t":
                    got = (value_of(el) - EPOCH) // datetime.timedelta(microseconds=1)
                    ok = abs(got - want) <= e["tol"]
                elif kind == "u":
                    got = int(round(float(value_of(el))))
                    ok = got == want
                elif kind == "sec":  # klvdata decodes the classification (tag 1) of tag 48
                    sub = el.items.get(b"\x01")
                    got = value_of(sub)[0] if sub is not None else None
                    ok = got == want
                else:
                    got, ok = None, False
            except Exception as ex:  # a decoder that raises on a value is a failure, not a crash
                got, ok = repr(ex), False
            out["compared"] += 1
            if not ok:
                out["failures"].append(f"packet {i}: tag {tag} {name} gives {got!r}, podd encoded {want!r}")
    out["not_decoded"] = sorted(out["not_decoded"])
    return out


def main():
    d = sys.argv[1]
    data = open(f"{d}/packets.bin", "rb").read()
    expected = json.load(open(f"{d}/expected.json"))
    summary = {
        "klvdata": check("klvdata", klvdata.StreamParser, klvdata.common.packet_checksum, data, expected),
        "pymisb": check("pymisb", PymisbStreamParser, pymisb.klvdata.common.packet_checksum, data, expected),
    }
    print(json.dumps(summary))
    sys.exit(1 if any(s["failures"] for s in summary.values()) else 0)


if __name__ == "__main__":
    main()
