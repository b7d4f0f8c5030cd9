//! VISCA messages: one packet, header byte through terminator `FF`, typed both ways.
//!
//! [`decode`] turns a whole packet into a [`Message`]; [`Message::encode`] (and the `encode` of
//! [`Request`] and [`Reply`]) writes one. Decoding is strict: the header, the terminator, the
//! nibble coding of positions and the parameters of every message set this module types are
//! checked; a well-formed packet of a set it does not type is kept as raw bytes
//! ([`RequestBody::Other`], [`ReplyBody::Other`]) so a sniffer can still show it.

use super::error::DecodeError;
use serde::Serialize;

/// The terminator that ends every VISCA packet.
pub const TERMINATOR: u8 = 0xFF;
/// The longest VISCA packet, header and terminator included.
pub const MAX_PACKET_LEN: usize = 16;
/// The shortest VISCA packet (`8x 2p FF`, `z0 38 FF`).
pub const MIN_PACKET_LEN: usize = 3;
/// The broadcast header byte (controller to every camera).
pub const BROADCAST_HEADER: u8 = 0x88;

/// A camera's address on the VISCA daisy chain, 1 to 7 (the controller is 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct Address(u8);

impl Address {
    /// Camera 1, the only address a single camera (and every VISCA-over-IP camera) has.
    pub const ONE: Address = Address(1);

    /// `a` if it is 1 to 7.
    pub const fn new(a: u8) -> Option<Address> {
        if a >= 1 && a <= 7 { Some(Address(a)) } else { None }
    }

    /// The address, 1 to 7.
    pub const fn get(self) -> u8 {
        self.0
    }
}

/// A command socket (buffer) number, the `y` of `z0 4y FF`: a nibble, 0 to 15. Sony's camera
/// blocks have sockets 1 and 2; 0 is the socket of inquiries and of `IF_Clear`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct Socket(u8);

impl Socket {
    /// `s` if it fits a nibble.
    pub const fn new(s: u8) -> Option<Socket> {
        if s <= 0x0F { Some(Socket(s)) } else { None }
    }

    /// The socket number, 0 to 15.
    pub const fn get(self) -> u8 {
        self.0
    }
}

/// A variable zoom or focus speed, 0 (low) to 7 (high).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct Speed(u8);

impl Speed {
    /// The lowest speed.
    pub const MIN: Speed = Speed(0);
    /// The highest speed.
    pub const MAX: Speed = Speed(7);

    /// `s` if it is 0 to 7.
    pub const fn new(s: u8) -> Option<Speed> {
        if s <= 7 { Some(Speed(s)) } else { None }
    }

    /// The speed, 0 to 7.
    pub const fn get(self) -> u8 {
        self.0
    }
}

/// Up to 14 bytes: a packet's content between header and terminator.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Body {
    buf: [u8; MAX_PACKET_LEN - 2],
    len: u8,
}

impl Body {
    /// `bytes` if they fit (at most 14) and hold no `FF`.
    pub fn new(bytes: &[u8]) -> Option<Body> {
        if bytes.len() > MAX_PACKET_LEN - 2 || bytes.contains(&TERMINATOR) {
            return None;
        }
        let mut buf = [0; MAX_PACKET_LEN - 2];
        buf[..bytes.len()].copy_from_slice(bytes);
        Some(Body { buf, len: bytes.len() as u8 })
    }

    /// The bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf[..usize::from(self.len)]
    }
}

impl std::fmt::Debug for Body {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Body({:02X?})", self.as_bytes())
    }
}

impl Serialize for Body {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.as_bytes())
    }
}

/// One encoded packet, header through `FF`, at most 16 bytes.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Packet {
    buf: [u8; MAX_PACKET_LEN],
    len: u8,
}

impl Packet {
    fn start(header: u8) -> Packet {
        let mut p = Packet { buf: [0; MAX_PACKET_LEN], len: 1 };
        p.buf[0] = header;
        p
    }

    fn push(&mut self, b: u8) {
        // Every message this module builds is at most 16 bytes (the longest, zoom-focus
        // direct, is 13; raw bodies are at most 14), so this index never overflows.
        self.buf[usize::from(self.len)] = b;
        self.len += 1;
    }

