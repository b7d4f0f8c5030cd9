//! Fuzz the KLV framer and the ST 0601 (its nested ST 0903 VMTI, tag 74, included), ST 0903
//! (standalone and as bare items), ST 1107 and ST 0102 decoders: arbitrary bytes, fed whole and in chunks. Checks: no
//! panic; every framed packet is one whole KLV triplet with a known key; the same packets
//! whatever the chunking; every packet that decodes re-encodes to a packet that decodes with a
//! valid checksum to the same set.

#![no_main]

use libfuzzer_sys::fuzz_target;
use protocols::klv::framer::Framer;
use protocols::klv::st0102::SecurityLocalSet;
use protocols::klv::{ber, st0601, st0903, st1107};

fn run(data: &[u8], chunk: usize) -> Vec<Vec<u8>> {
    let mut f = Framer::default();
    let mut out = Vec::new();
    let take = |f: &mut Framer, out: &mut Vec<Vec<u8>>| {
        while let Some(p) = f.poll() {
            let (len, n) = ber::read_length(&p.bytes[16..]).expect("framed a bad length");
            assert_eq!(p.bytes.len(), 16 + n + len);
            assert_eq!(p.bytes[..16], p.key);
            out.push(p.bytes);
        }
    };
    for c in data.chunks(chunk.max(1)) {
        f.feed(c);
        take(&mut f, &mut out);
    }
    f.finish();
    take(&mut f, &mut out);
    assert_eq!(f.stats().packets as usize, out.len());
    out
}

fn check(packet: &[u8]) {
    if let Ok(d) = st0601::decode(packet) {
        let again = d.set.to_bytes();
        let e = st0601::decode(&again).expect("re-encoded ST 0601 packet does not decode");
        assert!(e.checksum.is_valid());
        // NaN != NaN: compare the encodings instead of the sets.
        assert_eq!(e.set.to_bytes(), again);
    }
    if let Ok(d) = st0903::decode(packet) {
        let again = d.set.to_bytes();
        let e = st0903::decode(&again).expect("re-encoded ST 0903 packet does not decode");
        assert!(e.checksum.is_valid());
        assert_eq!(e.set.to_bytes(), again);
    }
    if let Ok(d) = st1107::decode(packet) {
        let again = d.set.to_bytes();
        let e = st1107::decode(&again).expect("re-encoded ST 1107 packet does not decode");
        assert!(e.checksum.is_valid());
        assert_eq!(e.set.to_bytes(), again);
    }
    if let Ok(v) = st0903::VmtiLocalSet::decode_items(packet) {
        let mut again = Vec::new();
        v.encode_items(&mut again);
        let e = st0903::VmtiLocalSet::decode_items(&again).expect("re-encoded VMTI items");
        let mut twice = Vec::new();
        e.encode_items(&mut twice);
        assert_eq!(twice, again);
    }
    if let Ok(s) = SecurityLocalSet::decode(packet) {
        let mut again = Vec::new();
        s.encode(&mut again);
        // (The encoder sorts unknown tags, so compare encodings, not the sets.)
        let mut twice = Vec::new();
        SecurityLocalSet::decode(&again).expect("re-encoded ST 0102").encode(&mut twice);
        assert_eq!(twice, again);
    }
}

fuzz_target!(|data: &[u8]| {
    let whole = run(data, data.len());
    let chunk = data.first().map_or(1, |&b| usize::from(b % 16) + 1);
    assert_eq!(run(data, chunk), whole);
    for p in &whole {
        check(p);
    }
    check(data);
    for key in [st0601::KEY, st0903::KEY, st1107::KEY] {
        let mut p = key.to_vec();
        ber::write_length(data.len(), &mut p);
        p.extend_from_slice(data);
        check(&p);
    }
});
