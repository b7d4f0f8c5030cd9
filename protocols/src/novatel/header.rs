//! NovAtel OEM7 binary message headers.
//!
//! Long header (OEM7 manual, "Binary", table "Binary Message Header Structure"), 28 bytes,
//! little-endian:
//!
//! | off | type | field |
//! |---|---|---|
//! | 0 | u8×3 | sync `AA 44 12` |
//! | 3 | u8 | header length (28 on OEM7; a larger value means extra header bytes to skip) |
//! | 4 | u16 | message id |
//! | 6 | u8 | message type (bit 7 response; bits 6–5 format: 00 binary, 01 ASCII, 10 abbreviated ASCII/NMEA) |
//! | 7 | u8 | port address |
//! | 8 | u16 | message (body) length, excluding header and CRC |
//! | 10 | u16 | sequence |
//! | 12 | u8 | idle time (×0.5 %) |
//! | 13 | u8 | GPS reference time status |
//! | 14 | u16 | GPS week |
//! | 16 | u32 | GPS milliseconds of week |
//! | 20 | u32 | receiver status |
//! | 24 | u16 | reserved |
//! | 26 | u16 | receiver software build |
//!
//! Short header ("Binary Message Short Header Structure"), 12 bytes: sync `AA 44 13`, u8 message
//! length, u16 message id, u16 week, u32 milliseconds.
//!
//! Both are followed by the body and a 4-byte CRC (see [`super::crc`]).

/// First two sync bytes of every NovAtel binary frame.
pub const SYNC: [u8; 2] = [0xAA, 0x44];
/// Third sync byte of a long header.
pub const SYNC_LONG: u8 = 0x12;
/// Third sync byte of a short header.
pub const SYNC_SHORT: u8 = 0x13;
/// Length of an OEM7 long header.
pub const LONG_HEADER_LEN: usize = 28;
/// Length of a short header.
pub const SHORT_HEADER_LEN: usize = 12;
/// Length of the trailing CRC.
pub const CRC_LEN: usize = 4;
/// Nanoseconds in a GPS week.
pub const WEEK_NS: i64 = crate::time::NS_PER_WEEK;

/// Which header a frame has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HeaderKind {
    /// 28-byte (or longer) header with time status, receiver status, sequence …
    Long,
    /// 12-byte header: id, length, week, milliseconds only.
    Short,
}

/// A decoded binary header. Fields a short header lacks are zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Header {
    /// Long or short.
    pub kind: HeaderKind,
    /// Header length in bytes as sent (28 or 12; the framer honours larger long headers).
    pub header_len: u8,
    /// Message id (e.g. 508 INSPVAS).
    pub message_id: u16,
    /// Message type byte (long header only).
    pub message_type: u8,
    /// Port address (long header only).
    pub port_address: u8,
    /// Body length in bytes, excluding header and CRC.
    pub message_length: u16,
    /// Sequence number (long header only).
    pub sequence: u16,
    /// Idle time, units of 0.5 % (long header only).
    pub idle_time: u8,
    /// Raw GPS reference time status (long header only; see `enums::TimeStatus`).
    pub time_status: u8,
    /// GPS week number (not modulo 1024).
    pub week: u16,
    /// Milliseconds into the GPS week.
    pub ms: u32,
    /// Receiver status word (long header only).
    pub receiver_status: u32,
    /// Reserved (long header only).
    pub reserved: u16,
    /// Receiver software build (long header only).
    pub receiver_sw_version: u16,
}

impl Header {
    /// Whether the response bit (bit 7 of the message type) is set: the frame answers a command.
    pub fn is_response(&self) -> bool {
        self.message_type & 0x80 != 0
    }

    /// GPS time of the header in ns since the GPS epoch (week × 604 800 s + ms).
    pub fn gps_time_ns(&self) -> i64 {
        i64::from(self.week) * WEEK_NS + i64::from(self.ms) * 1_000_000
    }

    /// Total frame length: header + body + CRC.
    pub fn frame_len(&self) -> usize {
        self.header_len as usize + self.message_length as usize + CRC_LEN
    }

