//! CANopen (CiA 301) frames of the pod's gimbal bus, the CiA 406 encoder position value, and
//! the pod's bus profile.
//!
//! * [`CanOpenMessage`] — every frame of CiA 301's predefined connection set, decoded from and
//!   encoded back to a [`CanFrame`] (lossless: `encode(decode(f)) == f`).
//! * [`encoder`] — CiA 406 absolute encoder position (object 0x6004) in a TPDO → axis angle.
//! * [`profile`] — [`GimbalCanProfile`]: which node is which, and the pod-level meaning of a
//!   frame ([`PodCanMessage`]), serialisable as JSON for `podctl decode`.
//!
//! # The predefined connection set (CiA 301 §7.3.5)
//!
//! An 11-bit COB-ID is a 4-bit function code and a 7-bit node id (1..=127):
//!
//! | COB-ID | object | data |
//! |---|---|---|
//! | 0x000 | NMT node control | command specifier, target node (0 = all) |
//! | 0x080 | SYNC | none, or a 1-byte counter (1..=240) |
//! | 0x080 + node | EMCY | u16 error code (LE), u8 error register, 5 manufacturer bytes |
//! | 0x100 | TIME | u32 ms after midnight (28 bits used), u16 days since 1984-01-01 |
//! | 0x180/0x280/0x380/0x480 + node | TPDO1..4 | application data, 0–8 bytes |
//! | 0x200/0x300/0x400/0x500 + node | RPDO1..4 | application data, 0–8 bytes |
//! | 0x580 + node | SDO server → client | 8 bytes: command, u16 index (LE), subindex, 4 data |
//! | 0x600 + node | SDO client → server | same layout |
//! | 0x700 + node | NMT error control (heartbeat, boot-up, node guarding) | 1 byte state |
//! | 0x7E4 / 0x7E5 | LSS slave → master / master → slave (CiA 305) | 8 bytes |
//!
//! All multi-byte CANopen values are little-endian.

pub mod encoder;
pub mod profile;

use core::fmt;

use serde::{Serialize, Serializer};

use crate::can::{CanFrame, CanFrameError};

pub use encoder::{Direction, EncoderAxisConfig, EncoderConfigError};
pub use profile::{Axis, GimbalCanProfile, PodCanMessage};

/// COB-ID of the NMT node-control frame.
pub const NMT_COB_ID: u16 = 0x000;
/// COB-ID of SYNC.
pub const SYNC_COB_ID: u16 = 0x080;
/// Base of the EMCY COB-IDs (0x080 + node).
pub const EMCY_BASE: u16 = 0x080;
/// COB-ID of TIME.
pub const TIME_COB_ID: u16 = 0x100;
/// Base of the SDO server → client COB-IDs (0x580 + node).
pub const SDO_TX_BASE: u16 = 0x580;
/// Base of the SDO client → server COB-IDs (0x600 + node).
pub const SDO_RX_BASE: u16 = 0x600;
/// Base of the NMT error-control (heartbeat) COB-IDs (0x700 + node).
pub const HEARTBEAT_BASE: u16 = 0x700;
/// COB-ID of LSS slave → master (CiA 305).
pub const LSS_RESPONSE_COB_ID: u16 = 0x7E4;
/// COB-ID of LSS master → slave (CiA 305).
pub const LSS_REQUEST_COB_ID: u16 = 0x7E5;

/// COB-ID of TPDO `n` (1..=4) of `node` (1..=127): 0x180/0x280/0x380/0x480 + node.
/// Out-of-range arguments give a meaningless (but non-panicking) value.
pub const fn tpdo_cob_id(n: u8, node: u8) -> u16 {
    (0x080 + 0x100 * n as u16).wrapping_add(node as u16)
}

/// COB-ID of RPDO `n` (1..=4) of `node` (1..=127): 0x200/0x300/0x400/0x500 + node.
/// Out-of-range arguments give a meaningless (but non-panicking) value.
pub const fn rpdo_cob_id(n: u8, node: u8) -> u16 {
    (0x100 + 0x100 * n as u16).wrapping_add(node as u16)
}

/// Whether `node` is a valid CANopen node id (1..=127).
pub const fn is_valid_node(node: u8) -> bool {
    node >= 1 && node <= 127
}

/// Up to eight data bytes, stored inline (no allocation). Serialises as upper-case hex
/// (`"DEADBEEF"`), like candump's compact form.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Payload {
    len: u8,
    bytes: [u8; 8],
}

