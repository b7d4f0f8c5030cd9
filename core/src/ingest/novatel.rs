//! NovAtel logs → engine inputs.
//!
//! | log | input |
//! |---|---|
//! | INSPVA, INSPVAS | `Pos` (body week + seconds, ellipsoidal height) |
//! | INSPVAX | `Pos` (header time; height is above MSL, so undulation is added back) + `PosSigma` |
//! | INSSTDEV(S) | `PosSigma` (header time) |
//! | MARKxTIME | `Mark`: GPS reference time = receiver time − clock offset (manual, TIME/MARKTIME) |
//! | MARKxPVA | `MarkPva` |
//! | TIME | `LeapSeconds` = −utc_offset, when the UTC status is valid |
//!
//! Velocity: NovAtel reports north/east/up; the engine wants NED, so down = −up.

use protocols::line::LineTiming;
use protocols::novatel::enums::{InsStatus, UtcStatus};
use protocols::novatel::framer::{EventRef, Framer, Stats};
use protocols::novatel::header::Header;
use protocols::novatel::messages::{InsPva, Message, gps_time_ns};

use super::decoded::{Decoded, PosStreamStats};
use crate::clock::{GpsNs, HostNs};
use crate::fusion::engine::{Input, PosSample, PosSigma};

/// A decoded NovAtel log: header and body.
#[derive(Debug, Clone, PartialEq)]
pub struct NovatelLog {
    /// The frame header.
    pub header: Header,
    /// The decoded body.
    pub message: Message,
}

impl NovatelLog {
    /// The geoid undulation the log reports (INSPVAX, BESTPOS), m.
    pub fn geoid_undulation_m(&self) -> Option<f64> {
        match &self.message {
            Message::InsPvaX(x) => Some(f64::from(x.undulation_m)),
            Message::BestPos(b) => Some(f64::from(b.undulation_m)),
            _ => None,
        }
    }
}

/// A NovAtel byte stream: the framer, start-of-frame byte timing and the decoder.
///
/// A frame's start-of-frame host time: the read that completed it returned at the host time
/// of its last byte; the frame ended `(bytes of that read after it) × byte time` earlier and
/// began `len × byte time` before that, with the line's own framing ([`LineTiming`], exact in
/// integers: an 8E1 or 8N2 port has 11 bits a byte, not 8N1's 10).
#[derive(Debug)]
pub struct NovatelStream {
    framer: Framer,
    line: LineTiming,
    decode_errors: u64,
}

impl NovatelStream {
    /// A stream on a line with `line` timing.
    pub fn new(line: LineTiming) -> Self {
        Self { framer: Framer::new(), line, decode_errors: 0 }
    }

    /// Feed one read that returned at `host_ns`; appends the logs it completed (as `L`: the
    /// dialect table's log type, or [`NovatelLog`] itself).
    pub fn feed<L: From<NovatelLog>>(
        &mut self,
        host_ns: i64,
        bytes: &[u8],
        out: &mut Vec<Decoded<L>>,
    ) {
        self.framer.feed(bytes);
        self.drain(host_ns, out);
    }

    /// End of input: flush the framer.
    pub fn finish<L: From<NovatelLog>>(&mut self, host_ns: i64, out: &mut Vec<Decoded<L>>) {
        self.framer.finish();
        self.drain(host_ns, out);
    }

    fn drain<L: From<NovatelLog>>(&mut self, t: i64, out: &mut Vec<Decoded<L>>) {
        while let Some(ev) = self.framer.poll_ref() {
            if let EventRef::Frame(f) = ev {
                let h = *f.header();
                let len = f.bytes().len();
                let decoded = Message::decode(&h, f.body());
                // Bytes still buffered arrived after this frame's last byte, within this read.
                let after = self.framer.buffered();
                let start = self.line.frame_start_ns(t, after + len);
                match decoded {
                    Ok(m) => {
                        let mut derived = Vec::new();
                        inputs(Some(HostNs(start)), &h, &m, &mut derived);
                        out.push(Decoded {
                            start_host_ns: start,
                            log: L::from(NovatelLog { header: h, message: m }),
                            inputs: derived,
                        });
                    }
                    Err(_) => self.decode_errors += 1,
                }
            }
        }
    }

    /// The framer's own counters (frame kinds, ASCII logs, skipped bytes).
    pub fn framer_stats(&self) -> &Stats {
        self.framer.stats()
    }

    /// Dialect-neutral counters.
    pub fn stats(&self) -> PosStreamStats {
        let s = self.framer.stats();
        PosStreamStats {
            bytes_fed: s.bytes_fed,
            frames: s.frames(),
            crc_failures: s.crc_failures,
            decode_errors: self.decode_errors,
        }
    }

    /// The line's timing.
    pub fn line(&self) -> LineTiming {
        self.line
    }
}