    fn extend(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.push(b);
        }
    }

    fn nibbles(&mut self, v: u16) {
        self.extend(&nibbles(v));
    }

    fn finish(mut self) -> Packet {
        self.push(TERMINATOR);
        self
    }

    /// The bytes, header through terminator.
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf[..usize::from(self.len)]
    }
}

impl std::fmt::Debug for Packet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Packet({:02X?})", self.as_bytes())
    }
}

/// `v` as the four bytes `0p 0q 0r 0s` (most significant nibble first).
pub const fn nibbles(v: u16) -> [u8; 4] {
    [(v >> 12) as u8 & 0x0F, (v >> 8) as u8 & 0x0F, (v >> 4) as u8 & 0x0F, v as u8 & 0x0F]
}

/// The 16-bit value of four nibble-coded bytes `0p 0q 0r 0s` starting at `bytes[at]`; `base`
/// is the index of `bytes[0]` in the packet (for the error).
fn read_nibbles(bytes: &[u8], at: usize, base: usize) -> Result<u16, DecodeError> {
    let mut v = 0u16;
    for (i, &b) in bytes[at..at + 4].iter().enumerate() {
        if b > 0x0F {
            return Err(DecodeError::Nibble { index: base + at + i, value: b });
        }
        v = v << 4 | u16::from(b);
    }
    Ok(v)
}

/// Who a request goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Recipient {
    /// One camera (header `8x`, x = 1 to 7).
    Camera(Address),
    /// Every camera on the chain (header `88`).
    Broadcast,
}

impl Recipient {
    fn header(self) -> u8 {
        match self {
            Recipient::Camera(a) => 0x80 | a.0,
            Recipient::Broadcast => BROADCAST_HEADER,
        }
    }
}

/// The camera commands this module types (`8x 01 …`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Command {
    /// `IF_Clear`, `8x 01 00 01 FF`: clears the command buffers, cancels what is running.
    IfClear,
    /// `CAM_Power`, `8x 01 04 00 02 FF` (on) / `03` (off).
    Power(bool),
    /// `CAM_Zoom Stop`, `8x 01 04 07 00 FF`.
    ZoomStop,
    /// `CAM_Zoom Tele (Standard)`, `8x 01 04 07 02 FF`.
    ZoomTele,
    /// `CAM_Zoom Wide (Standard)`, `8x 01 04 07 03 FF`.
    ZoomWide,
    /// `CAM_Zoom Tele (Variable)`, `8x 01 04 07 2p FF`.
    ZoomTeleAt(Speed),
    /// `CAM_Zoom Wide (Variable)`, `8x 01 04 07 3p FF`.
    ZoomWideAt(Speed),
    /// `CAM_Zoom Direct`, `8x 01 04 47 0p 0q 0r 0s FF`: go to zoom position `pqrs`.
    ZoomDirect(u16),
    /// `CAM_Focus Stop`, `8x 01 04 08 00 FF`.
    FocusStop,
    /// `CAM_Focus Far (Standard)`, `8x 01 04 08 02 FF`.
    FocusFar,
    /// `CAM_Focus Near (Standard)`, `8x 01 04 08 03 FF`.
    FocusNear,
    /// `CAM_Focus Far (Variable)`, `8x 01 04 08 2p FF`.
    FocusFarAt(Speed),
    /// `CAM_Focus Near (Variable)`, `8x 01 04 08 3p FF`.
    FocusNearAt(Speed),
    /// `CAM_Focus Direct`, `8x 01 04 48 0p 0q 0r 0s FF`: go to focus position `pqrs`.
    FocusDirect(u16),
    /// `CAM_Focus Auto Focus`, `8x 01 04 38 02 FF`.
    FocusAuto,
    /// `CAM_Focus Manual Focus`, `8x 01 04 38 03 FF`.
    FocusManual,
    /// `CAM_Focus Auto/Manual`, `8x 01 04 38 10 FF`: toggles between the two.
    FocusAutoManualToggle,
    /// `CAM_Focus One Push Trigger`, `8x 01 04 18 01 FF`.
    FocusOnePush,
    /// `CAM_Focus Infinity`, `8x 01 04 18 02 FF`: forced infinity.
    FocusInfinity,
    /// `CAM_ZoomFocus Direct`, `8x 01 04 47 0p 0q 0r 0s 0t 0u 0v 0w FF`.
    ZoomFocusDirect {
        /// Zoom position `pqrs`.
        zoom: u16,
        /// Focus position `tuvw`.
        focus: u16,
    },
}