impl Payload {
    /// Copy `data` (at most 8 bytes).
    pub fn new(data: &[u8]) -> Result<Self, CanFrameError> {
        if data.len() > 8 {
            return Err(CanFrameError::TooLong(data.len()));
        }
        let mut bytes = [0u8; 8];
        bytes[..data.len()].copy_from_slice(data);
        Ok(Self { len: data.len() as u8, bytes })
    }
    /// The bytes.
    pub fn as_slice(&self) -> &[u8] {
        &self.bytes[..usize::from(self.len)]
    }
}

impl fmt::Debug for Payload {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Payload({self})")
    }
}

impl fmt::Display for Payload {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for b in self.as_slice() {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

impl Serialize for Payload {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Serialise a fixed byte array as upper-case hex, like [`Payload`].
fn ser_hex<S: Serializer, const N: usize>(bytes: &[u8; N], s: S) -> Result<S::Ok, S::Error> {
    // N ≤ 8 everywhere it is used.
    Payload::new(bytes).unwrap_or_default().serialize(s)
}

/// NMT node-control command specifier (CiA 301 §7.2.8.3.1.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NmtCommand {
    /// 0x01: start remote node (→ operational).
    Start,
    /// 0x02: stop remote node (→ stopped).
    Stop,
    /// 0x80: enter pre-operational.
    EnterPreOperational,
    /// 0x81: reset node (application and communication).
    ResetNode,
    /// 0x82: reset communication.
    ResetCommunication,
}

impl NmtCommand {
    /// The command specifier byte.
    pub const fn code(self) -> u8 {
        match self {
            Self::Start => 0x01,
            Self::Stop => 0x02,
            Self::EnterPreOperational => 0x80,
            Self::ResetNode => 0x81,
            Self::ResetCommunication => 0x82,
        }
    }
    /// Decode a command specifier byte.
    pub const fn from_code(cs: u8) -> Option<Self> {
        Some(match cs {
            0x01 => Self::Start,
            0x02 => Self::Stop,
            0x80 => Self::EnterPreOperational,
            0x81 => Self::ResetNode,
            0x82 => Self::ResetCommunication,
            _ => return None,
        })
    }
}

/// NMT state reported by heartbeat / node guarding (CiA 301 §7.2.8.3.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NmtState {
    /// 0x00: boot-up (the node's first message after initialisation).
    BootUp,
    /// 0x04: stopped.
    Stopped,
    /// 0x05: operational.
    Operational,
    /// 0x7F: pre-operational.
    PreOperational,
}

impl NmtState {
    /// The state value (bits 0..=6 of the error-control byte).
    pub const fn code(self) -> u8 {
        match self {
            Self::BootUp => 0x00,
            Self::Stopped => 0x04,
            Self::Operational => 0x05,
            Self::PreOperational => 0x7F,
        }
    }
    /// Decode a state value (toggle bit already removed).
    pub const fn from_code(v: u8) -> Option<Self> {
        Some(match v {
            0x00 => Self::BootUp,
            0x04 => Self::Stopped,
            0x05 => Self::Operational,
            0x7F => Self::PreOperational,
            _ => return None,
        })
    }
}

/// One CANopen message of the predefined connection set.
///
/// Serialises (JSON) with a `kind` tag and snake_case keys, e.g.
/// `{"kind":"heartbeat","node":4,"nmt_state":"boot_up","toggle":false}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum CanOpenMessage {
    /// NMT node control (COB-ID 0x000).
    Nmt {
        /// The command.
        #[serde(rename = "nmt_command")]
        command: NmtCommand,
        /// Target node, 0 = all nodes.
        node: u8,
    },
    /// SYNC (COB-ID 0x080), with the optional counter byte (CiA 301 object 0x1019).
    Sync {
        /// The counter (1..=240 on a conforming producer) or `None` for an empty SYNC.
        #[serde(rename = "sync_counter")]
        counter: Option<u8>,
    },
    /// Emergency (0x080 + node).
    Emcy {
        /// Producing node.
        node: u8,
        /// Emergency error code (CiA 301 Table 22; 0x0000 = error reset / no error).
        error_code: u16,
        /// Error register (object 0x1001): bit 0 generic, 1 current, 2 voltage,
        /// 3 temperature, 4 communication, 5 device profile, 7 manufacturer.
        error_register: u8,
        /// Manufacturer-specific error field (5 bytes; JSON: hex string).
        #[serde(serialize_with = "ser_hex")]
        data: [u8; 5],
    },
    /// TIME (COB-ID 0x100): CiA 301 TIME_OF_DAY.
    Time {
        /// Milliseconds after midnight (bits 0..=27; bits 28..=31 are reserved and kept as sent).
        ms_after_midnight: u32,
        /// Days since 1984-01-01.
        days_since_1984: u16,
    },
    /// Transmit PDO `pdo` (1..=4) of `node`.
    Tpdo {
        /// PDO number 1..=4.
        pdo: u8,
        /// Producing node.
        node: u8,
        /// Mapped application data.
        data: Payload,
    },
    /// Receive PDO `pdo` (1..=4) of `node`.
    Rpdo {
        /// PDO number 1..=4.
        pdo: u8,
        /// Consuming node.
        node: u8,
        /// Mapped application data.
        data: Payload,
    },
    /// A remote request for TPDO `pdo` of `node` (RTR frame on the TPDO's COB-ID).
    TpdoRequest {
        /// PDO number 1..=4.
        pdo: u8,
        /// Node asked.
        node: u8,
        /// Requested length (DLC of the RTR frame).
        len: u8,
    },
    /// SDO client → server (0x600 + node).
    SdoRequest {
        /// Server node.
        node: u8,
        /// The SDO frame.
        #[serde(flatten)]
        sdo: SdoFrame,
    },
    /// SDO server → client (0x580 + node).
    SdoResponse {
        /// Server node.
        node: u8,
        /// The SDO frame.
        #[serde(flatten)]
        sdo: SdoFrame,
    },
    /// Heartbeat / boot-up / node-guarding response (0x700 + node).
    Heartbeat {
        /// Producing node.
        node: u8,
        /// NMT state.
        #[serde(rename = "nmt_state")]
        state: NmtState,
        /// Node-guarding toggle bit (bit 7); always clear in heartbeats and boot-up.
        toggle: bool,
    },
    /// Node-guarding remote request (RTR on 0x700 + node).
    NodeGuardRequest {
        /// Node asked.
        node: u8,
        /// DLC of the RTR frame (1 by CiA 301; kept as received).
        len: u8,
    },
    /// LSS master → slave (0x7E5).
    LssRequest {
        /// The 8 bytes (command specifier first).
        data: Payload,
    },
    /// LSS slave → master (0x7E4).
    LssResponse {
        /// The 8 bytes (command specifier first).
        data: Payload,
    },
}

