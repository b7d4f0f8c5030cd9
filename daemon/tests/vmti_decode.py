#!/usr/bin/env python3
"""An ST 0903 VMTI decoder written from the public MISB documents, independent of podd's code:
it reads podd's ST 0601 packets and the VMTI local set nested in their tag 74.

Neither of the PyPI decoders the suite installs reads ST 0903 as the standard defines it:
klvdata 0.0.3 declares ST 0601 tag 74 as a mapped element without a range and raises
(TypeError) on any packet that carries it; pymisb 2.0.2 keeps tag 74 as an unknown element, and
its own standalone "ST 0903" parser uses a tag table that is not ST 0903's (its tag 2 is a
latitude, where ST 0903's is the precision time stamp). So this script decodes, from:

* SMPTE ST 336: 16-byte Universal Label keys, BER short/long lengths;
* MISB ST 0107: BER-OID tags (7 bits per byte, high bit = more);
* MISB ST 0601: the 16-bit running-sum checksum (tag 1, over the whole packet up to its own two
  value bytes), tag 2 (8-byte MISP µs), tags 16/17 (HFOV/VFOV: uint16 mapped onto 0..180°),
  tag 74 (the VMTI local set's items, no key, no checksum);
* MISB ST 1201: IMAPB (bPow = ceil(log2(b − a)), dPow = 8·L − 1, sF = 2^(dPow − bPow),
  sR = 2^(bPow − dPow), zOffset = sF·a − floor(sF·a) when a < 0 < b; x = sR·(y − zOffset) + a;
  a value with its top bit set is a special value, reported as its name);
* MISB ST 0903.6: the VMTI LS tags 2–12 and 101 (VTarget series: BER length + pack; a pack
  starts with the BER-OID target id), the VTarget pack tags 1 (centroid pixel number), 5
  (confidence), 6 (target history), 17 (location pack: lat IMAPB(−90, 90, 4), lon
  IMAPB(−180, 180, 4), HAE IMAPB(−900, 19000, 2), σ east/north/up IMAPB(0, 650, 2), ρ e-n, e-u,
  n-u IMAPB(−1, 1, 2)), 104 (VTracker LS: 1 track UUID 16 bytes, 2 detection status, 3/4
  start/end time 8-byte MISP µs, 6 algorithm, 7 confidence, 10 velocity pack: east/north/up
  IMAPB(−900, 900, 2), σ IMAPB(0, 650, 2), ρ IMAPB(−1, 1, 2)).

A standalone ST 0903 packet (its own key, checksum tag 1 last, e.g. jMISB's test vector) gives
{"set": "st0903", "checksum_ok", "vmti": {...}}; the VTarget pack's bounding box (tags 2, 3) is
read too.

Usage: vmti_decode.py PACKETS.bin  → one JSON array on stdout, one object per ST 0601 packet:
{"checksum_ok", "ts_us", "hfov_deg", "vfov_deg", "vmti": null | {...header..., "targets": [...]},
"unknown": [tags]} — every tag this script does not know is listed in an "unknown" list at its
level (the Rust test requires them empty). Malformed input is reported as {"error": ...}.
"""
import json
import math
import sys

ST0601 = bytes.fromhex("060e2b34020b01010e01030101000000")
ST0903 = bytes.fromhex("060e2b34020b01010e01030306000000")


def ber_length(b, i):
    n = b[i]
    if n < 0x80:
        return n, i + 1
    k = n & 0x7F
    if k == 0 or k > 8 or i + 1 + k > len(b):
        raise ValueError(f"bad BER length at {i}")
    return int.from_bytes(b[i + 1:i + 1 + k], "big"), i + 1 + k


def ber_oid(b, i):
    v = 0
    for _ in range(10):
        if i >= len(b):
            raise ValueError("truncated BER-OID")
        c = b[i]
        i += 1
        v = (v << 7) | (c & 0x7F)
        if c < 0x80:
            return v, i
    raise ValueError("BER-OID too long")


def items(b):
    """(tag, value) of a local set with BER-OID tags and BER lengths."""
    out, i = [], 0
    while i < len(b):
        tag, i = ber_oid(b, i)
        n, i = ber_length(b, i)
        if i + n > len(b):
            raise ValueError(f"tag {tag}: {n} bytes, {len(b) - i} left")
        out.append((tag, b[i:i + n]))
        i += n
    return out


def imapb(a, bb, v):
    L = len(v)
    y = int.from_bytes(v, "big")
    if v[0] & 0x80:
        return {0xC8: "+inf", 0xE8: "-inf", 0xE0: "below", 0xE1: "above"}.get(v[0], "nan")
    bpow = math.ceil(math.log2(bb - a))
    dpow = 8 * L - 1
    sf = 2.0 ** (dpow - bpow)
    sr = 2.0 ** (bpow - dpow)
    z = sf * a - math.floor(sf * a) if a < 0 < bb else 0.0
    return sr * (y - z) + a