    /// Parse a header from the start of `bytes` (sync included). Returns `None` when the bytes do
    /// not start with a NovAtel binary sync or are too short for the header they announce.
    pub fn parse(bytes: &[u8]) -> Option<Header> {
        if bytes.len() < 3 || bytes[0] != SYNC[0] || bytes[1] != SYNC[1] {
            return None;
        }
        let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]);
        let u32_at =
            |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
        match bytes[2] {
            SYNC_LONG => {
                if bytes.len() < LONG_HEADER_LEN {
                    return None;
                }
                let header_len = bytes[3];
                if (header_len as usize) < LONG_HEADER_LEN {
                    return None;
                }
                Some(Header {
                    kind: HeaderKind::Long,
                    header_len,
                    message_id: u16_at(4),
                    message_type: bytes[6],
                    port_address: bytes[7],
                    message_length: u16_at(8),
                    sequence: u16_at(10),
                    idle_time: bytes[12],
                    time_status: bytes[13],
                    week: u16_at(14),
                    ms: u32_at(16),
                    receiver_status: u32_at(20),
                    reserved: u16_at(24),
                    receiver_sw_version: u16_at(26),
                })
            }
            SYNC_SHORT => {
                if bytes.len() < SHORT_HEADER_LEN {
                    return None;
                }
                Some(Header {
                    kind: HeaderKind::Short,
                    header_len: SHORT_HEADER_LEN as u8,
                    message_id: u16_at(4),
                    message_type: 0,
                    port_address: 0,
                    message_length: u16::from(bytes[3]),
                    sequence: 0,
                    idle_time: 0,
                    time_status: 0,
                    week: u16_at(6),
                    ms: u32_at(8),
                    receiver_status: 0,
                    reserved: 0,
                    receiver_sw_version: 0,
                })
            }
            _ => None,
        }
    }

    /// Append the header's wire form (sync included; `header_len` bytes for long headers, extra
    /// bytes beyond 28 written as zeros) to `out`.
    pub fn write(&self, out: &mut Vec<u8>) {
        match self.kind {
            HeaderKind::Long => {
                out.extend_from_slice(&[
                    SYNC[0],
                    SYNC[1],
                    SYNC_LONG,
                    self.header_len.max(LONG_HEADER_LEN as u8),
                ]);
                out.extend_from_slice(&self.message_id.to_le_bytes());
                out.push(self.message_type);
                out.push(self.port_address);
                out.extend_from_slice(&self.message_length.to_le_bytes());
                out.extend_from_slice(&self.sequence.to_le_bytes());
                out.push(self.idle_time);
                out.push(self.time_status);
                out.extend_from_slice(&self.week.to_le_bytes());
                out.extend_from_slice(&self.ms.to_le_bytes());
                out.extend_from_slice(&self.receiver_status.to_le_bytes());
                out.extend_from_slice(&self.reserved.to_le_bytes());
                out.extend_from_slice(&self.receiver_sw_version.to_le_bytes());
                for _ in LONG_HEADER_LEN..self.header_len as usize {
                    out.push(0);
                }
            }
            HeaderKind::Short => {
                out.extend_from_slice(&[SYNC[0], SYNC[1], SYNC_SHORT]);
                out.push(self.message_length as u8);
                out.extend_from_slice(&self.message_id.to_le_bytes());
                out.extend_from_slice(&self.week.to_le_bytes());
                out.extend_from_slice(&self.ms.to_le_bytes());
            }
        }
    }
}

/// Build a complete frame: header (its `message_length` set from `body`), body and CRC.
pub fn build_frame(header: &Header, body: &[u8], out: &mut Vec<u8>) {
    let mut h = *header;
    h.message_length = body.len() as u16;
    let start = out.len();
    h.write(out);
    out.extend_from_slice(body);
    let crc = super::crc::crc32(&out[start..]);
    out.extend_from_slice(&crc.to_le_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gps_ns_from_week_ms() {
        let h = Header::parse(&[0xAA, 0x44, 0x13, 88, 0xFC, 0x01, 0x34, 0x08, 0x10, 0x27, 0, 0])
            .unwrap();
        assert_eq!(h.kind, HeaderKind::Short);
        assert_eq!(h.message_id, 508);
        assert_eq!(h.week, 2100);
        assert_eq!(h.ms, 10_000);
        assert_eq!(h.gps_time_ns(), 2100 * WEEK_NS + 10_000_000_000);
        assert_eq!(h.frame_len(), 12 + 88 + 4);
    }
}