/// An SDO frame: command byte, object index and subindex, four data bytes (CiA 301 §7.2.4.3).
///
/// For initiate and abort frames `index`/`subindex` address the object; for segment frames
/// bytes 1..=7 are all segment data, and `index`/`subindex`/`data` just hold those bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct SdoFrame {
    /// Byte 0: client/server command specifier (bits 7..=5) and its flags.
    pub command: u8,
    /// Bytes 1..=2: object index (LE).
    pub index: u16,
    /// Byte 3: subindex.
    pub subindex: u8,
    /// Bytes 4..=7 (JSON: hex string).
    #[serde(serialize_with = "ser_hex")]
    pub data: [u8; 4],
}

impl SdoFrame {
    fn from_bytes(b: &[u8; 8]) -> Self {
        Self {
            command: b[0],
            index: u16::from_le_bytes([b[1], b[2]]),
            subindex: b[3],
            data: [b[4], b[5], b[6], b[7]],
        }
    }
    fn to_bytes(self) -> [u8; 8] {
        let i = self.index.to_le_bytes();
        let d = self.data;
        [self.command, i[0], i[1], self.subindex, d[0], d[1], d[2], d[3]]
    }
    /// Bits 7..=5 of the command byte: the command specifier (ccs for requests, scs for
    /// responses).
    pub fn specifier(&self) -> u8 {
        self.command >> 5
    }
    /// The data of an expedited initiate frame (`e` bit 1 set): with the size bit `s` set, the
    /// first `4 − n` bytes (`n` = bits 3..=2); without it, all four (size unspecified).
    /// `None` when the frame is not expedited.
    pub fn expedited_data(&self) -> Option<&[u8]> {
        if self.command & 0x02 == 0 {
            return None;
        }
        if self.command & 0x01 != 0 {
            let n = usize::from((self.command >> 2) & 0x03);
            Some(&self.data[..4 - n])
        } else {
            Some(&self.data)
        }
    }
    /// The abort code (bytes 4..=7, LE) when the command is an abort (specifier 4).
    pub fn abort_code(&self) -> Option<u32> {
        (self.specifier() == 4).then(|| u32::from_le_bytes(self.data))
    }
}