/// The inquiries this module types (`8x 09 …`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Inquiry {
    /// `CAM_PowerInq`, `8x 09 04 00 FF` → `y0 50 02 FF` (on) / `03` (off).
    Power,
    /// `CAM_ZoomPosInq`, `8x 09 04 47 FF` → `y0 50 0p 0q 0r 0s FF`.
    ZoomPosition,
    /// `CAM_FocusPosInq`, `8x 09 04 48 FF` → `y0 50 0p 0q 0r 0s FF`.
    FocusPosition,
    /// `CAM_FocusModeInq`, `8x 09 04 38 FF` → `y0 50 02 FF` (auto) / `03` (manual).
    FocusMode,
    /// `CAM_VersionInq`, `8x 09 00 02 FF` → `y0 50 GG GG HH HH JJ JJ KK FF`.
    Version,
}

impl Inquiry {
    /// The inquiry's name in Sony's command lists.
    pub fn name(self) -> &'static str {
        match self {
            Inquiry::Power => "CAM_PowerInq",
            Inquiry::ZoomPosition => "CAM_ZoomPosInq",
            Inquiry::FocusPosition => "CAM_FocusPosInq",
            Inquiry::FocusMode => "CAM_FocusModeInq",
            Inquiry::Version => "CAM_VersionInq",
        }
    }

    fn bytes(self) -> [u8; 3] {
        match self {
            Inquiry::Power => [0x09, 0x04, 0x00],
            Inquiry::ZoomPosition => [0x09, 0x04, 0x47],
            Inquiry::FocusPosition => [0x09, 0x04, 0x48],
            Inquiry::FocusMode => [0x09, 0x04, 0x38],
            Inquiry::Version => [0x09, 0x00, 0x02],
        }
    }

    /// The typed answer in the data of an inquiry reply (`y0 50 <data> FF`).
    pub fn parse_answer(self, data: &[u8]) -> Result<Answer, DecodeError> {
        let need = |expected: usize| {
            if data.len() == expected {
                Ok(())
            } else {
                Err(DecodeError::AnswerLength { inquiry: self.name(), len: data.len(), expected })
            }
        };
        let on_off = |on: u8, off: u8| match data[0] {
            b if b == on => Ok(true),
            b if b == off => Ok(false),
            value => Err(DecodeError::AnswerValue { inquiry: self.name(), value }),
        };
        match self {
            Inquiry::Power => {
                need(1)?;
                Ok(Answer::Power(on_off(0x02, 0x03)?))
            }
            Inquiry::FocusMode => {
                need(1)?;
                Ok(Answer::FocusMode(if on_off(0x02, 0x03)? {
                    FocusMode::Auto
                } else {
                    FocusMode::Manual
                }))
            }
            Inquiry::ZoomPosition => {
                need(4)?;
                Ok(Answer::ZoomPosition(read_nibbles(data, 0, 2)?))
            }
            Inquiry::FocusPosition => {
                need(4)?;
                Ok(Answer::FocusPosition(read_nibbles(data, 0, 2)?))
            }
            Inquiry::Version => {
                need(7)?;
                let w = |i: usize| u16::from_be_bytes([data[i], data[i + 1]]);
                Ok(Answer::Version(Version {
                    vendor: w(0),
                    model: w(2),
                    rom: w(4),
                    max_socket: data[6],
                }))
            }
        }
    }
}

/// The focus mode a camera reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum FocusMode {
    /// Auto focus (`02`).
    Auto,
    /// Manual focus (`03`).
    Manual,
}

/// The answer to `CAM_VersionInq`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct Version {
    /// Vendor ID `GGGG` (`0020` = Sony).
    pub vendor: u16,
    /// Model ID `HHHH` (e.g. `046F` = FCB-EV7520).
    pub model: u16,
    /// ROM revision `JJJJ`.
    pub rom: u16,
    /// Maximum socket number `KK` (`02` on the FCB blocks).
    pub max_socket: u8,
}

/// The typed answer of an inquiry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Answer {
    /// Power on (`true`) or standby.
    Power(bool),
    /// The zoom position `pqrs` (0000 = wide end; 4000 = optical tele end on Sony's blocks).
    ZoomPosition(u16),
    /// The focus position `pqrs`.
    FocusPosition(u16),
    /// The focus mode.
    FocusMode(FocusMode),
    /// The interface version.
    Version(Version),
}

