//! The error types of the VISCA codec.

/// Why a VISCA packet (one message, header through `FF`) does not decode. No input panics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, thiserror::Error)]
pub enum DecodeError {
    /// Shorter than the 3 bytes of the shortest message (`8x 2p FF`, `z0 38 FF`) or longer
    /// than the 16 bytes VISCA allows.
    #[error("packet of {len} bytes: VISCA packets are 3 to 16 bytes")]
    Length {
        /// The packet's length.
        len: usize,
    },
    /// The last byte is not the terminator `FF`.
    #[error("packet does not end in the terminator FF")]
    Unterminated,
    /// An `FF` before the end: `FF` only ever terminates a packet.
    #[error("terminator FF inside the packet at byte {index}")]
    EmbeddedTerminator {
        /// Its position in the packet.
        index: usize,
    },
    /// A header byte that is neither a controller's request (`81`–`87`, broadcast `88`) nor a
    /// camera's reply to the controller (`90`–`F0`, low nibble 0).
    #[error("header byte {0:#04x} is neither a request to a camera (81-88) nor a reply (90-F0)")]
    Header(u8),
    /// A parameter byte of a nibble-coded field (`0p 0q 0r 0s`) above `0F`.
    #[error("byte {index} = {value:#04x} of a nibble-coded field is above 0F")]
    Nibble {
        /// Its position in the packet.
        index: usize,
        /// The byte.
        value: u8,
    },
    /// A message of a known command or inquiry set whose parameter or length is not one the
    /// documentation defines (e.g. `8x 01 04 07 45 FF`, `8x 09 04 47 00 FF`).
    #[error("malformed {what}")]
    Malformed {
        /// The message set.
        what: &'static str,
    },
    /// An error reply `z0 6y ee FF` whose code `ee` is none of 01, 02, 03, 04, 05, 41.
    #[error("error reply with unknown code {0:#04x}")]
    ErrorCode(u8),
    /// An inquiry reply whose data does not have the length or values of that inquiry's
    /// answer.
    #[error("reply to {inquiry} has {len} data bytes where {expected} are defined")]
    AnswerLength {
        /// The inquiry answered.
        inquiry: &'static str,
        /// Data bytes in the reply.
        len: usize,
        /// Data bytes the answer has.
        expected: usize,
    },
    /// An inquiry reply whose data length is right but whose value is not defined (e.g. a
    /// power state other than 02/03).
    #[error("reply to {inquiry} carries undefined value {value:#04x}")]
    AnswerValue {
        /// The inquiry answered.
        inquiry: &'static str,
        /// The undefined byte.
        value: u8,
    },
    /// An ACK or completion that the decoded reply is not (wanted by [`super::Reply::answer`]).
    #[error("reply is not an inquiry answer")]
    NotAnAnswer,
}

/// Why a VISCA-over-IP datagram does not decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum IpError {
    /// Fewer than the 8 header bytes.
    #[error("datagram of {0} bytes is shorter than the 8-byte header")]
    Short(usize),
    /// A payload type that is none of 0100, 0110, 0111, 0120, 0200, 0201.
    #[error("unknown payload type {0:#06x}")]
    PayloadType(u16),
    /// A payload length of 0 or above 16.
    #[error("payload length {0}: 1 to 16 bytes allowed")]
    PayloadLength(u16),
    /// The datagram's size is not 8 + the payload length.
    #[error("datagram of {got} bytes where the header says {expected}")]
    Size {
        /// 8 + the header's payload length.
        expected: usize,
        /// The datagram's size.
        got: usize,
    },
    /// A VISCA payload (command, inquiry, reply, device setting) that is not a VISCA packet.
    #[error("VISCA payload: {0}")]
    Visca(#[from] DecodeError),
    /// A VISCA payload of the wrong direction for its payload type (e.g. a camera reply sent
    /// as payload type 0100 command).
    #[error("payload type {payload_type:#06x} carries a {found}")]
    Direction {
        /// The header's payload type.
        payload_type: u16,
        /// What the payload decoded as.
        found: &'static str,
    },
    /// A control command or control reply payload that is not RESET (`01`), ERROR
    /// (`0F 01`/`0F 02`) or ACK (`01`).
    #[error("undefined control payload {0:02x?}")]
    Control([u8; 2]),
}
