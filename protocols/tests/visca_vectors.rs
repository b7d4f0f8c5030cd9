//! VISCA byte vectors copied from Sony's manuals (the source of each is named beside it):
//! every vector decodes to the message the manual describes and that message encodes to the
//! same bytes.

#![allow(clippy::unwrap_used)]

use protocols::visca::ip::{self, Control, ControlError, Datagram, Payload, PayloadType};
use protocols::visca::*;

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace().map(|h| u8::from_str_radix(h, 16).unwrap()).collect()
}

const A1: Address = Address::ONE;

fn sp(s: u8) -> Speed {
    Speed::new(s).unwrap()
}

fn sock(s: u8) -> Socket {
    Socket::new(s).unwrap()
}

fn check(bytes: &str, m: Message) {
    let b = hex(bytes);
    assert_eq!(decode(&b), Ok(m), "{bytes}");
    assert_eq!(m.encode().as_bytes(), &b[..], "{m:?}");
}

fn cmd(c: Command) -> Message {
    Message::Request(Request::command(A1, c))
}

fn reply(from: u8, body: ReplyBody) -> Message {
    Message::Reply(Reply { from: Address::new(from).unwrap(), body })
}

/// FCB-PV10 Technical Manual, Command List (1/4), with x = 1.
#[test]
fn fcb_command_list_lens_commands() {
    use Command::*;
    for (bytes, c) in [
        ("81 01 04 00 02 FF", Power(true)),
        ("81 01 04 00 03 FF", Power(false)),
        ("81 01 04 07 00 FF", ZoomStop),
        ("81 01 04 07 02 FF", ZoomTele),
        ("81 01 04 07 03 FF", ZoomWide),
        ("81 01 04 07 20 FF", ZoomTeleAt(sp(0))),
        ("81 01 04 07 27 FF", ZoomTeleAt(sp(7))),
        ("81 01 04 07 30 FF", ZoomWideAt(sp(0))),
        ("81 01 04 07 37 FF", ZoomWideAt(sp(7))),
        ("81 01 04 08 00 FF", FocusStop),
        ("81 01 04 08 02 FF", FocusFar),
        ("81 01 04 08 03 FF", FocusNear),
        ("81 01 04 08 25 FF", FocusFarAt(sp(5))),
        ("81 01 04 08 35 FF", FocusNearAt(sp(5))),
        ("81 01 04 38 02 FF", FocusAuto),
        ("81 01 04 38 03 FF", FocusManual),
        ("81 01 04 38 10 FF", FocusAutoManualToggle),
        ("81 01 04 18 01 FF", FocusOnePush),
        ("81 01 04 18 02 FF", FocusInfinity),
    ] {
        check(bytes, cmd(c));
    }
    // CommandCancel 8x 2p FF, p = socket 1 or 2.
    for p in [1, 2] {
        check(
            &format!("81 2{p} FF"),
            Message::Request(Request {
                to: Recipient::Camera(A1),
                body: RequestBody::Cancel(sock(p)),
            }),
        );
    }
}

/// FCB-EX1010 Technical Manual, "Lens control": zoom 0000 wide end, 4000 optical tele end,
/// 7AC0 digital tele end; focus 1000 far end (over infinity) to C000 near end (1 cm); the
/// digital zoom combine-mode table (×2 = 6000 … ×12 = 7AC0).
#[test]
fn fcb_lens_positions_in_direct_commands_and_replies() {
    for (bytes, z) in [
        ("81 01 04 47 00 00 00 00 FF", 0x0000),
        ("81 01 04 47 04 00 00 00 FF", 0x4000),
        ("81 01 04 47 06 00 00 00 FF", 0x6000),
        ("81 01 04 47 06 0A 08 00 FF", 0x6A80),
        ("81 01 04 47 07 0A 0C 00 FF", 0x7AC0),
    ] {
        check(bytes, cmd(Command::ZoomDirect(z)));
        // The same nibbles answer CAM_ZoomPosInq: y0 50 0p 0q 0r 0s FF.
        let answer = format!("90 50 {}", &bytes[12..]);
        let m = decode(&hex(&answer)).unwrap();
        let Message::Reply(r) = m else { panic!("{m:?}") };
        assert_eq!(r.answer(Inquiry::ZoomPosition), Ok(Answer::ZoomPosition(z)));
        assert_eq!(
            Reply::with_answer(A1, &Answer::ZoomPosition(z)).unwrap().encode().as_bytes(),
            &hex(&answer)[..]
        );
    }
    for (bytes, f) in
        [("81 01 04 48 01 00 00 00 FF", 0x1000), ("81 01 04 48 0C 00 00 00 FF", 0xC000)]
    {
        check(bytes, cmd(Command::FocusDirect(f)));
    }
    check(
        "81 01 04 47 04 00 00 00 0C 00 00 00 FF",
        cmd(Command::ZoomFocusDirect { zoom: 0x4000, focus: 0xC000 }),
    );
}

