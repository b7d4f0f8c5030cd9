//! An MPEG-2 transport stream (ISO/IEC 13818-1) carrying podd's KLV as one asynchronous metadata
//! stream, as MISB ST 1402 describes it.
//!
//! * **Program**: one program (number 1). PAT on PID 0, PMT on [`PMT_PID`], both sent before
//!   the first PES packet and again whenever 100 ms of PTS have passed (ST 1402 asks for the
//!   tables at least that often), each a single section with its CRC-32/MPEG-2.
//! * **Metadata stream** ([`Carriage::Async`], the default; [`Carriage::Sync`] is the synchronous
//!   form): PID [`KLV_PID`], `stream_type` 0x06 (PES private data) with the
//!   registration descriptor (tag 5) `format_identifier = "KLVA"` — the asynchronous form every
//!   KLV-aware reader knows. Each exposure's KLV packet is one PES packet, `stream_id` 0xBD
//!   (private_stream_1), `data_alignment_indicator` set, a PTS and no DTS.
//! * **Clock**: `PTS = floor(mid_gps_ns · 90 000 / 10⁹) mod 2³³`, the exposure's mid-time on the
//!   90 kHz system clock counted from the GPS epoch. A video encoder that stamps each frame from
//!   the same exposure schedule (GPS mid-exposure time, same formula) gives the frame and its
//!   KLV the same PTS, so a player pairs them without any shared wall clock. The program's PCR
//!   rides on the metadata PID: the first TS packet of each PES carries `PCR = PTS − 100 ms`
//!   (27 MHz, base·300), so every packet arrives 100 ms before it is due.
//! * **Packets**: 188 bytes, continuity counters per PID, the last TS packet of a PES padded with
//!   adaptation-field stuffing; PSI sections padded with 0xFF after the section.

/// TS packet size, bytes.
pub const PACKET: usize = 188;
/// PID of the program map table.
pub const PMT_PID: u16 = 0x1000;
/// PID of the KLV metadata stream.
pub const KLV_PID: u16 = 0x0101;
/// PTS ticks per second.
pub const PTS_HZ: i64 = 90_000;
/// The PTS clock wraps at 2³³ ticks.
pub const PTS_WRAP: u64 = 1 << 33;
/// How far ahead of its PTS a PES packet's PCR is (90 kHz ticks: 100 ms).
pub const PCR_LEAD_TICKS: u64 = 9_000;
/// Tables are repeated when this many PTS ticks have passed since they were last sent (100 ms).
pub const PSI_INTERVAL_TICKS: u64 = 9_000;

/// The PTS (90 kHz, mod 2³³) of a GPS time in ns.
pub fn pts_of_gps_ns(gps_ns: i64) -> u64 {
    let ticks = (i128::from(gps_ns) * i128::from(PTS_HZ)).div_euclid(1_000_000_000);
    ticks.rem_euclid(i128::from(PTS_WRAP)) as u64
}

/// CRC-32/MPEG-2 (polynomial 0x04C11DB7, initial value 0xFFFFFFFF, no reflection, no final
/// XOR), the CRC of PSI sections.
pub fn crc32_mpeg2(data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc ^= u32::from(b) << 24;
        for _ in 0..8 {
            crc = if crc & 0x8000_0000 != 0 { (crc << 1) ^ 0x04C1_1DB7 } else { crc << 1 };
        }
    }
    crc
}

/// How the KLV is carried (ST 1402).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Carriage {
    /// Asynchronous: `stream_type` 0x06, registration descriptor `KLVA`, PES `stream_id` 0xBD,
    /// the KLV packet as the PES payload (with a PTS).
    #[default]
    Async,
    /// Synchronous: `stream_type` 0x15 (metadata in PES), a `metadata_pointer_descriptor` in the
    /// program loop, `metadata_descriptor` + `metadata_STD_descriptor` (format `KLVA`) in the
    /// stream's, PES `stream_id` 0xFC (metadata_stream) with a PTS, and the KLV packet in one
    /// metadata access-unit cell (service 0, sequence number, complete, random access). FFmpeg's
    /// TS muxer keeps the PTS of this form when it re-muxes it (it drops the PTS of
    /// asynchronous KLV), which is what `scripts/klv-video.sh` needs.
    Sync,
}