impl Answer {
    /// The inquiry this answers.
    pub fn inquiry(&self) -> Inquiry {
        match self {
            Answer::Power(_) => Inquiry::Power,
            Answer::ZoomPosition(_) => Inquiry::ZoomPosition,
            Answer::FocusPosition(_) => Inquiry::FocusPosition,
            Answer::FocusMode(_) => Inquiry::FocusMode,
            Answer::Version(_) => Inquiry::Version,
        }
    }

    /// The reply data, `None` for a version answer with an `FF` byte (which no packet can
    /// carry).
    pub fn data(&self) -> Option<Body> {
        let on_off = |b: bool| if b { 0x02 } else { 0x03 };
        match *self {
            Answer::Power(on) => Body::new(&[on_off(on)]),
            Answer::FocusMode(m) => Body::new(&[on_off(m == FocusMode::Auto)]),
            Answer::ZoomPosition(v) | Answer::FocusPosition(v) => Body::new(&nibbles(v)),
            Answer::Version(v) => {
                let [g0, g1] = v.vendor.to_be_bytes();
                let [h0, h1] = v.model.to_be_bytes();
                let [j0, j1] = v.rom.to_be_bytes();
                Body::new(&[g0, g1, h0, h1, j0, j1, v.max_socket])
            }
        }
    }
}

/// What a request asks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum RequestBody {
    /// A typed command (`01 …`).
    Command(Command),
    /// A typed inquiry (`09 …`).
    Inquiry(Inquiry),
    /// `CommandCancel`, `8x 2p FF`: cancel the command running in socket `p`.
    Cancel(Socket),
    /// `AddressSet`, `88 30 0w FF`: the camera that receives it takes address `w` and passes
    /// `w + 1` on; the packet that comes back to the controller carries the last address + 1.
    /// `w` is 1 to 8.
    AddressSet(u8),
    /// A well-formed request of a set this module does not type: the bytes between header and
    /// terminator.
    Other(Body),
}

/// A message from the controller to one camera or all of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct Request {
    /// Who it goes to.
    pub to: Recipient,
    /// What it asks.
    pub body: RequestBody,
}

impl Request {
    /// A command to camera `a`.
    pub fn command(a: Address, c: Command) -> Request {
        Request { to: Recipient::Camera(a), body: RequestBody::Command(c) }
    }

    /// An inquiry to camera `a`.
    pub fn inquiry(a: Address, q: Inquiry) -> Request {
        Request { to: Recipient::Camera(a), body: RequestBody::Inquiry(q) }
    }

    /// The broadcast `AddressSet` that numbers the chain from 1 (`88 30 01 FF`).
    pub fn address_set() -> Request {
        Request { to: Recipient::Broadcast, body: RequestBody::AddressSet(1) }
    }

    /// The broadcast `IF_Clear` (`88 01 00 01 FF`).
    pub fn if_clear_broadcast() -> Request {
        Request { to: Recipient::Broadcast, body: RequestBody::Command(Command::IfClear) }
    }

    /// The packet.
    pub fn encode(&self) -> Packet {
        let mut p = Packet::start(self.to.header());
        match self.body {
            RequestBody::Command(c) => encode_command(&mut p, c),
            RequestBody::Inquiry(q) => p.extend(&q.bytes()),
            RequestBody::Cancel(s) => p.push(0x20 | s.0),
            RequestBody::AddressSet(w) => p.extend(&[0x30, w & 0x0F]),
            RequestBody::Other(b) => p.extend(b.as_bytes()),
        }
        p.finish()
    }
}