/// FCB-EV7520 Technical Manual, "VISCA Device Setting Command" and inquiry list.
#[test]
fn fcb_device_setting_and_inquiries() {
    check("88 30 01 FF", Message::Request(Request::address_set()));
    // The reply to AddressSet from a single camera: the next address, 2.
    check(
        "88 30 02 FF",
        Message::Request(Request { to: Recipient::Broadcast, body: RequestBody::AddressSet(2) }),
    );
    check("88 01 00 01 FF", Message::Request(Request::if_clear_broadcast()));
    check("81 01 00 01 FF", cmd(Command::IfClear));
    // IF_Clear's reply z0 50 FF: a completion of socket 0.
    check("90 50 FF", reply(1, ReplyBody::Completion(sock(0))));
    for (bytes, q) in [
        ("81 09 04 00 FF", Inquiry::Power),
        ("81 09 04 47 FF", Inquiry::ZoomPosition),
        ("81 09 04 48 FF", Inquiry::FocusPosition),
        ("81 09 04 38 FF", Inquiry::FocusMode),
        ("81 09 00 02 FF", Inquiry::Version),
    ] {
        check(bytes, Message::Request(Request::inquiry(A1, q)));
    }
    // y0 50 GG GG HH HH JJ JJ KK FF: vendor 0020 (Sony), model 046F (FCB-EV7520), maximum
    // socket 02 (the ROM revision here is an example value).
    let v = decode(&hex("90 50 00 20 04 6F 01 23 02 FF")).unwrap();
    let Message::Reply(r) = v else { panic!() };
    assert_eq!(
        r.answer(Inquiry::Version),
        Ok(Answer::Version(Version { vendor: 0x0020, model: 0x046F, rom: 0x0123, max_socket: 2 }))
    );
    for (bytes, q, a) in [
        ("90 50 02 FF", Inquiry::Power, Answer::Power(true)),
        ("90 50 03 FF", Inquiry::Power, Answer::Power(false)),
        ("90 50 02 FF", Inquiry::FocusMode, Answer::FocusMode(FocusMode::Auto)),
        ("90 50 03 FF", Inquiry::FocusMode, Answer::FocusMode(FocusMode::Manual)),
    ] {
        let Message::Reply(r) = decode(&hex(bytes)).unwrap() else { panic!() };
        assert_eq!(r.answer(q), Ok(a));
    }
}

/// FCB-EV7520 Technical Manual, "VISCA Camera-Issued Messages" (camera 1, z = 9; camera 7,
/// z = F).
#[test]
fn fcb_camera_issued_messages() {
    check("90 41 FF", reply(1, ReplyBody::Ack(sock(1))));
    check("90 42 FF", reply(1, ReplyBody::Ack(sock(2))));
    check("90 51 FF", reply(1, ReplyBody::Completion(sock(1))));
    check("F0 52 FF", reply(7, ReplyBody::Completion(sock(2))));
    let err = |s, kind| reply(1, ReplyBody::Error { socket: sock(s), kind });
    check("90 60 01 FF", err(0, ErrorKind::MessageLength));
    check("90 60 02 FF", err(0, ErrorKind::Syntax));
    check("90 60 03 FF", err(0, ErrorKind::BufferFull));
    check("90 61 04 FF", err(1, ErrorKind::Cancelled));
    check("90 62 05 FF", err(2, ErrorKind::NoSocket));
    check("90 61 41 FF", err(1, ErrorKind::NotExecutable));
    check("90 38 FF", reply(1, ReplyBody::NetworkChange));
}

/// Strictness: what the manuals do not define is refused, with the reason.
#[test]
fn undefined_packets_are_refused() {
    for (bytes, e) in [
        ("81 01 04 07 45 FF", DecodeError::Malformed { what: "CAM_Zoom" }),
        ("81 01 04 07 28 FF", DecodeError::Malformed { what: "CAM_Zoom" }),
        ("81 01 04 47 00 10 00 00 FF", DecodeError::Nibble { index: 5, value: 0x10 }),
        ("81 01 04 47 00 00 00 FF", DecodeError::Malformed { what: "CAM_Zoom Direct" }),
        ("81 09 04 47 00 FF", DecodeError::Malformed { what: "inquiry" }),
        ("90 40 FF", DecodeError::Malformed { what: "ACK" }),
        ("90 60 07 FF", DecodeError::ErrorCode(0x07)),
        ("91 41 FF", DecodeError::Header(0x91)),
        ("80 01 FF", DecodeError::Header(0x80)),
        ("81 FF", DecodeError::Length { len: 2 }),
        ("81 01 04 07 00", DecodeError::Unterminated),
        ("81 01 FF 07 00 FF", DecodeError::EmbeddedTerminator { index: 2 }),
        ("88 30 09 FF", DecodeError::Malformed { what: "AddressSet" }),
    ] {
        assert_eq!(decode(&hex(bytes)), Err(e), "{bytes}");
    }
    let long = hex("81 01 04 47 00 00 00 00 00 00 00 00 00 00 00 00 FF");
    assert_eq!(decode(&long), Err(DecodeError::Length { len: 17 }));
    let Message::Reply(r) = decode(&hex("90 50 04 FF")).unwrap() else { panic!() };
    assert_eq!(
        r.answer(Inquiry::Power),
        Err(DecodeError::AnswerValue { inquiry: "CAM_PowerInq", value: 4 })
    );
    assert_eq!(
        r.answer(Inquiry::ZoomPosition),
        Err(DecodeError::AnswerLength { inquiry: "CAM_ZoomPosInq", len: 1, expected: 4 })
    );
}