/// A transport stream writer: feed it KLV packets with their GPS times, get 188-byte TS packets.
#[derive(Debug, Default)]
pub struct TsWriter {
    carriage: Carriage,
    au_sequence: u8,
    cc_pat: u8,
    cc_pmt: u8,
    cc_klv: u8,
    last_psi_pts: Option<u64>,
}

impl TsWriter {
    /// A writer at the start of an asynchronous KLV stream.
    pub fn new() -> Self {
        Self::default()
    }

    /// A writer at the start of a stream with the given carriage.
    pub fn with_carriage(carriage: Carriage) -> Self {
        Self { carriage, ..Self::default() }
    }

    /// Appends the TS packets of one KLV packet (one PES packet, preceded by PAT and PMT when
    /// they are due) stamped with `gps_ns`, to `out`.
    pub fn write_klv(&mut self, gps_ns: i64, klv: &[u8], out: &mut Vec<u8>) {
        let pts = pts_of_gps_ns(gps_ns);
        let due = self
            .last_psi_pts
            .is_none_or(|t| (pts.wrapping_sub(t) & (PTS_WRAP - 1)) >= PSI_INTERVAL_TICKS);
        if due {
            self.write_psi(out);
            self.last_psi_pts = Some(pts);
        }
        let pes = match self.carriage {
            Carriage::Async => pes_packet(0xBD, pts, klv),
            Carriage::Sync => {
                // Metadata AU cell (ISO 13818-1 2.12.4): service id, sequence number,
                // cell_fragment_indication '11' (complete), decoder_config_flag 0,
                // random_access_indicator 1, reserved '1111', AU_cell_data_length.
                let mut cell = Vec::with_capacity(5 + klv.len());
                cell.extend_from_slice(&[0x00, self.au_sequence, 0xDF]);
                cell.extend_from_slice(&u16::try_from(klv.len()).unwrap_or(u16::MAX).to_be_bytes());
                cell.extend_from_slice(klv);
                self.au_sequence = self.au_sequence.wrapping_add(1);
                pes_packet(0xFC, pts, &cell)
            }
        };
        let pcr_base = (pts + PTS_WRAP - PCR_LEAD_TICKS) & (PTS_WRAP - 1);
        let mut rest: &[u8] = &pes;
        let mut first = true;
        while !rest.is_empty() || first {
            let cc = self.cc_klv;
            self.cc_klv = (cc + 1) & 0x0F;
            let pcr = first.then_some(pcr_base);
            let n = ts_packet(KLV_PID, first, cc, pcr, rest, out);
            rest = &rest[n..];
            first = false;
        }
    }

    fn write_psi(&mut self, out: &mut Vec<u8>) {
        let pat = pat_section();
        let cc = self.cc_pat;
        self.cc_pat = (cc + 1) & 0x0F;
        psi_packet(0, cc, &pat, out);
        let pmt = pmt_section(self.carriage);
        let cc = self.cc_pmt;
        self.cc_pmt = (cc + 1) & 0x0F;
        psi_packet(PMT_PID, cc, &pmt, out);
    }
}

/// A PSI section: header fields from `table_id` on, `body` after the 5 bytes of
/// `table_id_extension`/version/section numbers, then the CRC.
fn section(table_id: u8, extension: u16, body: &[u8]) -> Vec<u8> {
    // section_length counts from after the length field: 5 header bytes, body, 4 CRC bytes.
    let len = 5 + body.len() + 4;
    let mut s = Vec::with_capacity(3 + len);
    s.push(table_id);
    // section_syntax_indicator 1, '0', reserved '11', 12-bit length.
    s.push(0xB0 | ((len >> 8) as u8 & 0x0F));
    s.push(len as u8);
    s.extend_from_slice(&extension.to_be_bytes());
    // reserved '11', version 0, current_next_indicator 1.
    s.push(0xC1);
    s.push(0); // section_number
    s.push(0); // last_section_number
    s.extend_from_slice(body);
    let crc = crc32_mpeg2(&s);
    s.extend_from_slice(&crc.to_be_bytes());
    s
}