fn encode_command(p: &mut Packet, c: Command) {
    const CAM: [u8; 2] = [0x01, 0x04];
    let (cat, arg): (u8, u8) = match c {
        Command::IfClear => {
            p.extend(&[0x01, 0x00, 0x01]);
            return;
        }
        Command::ZoomDirect(z) => {
            p.extend(&[0x01, 0x04, 0x47]);
            p.nibbles(z);
            return;
        }
        Command::FocusDirect(f) => {
            p.extend(&[0x01, 0x04, 0x48]);
            p.nibbles(f);
            return;
        }
        Command::ZoomFocusDirect { zoom, focus } => {
            p.extend(&[0x01, 0x04, 0x47]);
            p.nibbles(zoom);
            p.nibbles(focus);
            return;
        }
        Command::Power(on) => (0x00, if on { 0x02 } else { 0x03 }),
        Command::ZoomStop => (0x07, 0x00),
        Command::ZoomTele => (0x07, 0x02),
        Command::ZoomWide => (0x07, 0x03),
        Command::ZoomTeleAt(s) => (0x07, 0x20 | s.0),
        Command::ZoomWideAt(s) => (0x07, 0x30 | s.0),
        Command::FocusStop => (0x08, 0x00),
        Command::FocusFar => (0x08, 0x02),
        Command::FocusNear => (0x08, 0x03),
        Command::FocusFarAt(s) => (0x08, 0x20 | s.0),
        Command::FocusNearAt(s) => (0x08, 0x30 | s.0),
        Command::FocusAuto => (0x38, 0x02),
        Command::FocusManual => (0x38, 0x03),
        Command::FocusAutoManualToggle => (0x38, 0x10),
        Command::FocusOnePush => (0x18, 0x01),
        Command::FocusInfinity => (0x18, 0x02),
    };
    p.extend(&CAM);
    p.extend(&[cat, arg]);
}

/// The kinds of error reply (`z0 6y ee FF`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum ErrorKind {
    /// `01` message length error.
    MessageLength,
    /// `02` syntax error: unknown command or illegal parameters.
    Syntax,
    /// `03` command buffer full: both sockets busy.
    BufferFull,
    /// `04` command cancelled (by `CommandCancel`); no completion follows.
    Cancelled,
    /// `05` no socket: nothing runs in the socket named by `CommandCancel`, or no such socket.
    NoSocket,
    /// `41` command not executable in the current state (e.g. manual focus during auto
    /// focus).
    NotExecutable,
}

impl ErrorKind {
    /// The error code byte.
    pub fn code(self) -> u8 {
        match self {
            ErrorKind::MessageLength => 0x01,
            ErrorKind::Syntax => 0x02,
            ErrorKind::BufferFull => 0x03,
            ErrorKind::Cancelled => 0x04,
            ErrorKind::NoSocket => 0x05,
            ErrorKind::NotExecutable => 0x41,
        }
    }

    /// The kind of code `c`.
    pub fn from_code(c: u8) -> Option<ErrorKind> {
        Some(match c {
            0x01 => ErrorKind::MessageLength,
            0x02 => ErrorKind::Syntax,
            0x03 => ErrorKind::BufferFull,
            0x04 => ErrorKind::Cancelled,
            0x05 => ErrorKind::NoSocket,
            0x41 => ErrorKind::NotExecutable,
            _ => return None,
        })
    }
}

/// What a camera replies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum ReplyBody {
    /// ACK `z0 4y FF`: the command was accepted into socket `y` (1 to 15).
    Ack(Socket),
    /// Completion `z0 5y FF`: the command in socket `y` has been executed (`z0 50 FF`: an
    /// `IF_Clear` done).
    Completion(Socket),
    /// Inquiry answer `z0 50 <data> FF`, 1 to 13 data bytes, read with
    /// [`Inquiry::parse_answer`].
    Answer(Body),
    /// Error `z0 6y ee FF`.
    Error {
        /// The socket (0 for syntax error, buffer full and errors to inquiries).
        socket: Socket,
        /// What went wrong.
        kind: ErrorKind,
    },
    /// `z0 38 FF`, network change: sent at power-up; the addresses must be set again.
    NetworkChange,
    /// A well-formed reply of a kind this module does not type (e.g. the FCB blocks'
    /// continuous zoom position output `y0 07 04 69 …`): the bytes between header and
    /// terminator.
    Other(Body),
}

/// A message from a camera to the controller (header `z0`, z = address + 8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct Reply {
    /// The camera that sent it.
    pub from: Address,
    /// What it says.
    pub body: ReplyBody,
}

impl Reply {
    /// The inquiry reply of camera `from` carrying `answer`; `None` if the answer cannot be
    /// coded (a version field holding `FF`).
    pub fn with_answer(from: Address, answer: &Answer) -> Option<Reply> {
        answer.data().map(|d| Reply { from, body: ReplyBody::Answer(d) })
    }

