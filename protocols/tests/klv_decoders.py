#!/usr/bin/env python3
"""Decode podd's ST 0601 packets with two independent decoders, klvdata and pymisb, and compare
every tag with the value podd encoded (protocols/tests/klv_decoders.rs writes the inputs).

Usage: klv_decoders.py DIR   (DIR/packets.bin: the packets back to back; DIR/expected.json: per
ST 0601 packet, {tag: {"kind": "f"|"s"|"t"|"u"|"sec", "v": value, "tol": tolerance}}).
The stream may also hold other sets (podd follows each ST 0601 packet with its ST 1107 packet
when `[outputs.klv] st1107` is on): they are split off here by their 16-byte key and BER length
(SMPTE 336), counted by set in "sets", and only the ST 0601 packets go to the decoders, which
know no other set. Prints one JSON summary on stdout; exits 1 if any packet or value disagrees
or the stream does not split into whole packets.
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

# Universal Labels (16 bytes) of the sets podd writes.
ST0601 = bytes.fromhex("060e2b34020b01010e01030101000000")
ST1107 = bytes.fromhex("060e2b34020b01010e01030322000000")


def split(data):
    """The packets of a KLV byte stream by SMPTE 336 framing (16-byte key, BER length), or an
    error string where the stream does not split into whole packets."""
    out, i = [], 0
    while i < len(data):
        if len(data) - i < 17:
            return out, f"{len(data) - i} trailing bytes at offset {i}"
        n = data[i + 16]
        j = i + 17
        if n & 0x80:
            k = n & 0x7F
            if k == 0 or k > 8 or j + k > len(data):
                return out, f"bad BER length at offset {i}"
            n = int.from_bytes(data[j:j + k], "big")
            j += k
        if j + n > len(data):
            return out, f"packet at offset {i} runs past the end"
        out.append(data[i:j + n])
        i = j + n
    return out, None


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
    stream = open(f"{d}/packets.bin", "rb").read()
    expected = json.load(open(f"{d}/expected.json"))
    packets, err = split(stream)
    sets = {}
    for p in packets:
        name = {ST0601: "st0601", ST1107: "st1107"}.get(p[:16], p[:16].hex())
        sets[name] = sets.get(name, 0) + 1
    data = b"".join(p for p in packets if p[:16] == ST0601)
    summary = {
        "sets": sets,
        "split_error": err,
        "klvdata": check("klvdata", klvdata.StreamParser, klvdata.common.packet_checksum, data, expected),
        "pymisb": check("pymisb", PymisbStreamParser, pymisb.klvdata.common.packet_checksum, data, expected),
    }
    print(json.dumps(summary))
    failed = err is not None or any(
        s["failures"] for s in summary.values() if isinstance(s, dict) and "failures" in s)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
