//! Property tests for the VISCA codec and framer: no panic on any input, encode → decode
//! identity for every typed message and every datagram, decode → encode identity for every
//! packet that decodes, every packet recovered from any chunking, resync after garbage.

#![allow(clippy::unwrap_used)]

use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence};
use protocols::visca::ip::{self, Control, ControlError, Datagram};
use protocols::visca::*;

fn cfg(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..Config::default()
    }
}

fn addr() -> impl Strategy<Value = Address> {
    (1u8..=7).prop_map(|a| Address::new(a).unwrap())
}

fn speed() -> impl Strategy<Value = Speed> {
    (0u8..=7).prop_map(|s| Speed::new(s).unwrap())
}

fn socket() -> impl Strategy<Value = Socket> {
    (0u8..=15).prop_map(|s| Socket::new(s).unwrap())
}

fn command() -> impl Strategy<Value = Command> {
    use Command::*;
    prop_oneof![
        prop_oneof![
            Just(IfClear),
            Just(ZoomStop),
            Just(ZoomTele),
            Just(ZoomWide),
            Just(FocusStop),
            Just(FocusFar),
            Just(FocusNear),
            Just(FocusAuto),
            Just(FocusManual),
            Just(FocusAutoManualToggle),
            Just(FocusOnePush),
            Just(FocusInfinity),
        ],
        any::<bool>().prop_map(Power),
        speed().prop_map(ZoomTeleAt),
        speed().prop_map(ZoomWideAt),
        speed().prop_map(FocusFarAt),
        speed().prop_map(FocusNearAt),
        any::<u16>().prop_map(ZoomDirect),
        any::<u16>().prop_map(FocusDirect),
        (any::<u16>(), any::<u16>()).prop_map(|(zoom, focus)| ZoomFocusDirect { zoom, focus }),
    ]
}

fn inquiry() -> impl Strategy<Value = Inquiry> {
    prop_oneof![
        Just(Inquiry::Power),
        Just(Inquiry::ZoomPosition),
        Just(Inquiry::FocusPosition),
        Just(Inquiry::FocusMode),
        Just(Inquiry::Version),
    ]
}

fn answer() -> impl Strategy<Value = Answer> {
    let no_ff = any::<u16>().prop_filter("no FF byte", |v| !v.to_be_bytes().contains(&0xFF));
    prop_oneof![
        any::<bool>().prop_map(Answer::Power),
        any::<u16>().prop_map(Answer::ZoomPosition),
        any::<u16>().prop_map(Answer::FocusPosition),
        any::<bool>().prop_map(|a| Answer::FocusMode(if a {
            FocusMode::Auto
        } else {
            FocusMode::Manual
        })),
        (no_ff.clone(), no_ff.clone(), no_ff, 0u8..0xFF).prop_map(|(vendor, model, rom, s)| {
            Answer::Version(Version { vendor, model, rom, max_socket: s })
        }),
    ]
}

fn error_kind() -> impl Strategy<Value = ErrorKind> {
    prop_oneof![
        Just(ErrorKind::MessageLength),
        Just(ErrorKind::Syntax),
        Just(ErrorKind::BufferFull),
        Just(ErrorKind::Cancelled),
        Just(ErrorKind::NoSocket),
        Just(ErrorKind::NotExecutable),
    ]
}

/// Every typed message (the `Other` variants come from decoding raw bytes below).
fn message() -> impl Strategy<Value = Message> {
    let req = prop_oneof![
        (addr(), command()).prop_map(|(a, c)| Request::command(a, c)),
        (addr(), inquiry()).prop_map(|(a, q)| Request::inquiry(a, q)),
        (addr(), socket())
            .prop_map(|(a, s)| Request { to: Recipient::Camera(a), body: RequestBody::Cancel(s) }),
        (1u8..=8)
            .prop_map(|w| Request { to: Recipient::Broadcast, body: RequestBody::AddressSet(w) }),
        Just(Request::if_clear_broadcast()),
    ]
    .prop_map(Message::Request);
    let rep = prop_oneof![
        (addr(), (1u8..=15))
            .prop_map(|(a, s)| Reply { from: a, body: ReplyBody::Ack(Socket::new(s).unwrap()) }),
        (addr(), socket()).prop_map(|(a, s)| Reply { from: a, body: ReplyBody::Completion(s) }),
        (addr(), answer()).prop_map(|(a, x)| Reply::with_answer(a, &x).unwrap()),
        (addr(), socket(), error_kind()).prop_map(|(a, socket, kind)| Reply {
            from: a,
            body: ReplyBody::Error { socket, kind }
        }),
        addr().prop_map(|a| Reply { from: a, body: ReplyBody::NetworkChange }),
    ]
    .prop_map(Message::Reply);
    prop_oneof![req, rep]
}