    /// The typed answer to `q`, if this is an inquiry answer.
    pub fn answer(&self, q: Inquiry) -> Result<Answer, DecodeError> {
        match &self.body {
            ReplyBody::Answer(d) => q.parse_answer(d.as_bytes()),
            _ => Err(DecodeError::NotAnAnswer),
        }
    }

    /// The packet.
    pub fn encode(&self) -> Packet {
        let mut p = Packet::start((self.from.0 + 8) << 4);
        match self.body {
            ReplyBody::Ack(s) => p.push(0x40 | s.0),
            ReplyBody::Completion(s) => p.push(0x50 | s.0),
            ReplyBody::Answer(d) => {
                p.push(0x50);
                p.extend(d.as_bytes());
            }
            ReplyBody::Error { socket, kind } => p.extend(&[0x60 | socket.0, kind.code()]),
            ReplyBody::NetworkChange => p.push(0x38),
            ReplyBody::Other(b) => p.extend(b.as_bytes()),
        }
        p.finish()
    }
}

/// One VISCA message, either direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Message {
    /// Controller to camera(s).
    Request(Request),
    /// Camera to controller.
    Reply(Reply),
}

impl Message {
    /// The packet.
    pub fn encode(&self) -> Packet {
        match self {
            Message::Request(r) => r.encode(),
            Message::Reply(r) => r.encode(),
        }
    }
}

/// What a header byte says, if it is one the controller–camera link uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeaderKind {
    /// `8x`, x = 1 to 7: controller to camera x.
    Request(Address),
    /// `88`: controller to every camera.
    Broadcast,
    /// `z0`, z = 9 to F: camera z − 8 to the controller.
    Reply(Address),
}

/// The meaning of header byte `b`, `None` for every other byte.
pub fn header_kind(b: u8) -> Option<HeaderKind> {
    match b {
        0x81..=0x87 => Some(HeaderKind::Request(Address(b & 0x07))),
        BROADCAST_HEADER => Some(HeaderKind::Broadcast),
        0x90 | 0xA0 | 0xB0 | 0xC0 | 0xD0 | 0xE0 | 0xF0 => {
            Some(HeaderKind::Reply(Address((b >> 4) - 8)))
        }
        _ => None,
    }
}

/// Decodes one whole packet, header through `FF`.
pub fn decode(packet: &[u8]) -> Result<Message, DecodeError> {
    let len = packet.len();
    if !(MIN_PACKET_LEN..=MAX_PACKET_LEN).contains(&len) {
        return Err(DecodeError::Length { len });
    }
    if packet[len - 1] != TERMINATOR {
        return Err(DecodeError::Unterminated);
    }
    if let Some(index) = packet[..len - 1].iter().position(|&b| b == TERMINATOR) {
        return Err(DecodeError::EmbeddedTerminator { index });
    }
    let body = &packet[1..len - 1];
    match header_kind(packet[0]).ok_or(DecodeError::Header(packet[0]))? {
        HeaderKind::Request(a) => {
            Ok(Message::Request(Request { to: Recipient::Camera(a), body: decode_request(body)? }))
        }
        HeaderKind::Broadcast => {
            let b = match body {
                [0x30, w] if (1..=8).contains(w) => RequestBody::AddressSet(*w),
                [0x30, ..] => return Err(DecodeError::Malformed { what: "AddressSet" }),
                _ => decode_request(body)?,
            };
            Ok(Message::Request(Request { to: Recipient::Broadcast, body: b }))
        }
        HeaderKind::Reply(a) => Ok(Message::Reply(Reply { from: a, body: decode_reply(body)? })),
    }
}

fn other(body: &[u8]) -> Body {
    // `decode` has checked length and terminator, so the body always fits.
    Body::new(body).unwrap_or(Body { buf: [0; MAX_PACKET_LEN - 2], len: 0 })
}