/// Whether an INS status is a solution fit for georeferencing.
pub fn ins_status_ok(s: InsStatus) -> bool {
    matches!(
        s,
        InsStatus::InsSolutionGood | InsStatus::InsSolutionFree | InsStatus::InsAlignmentComplete
    )
}

fn pva_sample(p: &InsPva) -> Option<PosSample> {
    Some(PosSample {
        gps_ns: GpsNs(p.gps_time_ns()?),
        lat_rad: p.lat_deg.to_radians(),
        lon_rad: p.lon_deg.to_radians(),
        height_m: p.height_m,
        vel_ned_mps: [p.north_vel_mps, p.east_vel_mps, -p.up_vel_mps],
        roll_rad: p.roll_deg.to_radians(),
        pitch_rad: p.pitch_deg.to_radians(),
        azimuth_rad: p.azimuth_deg.to_radians(),
        status_ok: ins_status_ok(p.ins_status),
    })
}

/// Append the engine inputs a NovAtel log carries. `host_rx_ns`: host monotonic time the frame
/// began arriving (start-of-frame estimate), if the caller measured it.
pub fn inputs(host_rx_ns: Option<HostNs>, header: &Header, msg: &Message, out: &mut Vec<Input>) {
    let mark_input = |m: &Message| -> Option<u8> {
        Some(match m {
            Message::Mark1Pva(_) | Message::Mark1Time(_) | Message::MarkTime(_) => 1,
            Message::Mark2Pva(_) | Message::Mark2Time(_) => 2,
            Message::Mark3Pva(_) | Message::Mark3Time(_) => 3,
            Message::Mark4Pva(_) | Message::Mark4Time(_) => 4,
            _ => return None,
        })
    };
    match msg {
        Message::InsPva(p) | Message::InsPvaS(p) => {
            if let Some(sample) = pva_sample(p) {
                out.push(Input::Pos { host_rx_ns, sample });
            }
        }
        Message::InsPvaX(x) => {
            let t = header.gps_time_ns();
            out.push(Input::Pos {
                host_rx_ns,
                sample: PosSample {
                    gps_ns: GpsNs(t),
                    lat_rad: x.lat_deg.to_radians(),
                    lon_rad: x.lon_deg.to_radians(),
                    height_m: x.height_m + f64::from(x.undulation_m),
                    vel_ned_mps: [x.north_vel_mps, x.east_vel_mps, -x.up_vel_mps],
                    roll_rad: x.roll_deg.to_radians(),
                    pitch_rad: x.pitch_deg.to_radians(),
                    azimuth_rad: x.azimuth_deg.to_radians(),
                    status_ok: ins_status_ok(x.ins_status),
                },
            });
            out.push(Input::PosSigma(PosSigma {
                gps_ns: GpsNs(t),
                position_ned_m: [x.lat_sigma_m, x.lon_sigma_m, x.height_sigma_m].map(f64::from),
                attitude_rad: [x.roll_sigma_deg, x.pitch_sigma_deg, x.azimuth_sigma_deg]
                    .map(|d| f64::from(d).to_radians()),
            }));
        }
        Message::InsStdDev(s) | Message::InsStdDevS(s) => out.push(Input::PosSigma(PosSigma {
            gps_ns: GpsNs(header.gps_time_ns()),
            position_ned_m: [s.lat_sigma_m, s.lon_sigma_m, s.height_sigma_m].map(f64::from),
            attitude_rad: [s.roll_sigma_deg, s.pitch_sigma_deg, s.azimuth_sigma_deg]
                .map(|d| f64::from(d).to_radians()),
        })),
        Message::Mark1Time(m)
        | Message::Mark2Time(m)
        | Message::Mark3Time(m)
        | Message::Mark4Time(m)
        | Message::MarkTime(m) => {
            // Receiver time − offset = GPS reference time; the offset is seconds (f64) and
            // tiny under fine steering, so it is rounded to the ns on its own.
            if let Some(t) = gps_time_ns(m.mark_week, m.mark_seconds) {
                let offset_ns = (m.offset_s * 1e9).round() as i64;
                let input = mark_input(msg).unwrap_or(1);
                out.push(Input::Mark { input, edge_gps_ns: GpsNs(t - offset_ns) });
            }
        }
        Message::Mark1Pva(p)
        | Message::Mark2Pva(p)
        | Message::Mark3Pva(p)
        | Message::Mark4Pva(p) => {
            if let Some(sample) = pva_sample(p) {
                out.push(Input::MarkPva { input: mark_input(msg).unwrap_or(1), sample });
            }
        }
        Message::Time(t) if t.utc_status == UtcStatus::Valid && t.utc_offset_s.is_finite() => {
            out.push(Input::LeapSeconds((-t.utc_offset_s).round() as i32));
        }
        _ => {}
    }
}