def uint(v):
    return int.from_bytes(v, "big")


def triple(a, bb, v, at):
    return [imapb(a, bb, v[at + 2 * k:at + 2 * k + 2]) for k in range(3)]


def location(v):
    if len(v) not in (10, 16, 22):
        raise ValueError(f"location pack of {len(v)} bytes")
    d = {"lat": imapb(-90, 90, v[0:4]), "lon": imapb(-180, 180, v[4:8]),
         "hae": imapb(-900, 19000, v[8:10])}
    if len(v) >= 16:
        d["sigma"] = triple(0, 650, v, 10)
    if len(v) == 22:
        d["rho"] = triple(-1, 1, v, 16)
    return d


def velocity(v):
    if len(v) not in (6, 12, 18):
        raise ValueError(f"velocity pack of {len(v)} bytes")
    d = {"enu": triple(-900, 900, v, 0)}
    if len(v) >= 12:
        d["sigma"] = triple(0, 650, v, 6)
    if len(v) == 18:
        d["rho"] = triple(-1, 1, v, 12)
    return d


def vtracker(v):
    d, unknown = {}, []
    for tag, x in items(v):
        if tag == 1:
            if len(x) != 16:
                raise ValueError("track id is not 16 bytes")
            d["uuid"] = x.hex()
        elif tag == 2:
            d["status"] = uint(x)
        elif tag == 3:
            d["start_us"] = uint(x)
        elif tag == 4:
            d["end_us"] = uint(x)
        elif tag == 6:
            d["algorithm"] = x.decode("utf-8")
        elif tag == 7:
            d["confidence"] = uint(x)
        elif tag == 10:
            d["velocity"] = velocity(x)
        else:
            unknown.append(tag)
    d["unknown"] = unknown
    return d


def vtarget(pack):
    tid, i = ber_oid(pack, 0)
    d, unknown = {"id": tid}, []
    for tag, x in items(pack[i:]):
        if tag == 1:
            d["pixel"] = uint(x)
        elif tag in (2, 3):
            d["bbox_top_left" if tag == 2 else "bbox_bottom_right"] = uint(x)
        elif tag == 5:
            d["confidence"] = uint(x)
        elif tag == 6:
            d["history"] = uint(x)
        elif tag == 17:
            d["location"] = location(x)
        elif tag == 104:
            d["tracker"] = vtracker(x)
        else:
            unknown.append(tag)
    d["unknown"] = unknown
    return d


def vmti(v, standalone=False):
    d, unknown = {}, []
    names = {2: "ts_us", 4: "version", 5: "total", 6: "reported", 7: "frame", 8: "width",
             9: "height"}
    for tag, x in items(v):
        if tag == 1 and standalone:
            continue  # the standalone set's checksum, checked by the caller
        if tag in names:
            d[names[tag]] = uint(x)
        elif tag in (3, 10):
            d["system" if tag == 3 else "sensor"] = x.decode("utf-8")
        elif tag in (11, 12):
            d["hfov" if tag == 11 else "vfov"] = imapb(0, 180, x)
        elif tag == 101:
            ts, i = [], 0
            while i < len(x):
                n, i = ber_length(x, i)
                ts.append(vtarget(x[i:i + n]))
                i += n
            d["targets"] = ts
        else:
            unknown.append(tag)
    d["unknown"] = unknown
    return d


def checksum(p):
    s = 0
    for i, c in enumerate(p[:-2]):
        s += c << (8 * ((i + 1) % 2))
    return s & 0xFFFF


def packet(p):
    n, i = ber_length(p, 16)
    body = p[i:i + n]
    out = {"checksum_ok": checksum(p) == int.from_bytes(p[-2:], "big"), "vmti": None}
    for tag, x in items(body):
        if tag == 2:
            out["ts_us"] = uint(x)
        elif tag in (16, 17):
            out["hfov_deg" if tag == 16 else "vfov_deg"] = uint(x) * 180.0 / 65535.0
        elif tag == 74:
            out["vmti"] = vmti(x)
    return out


def main():
    data = open(sys.argv[1], "rb").read()
    out, i = [], 0
    try:
        while i < len(data):
            n, j = ber_length(data, i + 16)
            p = data[i:j + n]
            if p[:16] == ST0601:
                out.append(packet(p))
            elif p[:16] == ST0903:
                body = data[j:j + n]
                out.append({"set": "st0903", "vmti": vmti(body, standalone=True),
                            "checksum_ok": body[-4:-2] == b"\x01\x02"
                            and checksum(p) == int.from_bytes(p[-2:], "big")})
            i = j + n
    except (ValueError, IndexError, UnicodeDecodeError) as e:
        print(json.dumps({"error": f"offset {i}: {e}"}))
        sys.exit(1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