fn decode_request(body: &[u8]) -> Result<RequestBody, DecodeError> {
    use Command as C;
    let speed = |b: u8| Speed(b & 0x0F);
    let c = match body {
        [b] if b & 0xF0 == 0x20 => return Ok(RequestBody::Cancel(Socket(b & 0x0F))),
        [0x01, 0x00, 0x01] => C::IfClear,
        [0x01, 0x04, 0x00, a] => match a {
            0x02 => C::Power(true),
            0x03 => C::Power(false),
            _ => return Err(DecodeError::Malformed { what: "CAM_Power" }),
        },
        [0x01, 0x04, 0x07, a] => match a {
            0x00 => C::ZoomStop,
            0x02 => C::ZoomTele,
            0x03 => C::ZoomWide,
            0x20..=0x27 => C::ZoomTeleAt(speed(*a)),
            0x30..=0x37 => C::ZoomWideAt(speed(*a)),
            _ => return Err(DecodeError::Malformed { what: "CAM_Zoom" }),
        },
        [0x01, 0x04, 0x08, a] => match a {
            0x00 => C::FocusStop,
            0x02 => C::FocusFar,
            0x03 => C::FocusNear,
            0x20..=0x27 => C::FocusFarAt(speed(*a)),
            0x30..=0x37 => C::FocusNearAt(speed(*a)),
            _ => return Err(DecodeError::Malformed { what: "CAM_Focus" }),
        },
        [0x01, 0x04, 0x38, a] => match a {
            0x02 => C::FocusAuto,
            0x03 => C::FocusManual,
            0x10 => C::FocusAutoManualToggle,
            _ => return Err(DecodeError::Malformed { what: "CAM_Focus mode" }),
        },
        [0x01, 0x04, 0x18, a] => match a {
            0x01 => C::FocusOnePush,
            0x02 => C::FocusInfinity,
            _ => return Err(DecodeError::Malformed { what: "CAM_Focus trigger" }),
        },
        [0x01, 0x04, 0x47, rest @ ..] => match rest.len() {
            4 => C::ZoomDirect(read_nibbles(body, 3, 1)?),
            8 => C::ZoomFocusDirect {
                zoom: read_nibbles(body, 3, 1)?,
                focus: read_nibbles(body, 7, 1)?,
            },
            _ => return Err(DecodeError::Malformed { what: "CAM_Zoom Direct" }),
        },
        [0x01, 0x04, 0x48, rest @ ..] => match rest.len() {
            4 => C::FocusDirect(read_nibbles(body, 3, 1)?),
            _ => return Err(DecodeError::Malformed { what: "CAM_Focus Direct" }),
        },
        [0x01, 0x04, 0x00 | 0x07 | 0x08 | 0x38 | 0x18, ..] | [0x01, 0x00, 0x01, ..] => {
            return Err(DecodeError::Malformed { what: "camera command" });
        }
        [0x09, rest @ ..] => {
            let q = match rest {
                [0x04, 0x00] => Inquiry::Power,
                [0x04, 0x47] => Inquiry::ZoomPosition,
                [0x04, 0x48] => Inquiry::FocusPosition,
                [0x04, 0x38] => Inquiry::FocusMode,
                [0x00, 0x02] => Inquiry::Version,
                [0x04, 0x00 | 0x47 | 0x48 | 0x38, ..] | [0x00, 0x02, ..] => {
                    return Err(DecodeError::Malformed { what: "inquiry" });
                }
                _ => return Ok(RequestBody::Other(other(body))),
            };
            return Ok(RequestBody::Inquiry(q));
        }
        _ => return Ok(RequestBody::Other(other(body))),
    };
    Ok(RequestBody::Command(c))
}

fn decode_reply(body: &[u8]) -> Result<ReplyBody, DecodeError> {
    let (&first, rest) = body.split_first().ok_or(DecodeError::Length { len: 2 })?;
    let y = Socket(first & 0x0F);
    Ok(match (first & 0xF0, rest) {
        (0x40, []) if y.0 != 0 => ReplyBody::Ack(y),
        (0x40, _) => return Err(DecodeError::Malformed { what: "ACK" }),
        (0x50, []) => ReplyBody::Completion(y),
        (0x50, data) if y.0 == 0 => ReplyBody::Answer(other(data)),
        (0x50, _) => return Err(DecodeError::Malformed { what: "completion" }),
        (0x60, [code]) => match ErrorKind::from_code(*code) {
            Some(kind) => ReplyBody::Error { socket: y, kind },
            None => return Err(DecodeError::ErrorCode(*code)),
        },
        (0x60, _) => return Err(DecodeError::Malformed { what: "error reply" }),
        _ if body == [0x38] => ReplyBody::NetworkChange,
        _ => ReplyBody::Other(other(body)),
    })
}