/// The program association table: program 1 → [`PMT_PID`].
fn pat_section() -> Vec<u8> {
    let mut body = Vec::with_capacity(4);
    body.extend_from_slice(&1u16.to_be_bytes());
    body.extend_from_slice(&(0xE000 | PMT_PID).to_be_bytes());
    section(0x00, 1, &body)
}

/// `metadata_pointer_descriptor` (ISO 13818-1 2.6.58): application format 0x0100, format 0xFF
/// with identifier `KLVA`, service 0, no locator record, carried in this TS, program 1.
const METADATA_POINTER: [u8; 13] =
    [0x25, 11, 0x01, 0x00, 0xFF, b'K', b'L', b'V', b'A', 0x00, 0x1F, 0x00, 0x01];
/// `metadata_descriptor` (2.6.60): application format 0x0100, format 0xFF `KLVA`, service 0,
/// no decoder config, no DSM-CC, reserved '1111'.
const METADATA: [u8; 11] = [0x26, 9, 0x01, 0x00, 0xFF, b'K', b'L', b'V', b'A', 0x00, 0x0F];
/// `metadata_STD_descriptor` (2.6.62): input leak rate, buffer size and output leak rate
/// (22 bits each after reserved '11'; leak rates in 400 bit/s, the buffer in 1024 bytes): 500
/// (200 kbit/s, room for a 1 kB packet at 25 fps) and 4 kB.
const METADATA_STD: [u8; 11] = [0x27, 9, 0xC0, 0x01, 0xF4, 0xC0, 0x00, 0x04, 0xC0, 0x01, 0xF4];

/// The program map table of program 1: PCR on [`KLV_PID`], one stream (0x06 + `KLVA`, or 0x15
/// with the metadata descriptors).
fn pmt_section(carriage: Carriage) -> Vec<u8> {
    let mut body = Vec::with_capacity(48);
    body.extend_from_slice(&(0xE000 | KLV_PID).to_be_bytes()); // reserved '111', PCR_PID
    let (program_info, stream_type, es_info): (&[u8], u8, Vec<u8>) = match carriage {
        // registration_descriptor
        Carriage::Async => (&[], 0x06, vec![0x05, 4, b'K', b'L', b'V', b'A']),
        Carriage::Sync => (&METADATA_POINTER, 0x15, [&METADATA[..], &METADATA_STD[..]].concat()),
    };
    body.extend_from_slice(&(0xF000 | program_info.len() as u16).to_be_bytes());
    body.extend_from_slice(program_info);
    body.push(stream_type);
    body.extend_from_slice(&(0xE000 | KLV_PID).to_be_bytes());
    body.extend_from_slice(&(0xF000 | es_info.len() as u16).to_be_bytes());
    body.extend_from_slice(&es_info);
    section(0x02, 1, &body)
}

/// One PES packet (`stream_id`, PTS only) around `payload`.
fn pes_packet(stream_id: u8, pts: u64, payload: &[u8]) -> Vec<u8> {
    let mut p = Vec::with_capacity(14 + payload.len());
    p.extend_from_slice(&[0x00, 0x00, 0x01, stream_id]);
    // PES_packet_length: the 3 flag/length bytes, 5 PTS bytes and the payload; 0 ("unbounded",
    // only allowed for video) is never needed for a KLV packet but guards the u16.
    let len = 3 + 5 + payload.len();
    p.extend_from_slice(&u16::try_from(len).unwrap_or(0).to_be_bytes());
    p.push(0x84); // '10', not scrambled, no priority, data_alignment_indicator 1
    p.push(0x80); // PTS_DTS_flags '10'
    p.push(5); // PES_header_data_length
    p.push(0x21 | (((pts >> 30) as u8 & 0x07) << 1));
    p.extend_from_slice(&((((pts >> 15) & 0x7FFF) << 1 | 1) as u16).to_be_bytes());
    p.extend_from_slice(&(((pts & 0x7FFF) << 1 | 1) as u16).to_be_bytes());
    p.extend_from_slice(payload);
    p
}