/// What an SDO frame does, from its command specifier and direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SdoAction {
    /// Client asks to write (initiate download, ccs 1).
    InitiateDownload,
    /// Server accepts a write (scs 3).
    InitiateDownloadResponse,
    /// Client asks to read (initiate upload, ccs 2).
    InitiateUpload,
    /// Server answers a read (scs 2).
    InitiateUploadResponse,
    /// Segment transfer (ccs/scs 0, 1, 3 in segmented transfers).
    Segment,
    /// Abort (cs 4), with an abort code.
    Abort,
    /// Block transfer (ccs 5/6, scs 5/6).
    Block,
    /// Reserved specifier (7).
    Reserved,
}

impl SdoFrame {
    /// Classify the frame; `request` is true for client → server (0x600 + node).
    pub fn action(&self, request: bool) -> SdoAction {
        match (request, self.specifier()) {
            (_, 4) => SdoAction::Abort,
            (_, 5 | 6) => SdoAction::Block,
            (_, 7) => SdoAction::Reserved,
            (true, 1) => SdoAction::InitiateDownload,
            (true, 2) => SdoAction::InitiateUpload,
            (false, 3) => SdoAction::InitiateDownloadResponse,
            (false, 2) => SdoAction::InitiateUploadResponse,
            _ => SdoAction::Segment,
        }
    }
}

/// Why a frame is not a (valid) CANopen message, or a message cannot be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CanOpenError {
    /// Extended-id frames and error frames are not part of CiA 301's predefined set.
    #[error("not a CANopen frame (extended id or error frame)")]
    NotCanOpen,
    /// A COB-ID the predefined connection set does not assign.
    #[error("COB-ID {0:#05x} is not in the CiA 301 predefined connection set")]
    Unassigned(u16),
    /// A remote request on a COB-ID that does not take one.
    #[error("unexpected remote request on COB-ID {0:#05x}")]
    UnexpectedRemote(u16),
    /// Wrong data length for the object.
    #[error("{object} frame with {len} data bytes, expected {expected}")]
    BadLength {
        /// Which object.
        object: &'static str,
        /// Bytes received.
        len: usize,
        /// What CiA 301 says.
        expected: &'static str,
    },
    /// NMT command specifier not defined by CiA 301.
    #[error("unknown NMT command specifier {0:#04x}")]
    UnknownNmtCommand(u8),
    /// NMT state value not defined by CiA 301.
    #[error("unknown NMT state {0:#04x}")]
    UnknownNmtState(u8),
    /// Node id outside 1..=127 (0..=127 for an NMT target).
    #[error("invalid node id {0}")]
    InvalidNode(u8),
    /// PDO number outside 1..=4.
    #[error("invalid PDO number {0} (1..=4)")]
    InvalidPdo(u8),
    /// The frame could not be built.
    #[error(transparent)]
    Frame(#[from] CanFrameError),
}

fn exact<const N: usize>(
    f: &CanFrame,
    object: &'static str,
    expected: &'static str,
) -> Result<[u8; N], CanOpenError> {
    f.data().try_into().map_err(|_| CanOpenError::BadLength { object, len: f.len(), expected })
}