/// A structurally valid packet: a header byte, 1–14 bytes that are not FF, FF.
fn raw_packet() -> impl Strategy<Value = Vec<u8>> {
    let header = prop_oneof![0x81u8..=0x88, (9u8..=15).prop_map(|z| z << 4)];
    (header, prop::collection::vec(0u8..0xFF, 1..=14)).prop_map(|(h, mut b)| {
        b.insert(0, h);
        b.push(0xFF);
        b
    })
}

/// Independent check of a packet the framer accepted (not the framer's code).
fn well_formed(raw: &[u8]) -> bool {
    (3..=16).contains(&raw.len())
        && raw[raw.len() - 1] == 0xFF
        && !raw[..raw.len() - 1].contains(&0xFF)
        && matches!(raw[0], 0x81..=0x88 | 0x90 | 0xA0 | 0xB0 | 0xC0 | 0xD0 | 0xE0 | 0xF0)
}

/// The accepted packets of `bytes` fed in chunks of the given sizes (cycled).
fn frame(bytes: &[u8], chunks: &[usize]) -> (Vec<Vec<u8>>, FramerStats) {
    let mut f = Framer::new();
    let mut out = Vec::new();
    let (mut i, mut k) = (0, 0);
    while i < bytes.len() {
        let n = chunks[k % chunks.len()].max(1).min(bytes.len() - i);
        f.feed(&bytes[i..i + n]);
        i += n;
        k += 1;
        while let Some(ev) = f.poll() {
            match ev {
                Event::Packet { raw, message } => {
                    assert!(well_formed(raw), "accepted {raw:02X?}");
                    assert_eq!(decode(raw), Ok(message));
                    out.push(raw.to_vec());
                }
                Event::Rejected { raw, .. } => assert!(!raw.is_empty() && raw.len() <= 16),
            }
        }
    }
    assert!(f.pending() < 16);
    (out, f.stats())
}