/// SRG-300H Technical Manual, "VISCA over IP": header layout, payload types, RESET / ACK /
/// ERROR control messages.
#[test]
fn srg_visca_over_ip_datagrams() {
    // CAM_ZoomPosInq as payload type 0110, length 5, sequence 0x12345678.
    let d = hex("01 10 00 05 12 34 56 78 81 09 04 47 FF");
    let g = ip::decode(&d).unwrap();
    assert_eq!(g.payload_type, PayloadType::Inquiry);
    assert_eq!(g.sequence, 0x1234_5678);
    assert_eq!(
        g.payload,
        Payload::Visca(Message::Request(Request::inquiry(A1, Inquiry::ZoomPosition)))
    );
    assert_eq!(g.encode().as_bytes(), &d[..]);
    assert_eq!(
        Datagram::visca(0x1234_5678, Message::Request(Request::inquiry(A1, Inquiry::ZoomPosition))),
        g
    );
    // Its answer, 0111, with the same sequence number.
    let d = hex("01 11 00 07 12 34 56 78 90 50 01 02 03 04 FF");
    let g = ip::decode(&d).unwrap();
    assert_eq!(g.payload_type, PayloadType::Reply);
    let Payload::Visca(Message::Reply(r)) = g.payload else { panic!() };
    assert_eq!(r.answer(Inquiry::ZoomPosition), Ok(Answer::ZoomPosition(0x1234)));
    // A command, 0100.
    let d = hex("01 00 00 06 00 00 00 02 81 01 04 07 00 FF");
    assert_eq!(ip::decode(&d).unwrap(), Datagram::visca(2, cmd(Command::ZoomStop)));
    // RESET (0200, 01) and its ACK (0201, 01); ERROR 0F 01 / 0F 02.
    for (bytes, c) in [
        ("02 00 00 01 00 00 00 00 01", Control::Reset),
        ("02 01 00 01 00 00 00 00 01", Control::Ack),
        ("02 00 00 02 00 00 00 05 0F 01", Control::Error(ControlError::SequenceNumber)),
        ("02 00 00 02 00 00 00 05 0F 02", Control::Error(ControlError::Message)),
    ] {
        let d = hex(bytes);
        let g = ip::decode(&d).unwrap();
        assert_eq!(g.payload, Payload::Control(c), "{bytes}");
        assert_eq!(g.encode().as_bytes(), &d[..], "{bytes}");
        assert_eq!(Datagram::control(g.sequence, c), g);
    }
    use protocols::visca::IpError;
    for (bytes, e) in [
        ("01 10 00 05 00 00 00", IpError::Short(7)),
        ("01 30 00 05 00 00 00 00 81 09 04 47 FF", IpError::PayloadType(0x0130)),
        ("01 10 00 00 00 00 00 00", IpError::PayloadLength(0)),
        ("01 10 00 11 00 00 00 00 81 09 04 47 FF", IpError::PayloadLength(17)),
        ("01 10 00 05 00 00 00 00 81 09 04 47", IpError::Size { expected: 13, got: 12 }),
        ("01 10 00 04 00 00 00 00 81 09 04 47 FF", IpError::Size { expected: 12, got: 13 }),
        (
            "01 00 00 03 00 00 00 00 90 41 FF",
            IpError::Direction { payload_type: 0x0100, found: "reply" },
        ),
        (
            "01 11 00 05 00 00 00 00 81 09 04 47 FF",
            IpError::Direction { payload_type: 0x0111, found: "request" },
        ),
        ("02 00 00 01 00 00 00 00 02", IpError::Control([2, 0])),
        ("02 01 00 02 00 00 00 00 0F 01", IpError::Control([0x0F, 1])),
        ("01 00 00 03 00 00 00 00 90 41 00", IpError::Visca(DecodeError::Unterminated)),
    ] {
        assert_eq!(ip::decode(&hex(bytes)), Err(e), "{bytes}");
    }
}

/// Sequence numbers: +1 per message, same on resend, wrap to 0, RESET back to 0.
#[test]
fn sequence_numbers() {
    let mut s = ip::Sequencer::new();
    assert_eq!(s.resend(), None);
    assert_eq!(s.take(), 0);
    assert_eq!(s.take(), 1);
    assert_eq!(s.resend(), Some(1));
    let reply = Datagram::visca(1, reply(1, ReplyBody::Ack(sock(1))));
    assert!(s.answers_last(&reply));
    assert!(!s.answers_last(&Datagram { sequence: 0, ..reply }));
    assert_eq!(s.reset(), 2);
    assert_eq!(s.take(), 0);
    // Wrap: from 2^32 - 1 to 0.
    let mut w = ip::Sequencer::starting_at(u32::MAX);
    assert_eq!(w.take(), u32::MAX);
    assert_eq!(w.take(), 0);
}
