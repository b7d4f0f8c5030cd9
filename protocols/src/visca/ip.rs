//! VISCA over IP: one VISCA packet (or a control message) per UDP datagram, behind an 8-byte
//! header.
//!
//! ```text
//!  byte 0–1        2–3              4–7               8 …
//!  payload type    payload length   sequence number   payload (1–16 bytes)
//!  (big-endian)    (big-endian)     (big-endian)
//! ```
//!
//! The controller numbers every message it sends; the camera copies the number of the message
//! it answers into its reply, so a reply is matched to its request by number (UDP loses and
//! reorders). A controller that times out resends with the *same* number. The control command
//! RESET (`01`) sets the camera's expected number back to 0; the camera answers it with the
//! control reply ACK (`01`) and the controller starts again from 0. A camera that receives a
//! number it did not expect, or a message of the wrong type, sends the control command ERROR
//! (`0F 01` / `0F 02`).
//!
//! On VISCA over IP the camera's address is always 1 (`81` requests, `90` replies).

use super::error::IpError;
use super::message::{self, MAX_PACKET_LEN, Message, Packet};
use serde::Serialize;

/// The camera's UDP port.
pub const PORT: u16 = 52381;
/// The header's size.
pub const HEADER_LEN: usize = 8;
/// The longest datagram: header and a 16-byte payload.
pub const MAX_DATAGRAM_LEN: usize = HEADER_LEN + MAX_PACKET_LEN;

/// The payload types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum PayloadType {
    /// `0100`, a VISCA command.
    Command,
    /// `0110`, a VISCA inquiry.
    Inquiry,
    /// `0111`, a VISCA reply (ACK, completion, error or inquiry answer).
    Reply,
    /// `0120`, a VISCA device setting command.
    DeviceSetting,
    /// `0200`, a control command (RESET, ERROR).
    Control,
    /// `0201`, a control reply (ACK).
    ControlReply,
}

impl PayloadType {
    /// The 16-bit code.
    pub fn code(self) -> u16 {
        match self {
            PayloadType::Command => 0x0100,
            PayloadType::Inquiry => 0x0110,
            PayloadType::Reply => 0x0111,
            PayloadType::DeviceSetting => 0x0120,
            PayloadType::Control => 0x0200,
            PayloadType::ControlReply => 0x0201,
        }
    }

    /// The type of code `c`.
    pub fn from_code(c: u16) -> Option<PayloadType> {
        Some(match c {
            0x0100 => PayloadType::Command,
            0x0110 => PayloadType::Inquiry,
            0x0111 => PayloadType::Reply,
            0x0120 => PayloadType::DeviceSetting,
            0x0200 => PayloadType::Control,
            0x0201 => PayloadType::ControlReply,
            _ => return None,
        })
    }
}

/// The two abnormalities a camera reports with the control command ERROR.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum ControlError {
    /// `0F 01`: abnormal sequence number.
    SequenceNumber,
    /// `0F 02`: abnormal message (message type).
    Message,
}

/// A control message (payload types 0200 and 0201).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Control {
    /// RESET (`01`, type 0200): set the sequence number back to 0.
    Reset,
    /// ERROR (`0F yy`, type 0200).
    Error(ControlError),
    /// ACK (`01`, type 0201): the reply to RESET.
    Ack,
}

/// A datagram's content.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Payload {
    /// A VISCA packet (payload types 0100, 0110, 0111, 0120).
    Visca(Message),
    /// A control message.
    Control(Control),
}

/// One decoded datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct Datagram {
    /// The header's payload type.
    pub payload_type: PayloadType,
    /// The header's sequence number.
    pub sequence: u32,
    /// The payload.
    pub payload: Payload,
}

/// An encoded datagram, at most 24 bytes.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Encoded {
    buf: [u8; MAX_DATAGRAM_LEN],
    len: u8,
}

impl Encoded {
    /// The bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf[..usize::from(self.len)]
    }
}

impl std::fmt::Debug for Encoded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Encoded({:02X?})", self.as_bytes())
    }
}

fn frame(payload_type: PayloadType, sequence: u32, payload: &[u8]) -> Encoded {
    let mut buf = [0; MAX_DATAGRAM_LEN];
    buf[0..2].copy_from_slice(&payload_type.code().to_be_bytes());
    buf[2..4].copy_from_slice(&(payload.len() as u16).to_be_bytes());
    buf[4..8].copy_from_slice(&sequence.to_be_bytes());
    buf[8..8 + payload.len()].copy_from_slice(payload);
    Encoded { buf, len: (HEADER_LEN + payload.len()) as u8 }
}

/// The payload type a VISCA message travels as: replies as 0111, inquiries (`09 …`) as 0110,
/// broadcasts (`88 …`: `AddressSet`, broadcast `IF_Clear`) as 0120 device setting commands,
/// every other request as 0100 (as the `visca-over-ip` client sends `IF_Clear` to address 1).
pub fn payload_type_of(m: &Message) -> PayloadType {
    use message::{Recipient, RequestBody};
    match m {
        Message::Reply(_) => PayloadType::Reply,
        Message::Request(r) if r.to == Recipient::Broadcast => PayloadType::DeviceSetting,
        Message::Request(r) => match r.body {
            RequestBody::Inquiry(_) => PayloadType::Inquiry,
            RequestBody::Other(b) if b.as_bytes().first() == Some(&0x09) => PayloadType::Inquiry,
            _ => PayloadType::Command,
        },
    }
}

