//! Fuzz the VISCA packet decoder, the serial framer and the VISCA-over-IP decoder: arbitrary
//! bytes, fed whole and in chunks. Checks: no panic; every accepted packet is 3–16 bytes, ends
//! in its only FF and starts with a request or reply header (recomputed here, not by the
//! framer); the same packets whatever the chunking; every decoded packet and datagram encodes
//! back to the same bytes.

#![no_main]

use libfuzzer_sys::fuzz_target;
use protocols::visca::{Event, Framer, decode, ip};

fn well_formed(raw: &[u8]) -> bool {
    (3..=16).contains(&raw.len())
        && raw[raw.len() - 1] == 0xFF
        && !raw[..raw.len() - 1].contains(&0xFF)
        && matches!(raw[0], 0x81..=0x88 | 0x90 | 0xA0 | 0xB0 | 0xC0 | 0xD0 | 0xE0 | 0xF0)
}

fn run(data: &[u8], chunk: usize) -> Vec<Vec<u8>> {
    let mut f = Framer::new();
    let mut out = Vec::new();
    for c in data.chunks(chunk.max(1)) {
        f.feed(c);
        while let Some(ev) = f.poll() {
            if let Event::Packet { raw, message } = ev {
                assert!(well_formed(raw), "accepted {raw:02X?}");
                assert_eq!(message.encode().as_bytes(), raw);
                out.push(raw.to_vec());
            }
        }
    }
    assert_eq!(f.stats().packets_ok as usize, out.len());
    out
}

fuzz_target!(|data: &[u8]| {
    let whole = run(data, data.len());
    let chunk = data.first().map_or(1, |&b| usize::from(b % 16) + 1);
    assert_eq!(run(data, chunk), whole);
    if let Ok(m) = decode(data) {
        assert_eq!(m.encode().as_bytes(), data);
    }
    if let Ok(d) = ip::decode(data) {
        // Control payloads and VISCA payloads both re-encode bit for bit.
        assert_eq!(d.encode().as_bytes(), data);
    }
});