proptest! {
    #![proptest_config(cfg(2000))]

    #[test]
    fn decoders_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..40)) {
        let _ = decode(&bytes);
        let _ = ip::decode(&bytes);
        if let Ok(Message::Reply(r)) = decode(&bytes) {
            for q in [Inquiry::Power, Inquiry::ZoomPosition, Inquiry::FocusPosition,
                      Inquiry::FocusMode, Inquiry::Version] {
                let _ = r.answer(q);
            }
        }
    }

    #[test]
    fn typed_messages_encode_then_decode_to_themselves(m in message()) {
        let p = m.encode();
        prop_assert!(well_formed(p.as_bytes()), "{p:?}");
        prop_assert_eq!(decode(p.as_bytes()), Ok(m));
        if let Message::Reply(r) = m && let ReplyBody::Answer(_) = r.body {
            // The answer reads back under its own inquiry.
            let typed = [Inquiry::Power, Inquiry::ZoomPosition, Inquiry::FocusPosition,
                         Inquiry::FocusMode, Inquiry::Version]
                .into_iter().filter_map(|q| r.answer(q).ok()).collect::<Vec<_>>();
            prop_assert!(!typed.is_empty());
            for a in typed {
                prop_assert_eq!(Reply::with_answer(r.from, &a), Some(r));
            }
        }
    }

    #[test]
    fn decoded_packets_encode_to_the_same_bytes(p in raw_packet()) {
        if let Ok(m) = decode(&p) {
            let e = m.encode();
            prop_assert_eq!(e.as_bytes(), &p[..]);
        }
    }

    #[test]
    fn datagrams_round_trip(m in message(), seq in any::<u32>(), c in 0usize..4) {
        let d = if c == 0 {
            Datagram::visca(seq, m)
        } else {
            Datagram::control(seq, [Control::Reset, Control::Ack,
                Control::Error(ControlError::SequenceNumber), Control::Error(ControlError::Message)][c])
        };
        let e = d.encode();
        prop_assert_eq!(ip::decode(e.as_bytes()), Ok(d));
        // Truncated or padded, it is refused.
        let b = e.as_bytes();
        prop_assert!(ip::decode(&b[..b.len() - 1]).is_err());
        let mut long = b.to_vec();
        long.push(0);
        prop_assert!(ip::decode(&long).is_err());
    }

    #[test]
    fn every_packet_is_recovered_whatever_the_chunking(
        ms in prop::collection::vec(message(), 1..30),
        chunks in prop::collection::vec(1usize..20, 1..5),
    ) {
        let packets: Vec<Vec<u8>> = ms.iter().map(|m| m.encode().as_bytes().to_vec()).collect();
        let stream = packets.concat();
        let (got, stats) = frame(&stream, &chunks);
        prop_assert_eq!(&got, &packets);
        prop_assert_eq!(stats.bytes_skipped, 0);
        prop_assert_eq!(stats.packets_ok as usize, packets.len());
    }

    /// Garbage between packets: junk without header bytes or FF is skipped and counted byte for
    /// byte; any junk that ends in FF (a damaged packet) may yield packets of its own, but
    /// every real packet after it is recovered, in order.
    #[test]
    fn resync_after_garbage(
        ms in prop::collection::vec(message(), 1..20),
        junk in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..40), 20),
        plain in prop::collection::vec(prop::collection::vec(0u8..0x80, 0..10), 20),
        chunks in prop::collection::vec(1usize..20, 1..5),
    ) {
        let packets: Vec<Vec<u8>> = ms.iter().map(|m| m.encode().as_bytes().to_vec()).collect();
        // 1: low junk (no header byte can start in it).
        let mut stream = Vec::new();
        for (p, j) in packets.iter().zip(&plain) {
            stream.extend(j);
            stream.extend(p);
        }
        let (got, stats) = frame(&stream, &chunks);
        prop_assert_eq!(&got, &packets);
        prop_assert_eq!(stats.bytes_skipped as usize, plain.iter().take(packets.len()).map(Vec::len).sum::<usize>());
        // 2: arbitrary junk, each run terminated by FF.
        let mut stream = Vec::new();
        for (p, j) in packets.iter().zip(&junk) {
            stream.extend(j);
            stream.push(0xFF);
            stream.extend(p);
        }
        let (got, _) = frame(&stream, &chunks);
        let mut it = got.iter();
        for p in &packets {
            prop_assert!(it.any(|g| g == p), "lost {:02X?} in {:02X?}", p, got);
        }
    }

    #[test]
    fn framer_never_panics_on_damaged_streams(
        ms in prop::collection::vec(message(), 1..20),
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..10),
        cut in any::<prop::sample::Index>(),
        chunks in prop::collection::vec(1usize..20, 1..5),
        bytes in prop::collection::vec(any::<u8>(), 0..300),
    ) {
        let mut stream: Vec<u8> = ms.iter().flat_map(|m| m.encode().as_bytes().to_vec()).collect();
        for (i, v) in &flips {
            let k = i.index(stream.len());
            stream[k] = *v;
        }
        let k = cut.index(stream.len());
        stream.remove(k);
        frame(&stream, &chunks);
        frame(&bytes, &chunks);
    }
}

#[test]
fn sixteen_bytes_without_terminator_are_rejected_and_the_next_header_resumes() {
    let mut f = Framer::new();
    let mut s = vec![0x81, 0x01, 0x04];
    s.extend([0x00; 10]);
    s.extend([0x90, 0x41]); // a header inside: resume there
    s.push(0x00);
    s.push(0xFF);
    f.feed(&s[..16]);
    match f.poll() {
        Some(Event::Rejected { raw, reason: Rejection::TooLong }) => assert_eq!(raw, &s[..16]),
        other => panic!("{other:?}"),
    }
    assert_eq!(f.poll(), None);
    assert_eq!(f.pending(), 3);
    f.feed(&s[16..]);
    // 90 41 00 FF: not a valid ACK, rejected; the framer is back in Hunt.
    assert!(matches!(f.poll(), Some(Event::Rejected { reason: Rejection::Decode(_), .. })));
    f.feed(&[0x90, 0x41, 0xFF]);
    assert!(matches!(f.poll(), Some(Event::Packet { .. })));
    let st = f.stats();
    assert_eq!((st.too_long, st.decode_errors, st.packets_ok), (1, 1, 1));
    assert_eq!(st.bytes_skipped, 13 + 4);
}

#[test]
fn a_lost_terminator_costs_only_the_damaged_packet() {
    // ZoomPosInq without its FF, then an ACK: 81 09 04 47 90 41 FF does not decode from 81,
    // but does from 90.
    let mut f = Framer::new();
    f.feed(&[0x81, 0x09, 0x04, 0x47, 0x90, 0x41, 0xFF]);
    match f.poll() {
        Some(Event::Packet { raw, .. }) => assert_eq!(raw, &[0x90, 0x41, 0xFF]),
        other => panic!("{other:?}"),
    }
    assert_eq!(f.stats().bytes_skipped, 4);
}