impl CanOpenMessage {
    /// The message kind, as its serialised `kind` tag (`"sync"`, `"heartbeat"`, …).
    pub fn kind(&self) -> &'static str {
        match self {
            CanOpenMessage::Nmt { .. } => "nmt",
            CanOpenMessage::Sync { .. } => "sync",
            CanOpenMessage::Emcy { .. } => "emcy",
            CanOpenMessage::Time { .. } => "time",
            CanOpenMessage::Tpdo { .. } => "tpdo",
            CanOpenMessage::Rpdo { .. } => "rpdo",
            CanOpenMessage::TpdoRequest { .. } => "tpdo_request",
            CanOpenMessage::SdoRequest { .. } => "sdo_request",
            CanOpenMessage::SdoResponse { .. } => "sdo_response",
            CanOpenMessage::Heartbeat { .. } => "heartbeat",
            CanOpenMessage::NodeGuardRequest { .. } => "node_guard_request",
            CanOpenMessage::LssRequest { .. } => "lss_request",
            CanOpenMessage::LssResponse { .. } => "lss_response",
        }
    }

    /// Decode a classic CAN frame by its COB-ID.
    pub fn decode(frame: &CanFrame) -> Result<Self, CanOpenError> {
        if frame.is_extended() || frame.is_error() {
            return Err(CanOpenError::NotCanOpen);
        }
        let cob = frame.id() as u16;
        let function = cob >> 7;
        let node = (cob & 0x7F) as u8;
        if frame.is_remote() {
            return match function {
                0xE if node != 0 => Ok(Self::NodeGuardRequest { node, len: frame.len() as u8 }),
                3 | 5 | 7 | 9 if node != 0 => Ok(Self::TpdoRequest {
                    pdo: ((function - 1) / 2) as u8,
                    node,
                    len: frame.len() as u8,
                }),
                _ => Err(CanOpenError::UnexpectedRemote(cob)),
            };
        }
        let data = frame.data();
        match (function, node) {
            (0, 0) => {
                let [cs, target] = exact::<2>(frame, "NMT", "2")?;
                let command =
                    NmtCommand::from_code(cs).ok_or(CanOpenError::UnknownNmtCommand(cs))?;
                if target > 127 {
                    return Err(CanOpenError::InvalidNode(target));
                }
                Ok(Self::Nmt { command, node: target })
            }
            (1, 0) => match data {
                [] => Ok(Self::Sync { counter: None }),
                [c] => Ok(Self::Sync { counter: Some(*c) }),
                _ => Err(CanOpenError::BadLength {
                    object: "SYNC",
                    len: data.len(),
                    expected: "0 or 1",
                }),
            },
            (1, _) => {
                let b = exact::<8>(frame, "EMCY", "8")?;
                Ok(Self::Emcy {
                    node,
                    error_code: u16::from_le_bytes([b[0], b[1]]),
                    error_register: b[2],
                    data: [b[3], b[4], b[5], b[6], b[7]],
                })
            }
            (2, 0) => {
                let b = exact::<6>(frame, "TIME", "6")?;
                Ok(Self::Time {
                    ms_after_midnight: u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                    days_since_1984: u16::from_le_bytes([b[4], b[5]]),
                })
            }
            (3 | 5 | 7 | 9, 1..) => {
                Ok(Self::Tpdo { pdo: ((function - 1) / 2) as u8, node, data: Payload::new(data)? })
            }
            (4 | 6 | 8 | 10, 1..) => {
                Ok(Self::Rpdo { pdo: (function / 2 - 1) as u8, node, data: Payload::new(data)? })
            }
            (0xB, 1..) => Ok(Self::SdoResponse {
                node,
                sdo: SdoFrame::from_bytes(&exact::<8>(frame, "SDO", "8")?),
            }),
            (0xC, 1..) => Ok(Self::SdoRequest {
                node,
                sdo: SdoFrame::from_bytes(&exact::<8>(frame, "SDO", "8")?),
            }),
            (0xE, 1..) => {
                let [b] = exact::<1>(frame, "heartbeat", "1")?;
                let state =
                    NmtState::from_code(b & 0x7F).ok_or(CanOpenError::UnknownNmtState(b & 0x7F))?;
                Ok(Self::Heartbeat { node, state, toggle: b & 0x80 != 0 })
            }
            _ if cob == LSS_REQUEST_COB_ID => {
                Ok(Self::LssRequest { data: Payload::new(&exact::<8>(frame, "LSS", "8")?)? })
            }
            _ if cob == LSS_RESPONSE_COB_ID => {
                Ok(Self::LssResponse { data: Payload::new(&exact::<8>(frame, "LSS", "8")?)? })
            }
            _ => Err(CanOpenError::Unassigned(cob)),
        }
    }

    /// Encode back to a standard-id CAN frame. Fails for out-of-range node or PDO numbers.
    pub fn encode(&self) -> Result<CanFrame, CanOpenError> {
        fn node_ok(node: u8) -> Result<u16, CanOpenError> {
            if is_valid_node(node) {
                Ok(u16::from(node))
            } else {
                Err(CanOpenError::InvalidNode(node))
            }
        }
        fn pdo_ok(pdo: u8) -> Result<u8, CanOpenError> {
            if (1..=4).contains(&pdo) { Ok(pdo) } else { Err(CanOpenError::InvalidPdo(pdo)) }
        }
        let f = match *self {
            Self::Nmt { command, node } => {
                if node > 127 {
                    return Err(CanOpenError::InvalidNode(node));
                }
                CanFrame::standard(NMT_COB_ID, &[command.code(), node])?
            }
            Self::Sync { counter: None } => CanFrame::standard(SYNC_COB_ID, &[])?,
            Self::Sync { counter: Some(c) } => CanFrame::standard(SYNC_COB_ID, &[c])?,
            Self::Emcy { node, error_code, error_register, data } => {
                let c = error_code.to_le_bytes();
                let d = data;
                CanFrame::standard(
                    EMCY_BASE + node_ok(node)?,
                    &[c[0], c[1], error_register, d[0], d[1], d[2], d[3], d[4]],
                )?
            }
            Self::Time { ms_after_midnight, days_since_1984 } => {
                let m = ms_after_midnight.to_le_bytes();
                let d = days_since_1984.to_le_bytes();
                CanFrame::standard(TIME_COB_ID, &[m[0], m[1], m[2], m[3], d[0], d[1]])?
            }
            Self::Tpdo { pdo, node, data } => {
                node_ok(node)?;
                CanFrame::standard(tpdo_cob_id(pdo_ok(pdo)?, node), data.as_slice())?
            }
            Self::Rpdo { pdo, node, data } => {
                node_ok(node)?;
                CanFrame::standard(rpdo_cob_id(pdo_ok(pdo)?, node), data.as_slice())?
            }
            Self::TpdoRequest { pdo, node, len } => {
                node_ok(node)?;
                CanFrame::remote(u32::from(tpdo_cob_id(pdo_ok(pdo)?, node)), false, len)?
            }
            Self::SdoRequest { node, sdo } => {
                CanFrame::standard(SDO_RX_BASE + node_ok(node)?, &sdo.to_bytes())?
            }
            Self::SdoResponse { node, sdo } => {
                CanFrame::standard(SDO_TX_BASE + node_ok(node)?, &sdo.to_bytes())?
            }
            Self::Heartbeat { node, state, toggle } => CanFrame::standard(
                HEARTBEAT_BASE + node_ok(node)?,
                &[state.code() | if toggle { 0x80 } else { 0 }],
            )?,
            Self::NodeGuardRequest { node, len } => {
                CanFrame::remote(u32::from(HEARTBEAT_BASE + node_ok(node)?), false, len)?
            }
            Self::LssRequest { data } => CanFrame::standard(LSS_REQUEST_COB_ID, data.as_slice())?,
            Self::LssResponse { data } => CanFrame::standard(LSS_RESPONSE_COB_ID, data.as_slice())?,
        };
        Ok(f)
    }
}