/// Writes one TS packet of `pid` with as much of `payload` as fits (stuffing the rest in the
/// adaptation field) and returns how many payload bytes it took.
fn ts_packet(
    pid: u16,
    start: bool,
    cc: u8,
    pcr_base: Option<u64>,
    payload: &[u8],
    out: &mut Vec<u8>,
) -> usize {
    let begin = out.len();
    out.push(0x47);
    out.push((u8::from(start) << 6) | ((pid >> 8) as u8 & 0x1F));
    out.push(pid as u8);
    // Adaptation field: the PCR (flags byte + 6), or stuffing.
    let af_fixed = if pcr_base.is_some() { 2 + 6 } else { 0 };
    let room = PACKET - 4 - af_fixed;
    let take = payload.len().min(room);
    let af_len = PACKET - 4 - take; // bytes of the whole adaptation field (incl. its length byte)
    out.push(if af_len > 0 { 0x30 } else { 0x10 } | (cc & 0x0F));
    if af_len > 0 {
        out.push((af_len - 1) as u8);
        if af_len > 1 {
            out.push(if pcr_base.is_some() { 0x10 } else { 0x00 });
            let mut used = 2;
            if let Some(b) = pcr_base {
                // 33-bit base, 6 reserved bits, 9-bit extension (0).
                let v = (b << 15) | (0x3F << 9);
                out.extend_from_slice(&v.to_be_bytes()[2..8]);
                used += 6;
            }
            out.resize(out.len() + (af_len - used), 0xFF);
        }
    }
    out.extend_from_slice(&payload[..take]);
    debug_assert_eq!(out.len() - begin, PACKET);
    take
}

/// One TS packet with a PSI section (pointer field 0, 0xFF after the section).
fn psi_packet(pid: u16, cc: u8, section: &[u8], out: &mut Vec<u8>) {
    let begin = out.len();
    out.extend_from_slice(&[0x47, 0x40 | ((pid >> 8) as u8 & 0x1F), pid as u8, 0x10 | cc]);
    out.push(0); // pointer_field
    out.extend_from_slice(section);
    out.resize(begin + PACKET, 0xFF);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_of_the_check_string() {
        // The catalogue check value of CRC-32/MPEG-2.
        assert_eq!(crc32_mpeg2(b"123456789"), 0x0376_E6E7);
        // A section with its CRC appended has remainder 0.
        assert_eq!(crc32_mpeg2(&pat_section()), 0);
        assert_eq!(crc32_mpeg2(&pmt_section(Carriage::Async)), 0);
        assert_eq!(crc32_mpeg2(&pmt_section(Carriage::Sync)), 0);
    }

    #[test]
    fn pts_is_the_90_khz_gps_clock() {
        assert_eq!(pts_of_gps_ns(0), 0);
        assert_eq!(pts_of_gps_ns(40_000_000), 3600);
        assert_eq!(pts_of_gps_ns(-1), PTS_WRAP - 1);
        let t = 1_400_000_000_000_000_000i64;
        assert_eq!(pts_of_gps_ns(t), ((t as i128 * 9 / 100_000) % (1i128 << 33)) as u64);
    }

    #[test]
    fn every_packet_is_188_bytes_and_the_payload_survives() {
        for len in [0usize, 1, 160, 170, 176, 177, 183, 184, 400] {
            let klv: Vec<u8> = (0..len).map(|i| i as u8).collect();
            let mut w = TsWriter::new();
            let mut out = Vec::new();
            w.write_klv(1_000_000_000, &klv, &mut out);
            assert_eq!(out.len() % PACKET, 0, "{len}");
            // Reassemble the KLV PID's payloads.
            let mut pes = Vec::new();
            for p in out.chunks(PACKET) {
                assert_eq!(p[0], 0x47);
                let pid = (u16::from(p[1] & 0x1F) << 8) | u16::from(p[2]);
                if pid != KLV_PID {
                    continue;
                }
                let afc = (p[3] >> 4) & 3;
                let start = if afc == 3 { 5 + usize::from(p[4]) } else { 4 };
                pes.extend_from_slice(&p[start..]);
            }
            assert_eq!(&pes[14..], &klv[..], "{len}");
            assert_eq!(usize::from(u16::from_be_bytes([pes[4], pes[5]])), 8 + len);
        }
    }
}