impl Datagram {
    /// A datagram carrying VISCA message `m` under its usual payload type
    /// ([`payload_type_of`]).
    pub fn visca(sequence: u32, m: Message) -> Datagram {
        Datagram { payload_type: payload_type_of(&m), sequence, payload: Payload::Visca(m) }
    }

    /// A control datagram (0200 for RESET and ERROR, 0201 for ACK).
    pub fn control(sequence: u32, c: Control) -> Datagram {
        let payload_type =
            if c == Control::Ack { PayloadType::ControlReply } else { PayloadType::Control };
        Datagram { payload_type, sequence, payload: Payload::Control(c) }
    }

    /// The datagram's bytes (the header's payload type as given, even if it does not fit the
    /// payload: a test can build wrong ones).
    pub fn encode(&self) -> Encoded {
        match self.payload {
            Payload::Visca(m) => {
                let p: Packet = m.encode();
                frame(self.payload_type, self.sequence, p.as_bytes())
            }
            Payload::Control(c) => {
                let b: &[u8] = match c {
                    Control::Reset | Control::Ack => &[0x01],
                    Control::Error(ControlError::SequenceNumber) => &[0x0F, 0x01],
                    Control::Error(ControlError::Message) => &[0x0F, 0x02],
                };
                frame(self.payload_type, self.sequence, b)
            }
        }
    }
}

/// Decodes one datagram. Strict: the size must be the header's, the payload type known, the
/// payload a valid VISCA packet of the direction its type says (requests for 0100/0110/0120,
/// replies for 0111) or a defined control message.
pub fn decode(datagram: &[u8]) -> Result<Datagram, IpError> {
    if datagram.len() < HEADER_LEN {
        return Err(IpError::Short(datagram.len()));
    }
    let code = u16::from_be_bytes([datagram[0], datagram[1]]);
    let payload_type = PayloadType::from_code(code).ok_or(IpError::PayloadType(code))?;
    let len = u16::from_be_bytes([datagram[2], datagram[3]]);
    if len == 0 || usize::from(len) > MAX_PACKET_LEN {
        return Err(IpError::PayloadLength(len));
    }
    let expected = HEADER_LEN + usize::from(len);
    if datagram.len() != expected {
        return Err(IpError::Size { expected, got: datagram.len() });
    }
    let sequence = u32::from_be_bytes([datagram[4], datagram[5], datagram[6], datagram[7]]);
    let p = &datagram[HEADER_LEN..];
    let payload = match payload_type {
        PayloadType::Control | PayloadType::ControlReply => {
            let c = match (payload_type, p) {
                (PayloadType::Control, [0x01]) => Control::Reset,
                (PayloadType::Control, [0x0F, 0x01]) => {
                    Control::Error(ControlError::SequenceNumber)
                }
                (PayloadType::Control, [0x0F, 0x02]) => Control::Error(ControlError::Message),
                (PayloadType::ControlReply, [0x01]) => Control::Ack,
                _ => {
                    let mut b = [0; 2];
                    for (d, s) in b.iter_mut().zip(p) {
                        *d = *s;
                    }
                    return Err(IpError::Control(b));
                }
            };
            Payload::Control(c)
        }
        _ => {
            let m = message::decode(p)?;
            let ok = matches!(
                (payload_type, &m),
                (PayloadType::Reply, Message::Reply(_))
                    | (
                        PayloadType::Command | PayloadType::Inquiry | PayloadType::DeviceSetting,
                        Message::Request(_)
                    )
            );
            if !ok {
                let found = if matches!(m, Message::Reply(_)) { "reply" } else { "request" };
                return Err(IpError::Direction { payload_type: code, found });
            }
            Payload::Visca(m)
        }
    };
    Ok(Datagram { payload_type, sequence, payload })
}

/// The controller's sequence numbers: each new message takes the next one (wrapping from
/// 2³² − 1 to 0), a resend takes the same again, and a RESET starts over from 0.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sequencer {
    next: u32,
    last: Option<u32>,
}

impl Sequencer {
    /// Starts at 0, as after a RESET.
    pub fn new() -> Sequencer {
        Sequencer::default()
    }

    /// Numbering that continues from `next` (a controller that resumes a session).
    pub fn starting_at(next: u32) -> Sequencer {
        Sequencer { next, last: None }
    }

    /// The number for a new message.
    pub fn take(&mut self) -> u32 {
        let n = self.next;
        self.next = n.wrapping_add(1);
        self.last = Some(n);
        n
    }

    /// The number of the last message, for a resend (`None` before the first).
    pub fn resend(&self) -> Option<u32> {
        self.last
    }

    /// RESET sent: the numbering starts over. The RESET datagram itself takes the number
    /// returned here (the camera ignores it).
    pub fn reset(&mut self) -> u32 {
        let n = self.next;
        self.next = 0;
        self.last = None;
        n
    }

    /// Whether `reply` answers the last message sent.
    pub fn answers_last(&self, reply: &Datagram) -> bool {
        self.last == Some(reply.sequence)
    }
}