/// The emergency error-code class named by the high byte of `code` (CiA 301 Table 22);
/// a few common full codes get their own name.
pub fn emcy_class(code: u16) -> &'static str {
    match code {
        0x8110 => "CAN overrun (objects lost)",
        0x8120 => "CAN in error passive mode",
        0x8130 => "life guard or heartbeat error",
        0x8140 => "recovered from bus off",
        0x8150 => "CAN-ID collision",
        0x8210 => "PDO not processed due to length error",
        0x8220 => "PDO length exceeded",
        0x8240 => "unexpected SYNC data length",
        0x8250 => "RPDO timeout",
        _ => match code >> 8 {
            0x00 => "error reset or no error",
            0x10 => "generic error",
            0x20..=0x2F => "current",
            0x30..=0x3F => "voltage",
            0x40..=0x4F => "temperature",
            0x50 => "device hardware",
            0x60..=0x6F => "device software",
            0x70 => "additional modules",
            0x80 => "monitoring",
            0x81 => "communication",
            0x82 => "protocol error",
            0x90 => "external error",
            0xF0 => "additional functions",
            0xFF => "device specific",
            _ => "reserved",
        },
    }
}

impl fmt::Display for CanOpenMessage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Nmt { command, node: 0 } => write!(f, "NMT {command:?} all nodes"),
            Self::Nmt { command, node } => write!(f, "NMT {command:?} node {node}"),
            Self::Sync { counter: None } => f.write_str("SYNC"),
            Self::Sync { counter: Some(c) } => write!(f, "SYNC counter {c}"),
            Self::Emcy { node, error_code, error_register, data } => write!(
                f,
                "EMCY node {node}: error code {error_code:#06x} ({}), error register {error_register:#04x}, \
                 manufacturer {:02X?}",
                emcy_class(error_code),
                data
            ),
            Self::Time { ms_after_midnight, days_since_1984 } => {
                write!(
                    f,
                    "TIME {} ms after midnight, day {days_since_1984} since 1984-01-01",
                    ms_after_midnight & 0x0FFF_FFFF
                )
            }
            Self::Tpdo { pdo, node, data } => write!(f, "TPDO{pdo} node {node}: {data}"),
            Self::Rpdo { pdo, node, data } => write!(f, "RPDO{pdo} node {node}: {data}"),
            Self::TpdoRequest { pdo, node, len } => {
                write!(f, "remote request TPDO{pdo} node {node} [{len}]")
            }
            Self::SdoRequest { node, sdo } | Self::SdoResponse { node, sdo } => {
                let req = matches!(self, Self::SdoRequest { .. });
                write!(
                    f,
                    "SDO {} node {node}: {:?} {:#06x}:{:02x}",
                    if req { "request to" } else { "response from" },
                    sdo.action(req),
                    sdo.index,
                    sdo.subindex
                )?;
                if let Some(code) = sdo.abort_code() {
                    write!(f, " abort code {code:#010x}")
                } else if let Some(d) = sdo.expedited_data() {
                    write!(f, " data {d:02X?}")
                } else {
                    Ok(())
                }
            }
            Self::Heartbeat { node, state, toggle } => {
                write!(
                    f,
                    "heartbeat node {node}: {state:?}{}",
                    if toggle { " (toggle)" } else { "" }
                )
            }
            Self::NodeGuardRequest { node, .. } => write!(f, "node guarding request node {node}"),
            Self::LssRequest { data } => write!(f, "LSS request {data}"),
            Self::LssResponse { data } => write!(f, "LSS response {data}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(id: u16, data: &[u8]) -> CanFrame {
        CanFrame::standard(id, data).unwrap()
    }

    #[test]
    fn cob_ids_match_cia301_table() {
        // CiA 301 predefined connection set, node 5.
        assert_eq!(tpdo_cob_id(1, 5), 0x185);
        assert_eq!(tpdo_cob_id(2, 5), 0x285);
        assert_eq!(tpdo_cob_id(3, 5), 0x385);
        assert_eq!(tpdo_cob_id(4, 5), 0x485);
        assert_eq!(rpdo_cob_id(1, 5), 0x205);
        assert_eq!(rpdo_cob_id(2, 5), 0x305);
        assert_eq!(rpdo_cob_id(3, 5), 0x405);
        assert_eq!(rpdo_cob_id(4, 5), 0x505);
    }

    #[test]
    fn decodes_basic_objects() {
        assert_eq!(
            CanOpenMessage::decode(&frame(0x000, &[0x01, 0x00])),
            Ok(CanOpenMessage::Nmt { command: NmtCommand::Start, node: 0 })
        );
        assert_eq!(
            CanOpenMessage::decode(&frame(0x000, &[0x82, 0x05])),
            Ok(CanOpenMessage::Nmt { command: NmtCommand::ResetCommunication, node: 5 })
        );
        assert_eq!(
            CanOpenMessage::decode(&frame(0x080, &[])),
            Ok(CanOpenMessage::Sync { counter: None })
        );
        assert_eq!(
            CanOpenMessage::decode(&frame(0x080, &[7])),
            Ok(CanOpenMessage::Sync { counter: Some(7) })
        );
        assert_eq!(
            CanOpenMessage::decode(&frame(0x485, &[1, 2])),
            Ok(CanOpenMessage::Tpdo { pdo: 4, node: 5, data: Payload::new(&[1, 2]).unwrap() })
        );
        assert_eq!(
            CanOpenMessage::decode(&frame(0x505, &[])),
            Ok(CanOpenMessage::Rpdo { pdo: 4, node: 5, data: Payload::default() })
        );
        // Node-guarding response: toggle bit set, operational.
        assert_eq!(
            CanOpenMessage::decode(&frame(0x705, &[0x85])),
            Ok(CanOpenMessage::Heartbeat { node: 5, state: NmtState::Operational, toggle: true })
        );
        // TIME: 12:00:00.000 = 43 200 000 ms, day 1 = 1984-01-02.
        let ms = 43_200_000u32.to_le_bytes();
        assert_eq!(
            CanOpenMessage::decode(&frame(0x100, &[ms[0], ms[1], ms[2], ms[3], 1, 0])),
            Ok(CanOpenMessage::Time { ms_after_midnight: 43_200_000, days_since_1984: 1 })
        );
    }

    #[test]
    fn rejects_malformed() {
        assert!(matches!(
            CanOpenMessage::decode(&frame(0x080, &[1, 2])),
            Err(CanOpenError::BadLength { .. })
        ));
        assert!(matches!(
            CanOpenMessage::decode(&frame(0x081, &[0; 7])),
            Err(CanOpenError::BadLength { .. })
        ));
        assert_eq!(
            CanOpenMessage::decode(&frame(0x000, &[0x03, 0])),
            Err(CanOpenError::UnknownNmtCommand(3))
        );
        assert_eq!(
            CanOpenMessage::decode(&frame(0x705, &[0x06])),
            Err(CanOpenError::UnknownNmtState(6))
        );
        assert_eq!(
            CanOpenMessage::decode(&frame(0x180, &[])),
            Err(CanOpenError::Unassigned(0x180))
        );
        assert_eq!(
            CanOpenMessage::decode(&frame(0x685, &[])),
            Err(CanOpenError::Unassigned(0x685))
        );
        assert_eq!(
            CanOpenMessage::decode(&frame(0x101, &[])),
            Err(CanOpenError::Unassigned(0x101))
        );
        assert_eq!(
            CanOpenMessage::decode(&CanFrame::new(0x181, true, &[]).unwrap()),
            Err(CanOpenError::NotCanOpen)
        );
        assert_eq!(
            CanOpenMessage::decode(&CanFrame::remote(0x201, false, 0).unwrap()),
            Err(CanOpenError::UnexpectedRemote(0x201))
        );
    }

    #[test]
    fn sdo_expedited_sizes() {
        // 0x4F: upload response, expedited, size indicated, n = 3 → 1 byte.
        let s = SdoFrame { command: 0x4F, index: 0x1001, subindex: 0, data: [0x11, 0, 0, 0] };
        assert_eq!(s.expedited_data(), Some(&[0x11][..]));
        assert_eq!(s.action(false), SdoAction::InitiateUploadResponse);
        // 0x43: n = 0 → 4 bytes.
        let s = SdoFrame { command: 0x43, index: 0x1018, subindex: 1, data: [1, 2, 3, 4] };
        assert_eq!(s.expedited_data(), Some(&[1, 2, 3, 4][..]));
        // 0x80: abort, code 0x06020000 (object does not exist).
        let s = SdoFrame { command: 0x80, index: 0x2000, subindex: 0, data: [0, 0, 2, 6] };
        assert_eq!(s.abort_code(), Some(0x0602_0000));
        assert_eq!(s.expedited_data(), None);
    }

    #[test]
    fn encode_rejects_bad_fields() {
        assert_eq!(
            CanOpenMessage::Heartbeat { node: 0, state: NmtState::BootUp, toggle: false }.encode(),
            Err(CanOpenError::InvalidNode(0))
        );
        assert_eq!(
            CanOpenMessage::Tpdo { pdo: 5, node: 1, data: Payload::default() }.encode(),
            Err(CanOpenError::InvalidPdo(5))
        );
    }

    #[test]
    fn json_keys() {
        let v = serde_json::to_value(CanOpenMessage::Sync { counter: Some(3) }).unwrap();
        assert_eq!(v, serde_json::json!({"kind": "sync", "sync_counter": 3}));
        let v = serde_json::to_value(CanOpenMessage::Heartbeat {
            node: 4,
            state: NmtState::PreOperational,
            toggle: false,
        })
        .unwrap();
        assert_eq!(
            v,
            serde_json::json!({"kind": "heartbeat", "node": 4, "nmt_state": "pre_operational", "toggle": false})
        );
        let v = serde_json::to_value(CanOpenMessage::Tpdo {
            pdo: 1,
            node: 4,
            data: Payload::new(&[0xAB, 1]).unwrap(),
        })
        .unwrap();
        assert_eq!(v, serde_json::json!({"kind": "tpdo", "pdo": 1, "node": 4, "data": "AB01"}));
        let m = CanOpenMessage::decode(&frame(0x084, &[0x00, 0x50, 0x01, 0x2F, 0x74, 0, 0, 0]))
            .unwrap();
        assert_eq!(
            serde_json::to_value(m).unwrap(),
            serde_json::json!({"kind": "emcy", "node": 4, "error_code": 0x5000, "error_register": 1,
                               "data": "2F74000000"})
        );
        let m = CanOpenMessage::decode(&frame(0x604, &[0x2B, 0x17, 0x10, 0x00, 0xE8, 0x03, 0, 0]))
            .unwrap();
        assert_eq!(
            serde_json::to_value(m).unwrap(),
            serde_json::json!({"kind": "sdo_request", "node": 4, "command": 0x2B, "index": 0x1017,
                               "subindex": 0, "data": "E8030000"})
        );
    }
}
