//! [`Encoders`] over the `protocols` crate: NovAtel OEM7 binary, NMEA 0183, CANopen (CiA 301/406)
//! and the trigger board's frames. podsim only fills in values; every byte comes from
//! `protocols`.

use protocols::can::CanFrame;
use protocols::canopen::encoder::EncoderAxisConfig;
use protocols::canopen::{CanOpenMessage, NmtState};
use protocols::nmea::sentences::{Gga, Gsa, Gst, Gsv, GsvSats, Rmc, SatIds, SatInView, Zda};
use protocols::nmea::{Body, Message as NmeaMessage, NmeaDate, UtcTime as NmeaUtc};
use protocols::novatel::enums::{ClockStatus, InsStatus, PositionType, TimeStatus, UtcStatus};
use protocols::novatel::header::{Header, HeaderKind, LONG_HEADER_LEN, SHORT_HEADER_LEN};
use protocols::novatel::messages::{
    InsPva, InsPvaX, InsStdDev, MarkTime, Message, Time, encode_frame,
};
use protocols::trigger::{ExposureReport, PpsReport, TriggerMessage};

use crate::devices::can_bus::CanMessage;
use crate::devices::gnss::{Constellation, GnssFix};
use crate::devices::pos::{PosMessage, PosSolution};
use crate::gps_time::{WEEK_NS, week_and_tow_ns};
use crate::scenario::Scenario;
use crate::wire::{Encoders, WireError};

/// NovAtel port address of COM1 in long headers.
const PORT_COM1: u8 = 0x20;

/// The encoders, configured from a scenario.
pub struct ProtocolEncoders {
    solution_log: String,
    leap_seconds: i32,
    sequence: u16,
}

fn err(what: &'static str, e: impl std::fmt::Display) -> WireError {
    WireError::Encode { what, detail: e.to_string() }
}

impl ProtocolEncoders {
    /// Encoders for a scenario.
    pub fn new(s: &Scenario) -> Self {
        Self { solution_log: s.pos.solution_log.clone(), leap_seconds: s.leap_seconds, sequence: 0 }
    }

    fn header(&mut self, kind: HeaderKind, gps_ns: i64) -> Header {
        let (week, tow_ns) = week_and_tow_ns(gps_ns);
        self.sequence = self.sequence.wrapping_add(1);
        Header {
            kind,
            header_len: if kind == HeaderKind::Long { LONG_HEADER_LEN } else { SHORT_HEADER_LEN }
                as u8,
            message_id: 0,
            message_type: 0,
            port_address: if kind == HeaderKind::Long { PORT_COM1 } else { 0 },
            message_length: 0,
            sequence: 0,
            idle_time: 0,
            time_status: if kind == HeaderKind::Long { TimeStatus::FineSteering.raw() } else { 0 },
            week: week as u16,
            ms: (tow_ns / 1_000_000) as u32,
            receiver_status: 0,
            reserved: 0,
            receiver_sw_version: 0,
        }
    }
}

fn week_seconds(gps_ns: i64) -> (u32, f64) {
    let w = gps_ns.div_euclid(WEEK_NS);
    (w as u32, gps_ns.rem_euclid(WEEK_NS) as f64 * 1e-9)
}

fn inspva(s: &PosSolution, t_ns: i64) -> InsPva {
    let (week, seconds) = week_seconds(t_ns);
    InsPva {
        week,
        seconds,
        lat_deg: s.geodetic.lat_rad.to_degrees(),
        lon_deg: s.geodetic.lon_rad.to_degrees(),
        height_m: s.geodetic.h_m,
        north_vel_mps: s.vel_neu_mps[0],
        east_vel_mps: s.vel_neu_mps[1],
        up_vel_mps: s.vel_neu_mps[2],
        roll_deg: s.angles.roll_deg,
        pitch_deg: s.angles.pitch_deg,
        azimuth_deg: s.angles.azimuth_deg,
        ins_status: InsStatus::InsSolutionGood,
    }
}

fn stdev(s: &PosSolution) -> InsStdDev {
    let d = s.stdev;
    InsStdDev {
        lat_sigma_m: d[0] as f32,
        lon_sigma_m: d[1] as f32,
        height_sigma_m: d[2] as f32,
        north_vel_sigma_mps: d[3] as f32,
        east_vel_sigma_mps: d[4] as f32,
        up_vel_sigma_mps: d[5] as f32,
        roll_sigma_deg: d[6] as f32,
        pitch_sigma_deg: d[7] as f32,
        azimuth_sigma_deg: d[8] as f32,
        ext_sol_status: 0,
        time_since_update_s: 0,
        reserved1: 0,
        reserved2: 0,
        reserved3: 0,
    }
}

impl Encoders for ProtocolEncoders {
    fn pos(&mut self, msg: &PosMessage, out: &mut Vec<u8>) -> Result<&'static str, WireError> {
        let (header_kind, t, m) = match msg {
            PosMessage::Solution(s) => match self.solution_log.as_str() {
                "INSPVAX" => {
                    let p = inspva(s, s.reported_gps_ns);
                    let x = InsPvaX {
                        ins_status: InsStatus::InsSolutionGood,
                        pos_type: PositionType::InsRtkFixed,
                        lat_deg: p.lat_deg,
                        lon_deg: p.lon_deg,
                        height_m: s.geodetic.h_m - s.undulation_m,
                        undulation_m: s.undulation_m as f32,
                        north_vel_mps: p.north_vel_mps,
                        east_vel_mps: p.east_vel_mps,
                        up_vel_mps: p.up_vel_mps,
                        roll_deg: p.roll_deg,
                        pitch_deg: p.pitch_deg,
                        azimuth_deg: p.azimuth_deg,
                        lat_sigma_m: s.stdev[0] as f32,
                        lon_sigma_m: s.stdev[1] as f32,
                        height_sigma_m: s.stdev[2] as f32,
                        north_vel_sigma_mps: s.stdev[3] as f32,
                        east_vel_sigma_mps: s.stdev[4] as f32,
                        up_vel_sigma_mps: s.stdev[5] as f32,
                        roll_sigma_deg: s.stdev[6] as f32,
                        pitch_sigma_deg: s.stdev[7] as f32,
                        azimuth_sigma_deg: s.stdev[8] as f32,
                        ext_sol_status: 0,
                        time_since_update_s: 0,
                    };
                    (HeaderKind::Long, s.reported_gps_ns, Message::InsPvaX(x))
                }
                "INSPVA" => (
                    HeaderKind::Long,
                    s.reported_gps_ns,
                    Message::InsPva(inspva(s, s.reported_gps_ns)),
                ),
                _ => (
                    HeaderKind::Short,
                    s.reported_gps_ns,
                    Message::InsPvaS(inspva(s, s.reported_gps_ns)),
                ),
            },
            PosMessage::Stdev(s) => {
                (HeaderKind::Short, s.reported_gps_ns, Message::InsStdDevS(stdev(s)))
            }
            PosMessage::Mark { mark_gps_ns, solution, .. } => {
                (HeaderKind::Long, *mark_gps_ns, Message::Mark1Pva(inspva(solution, *mark_gps_ns)))
            }
            PosMessage::Time { reported_gps_ns } => {
                let u = crate::gps_time::gps_ns_to_utc(*reported_gps_ns, self.leap_seconds);
                let tm = Time {
                    clock_status: ClockStatus::Valid,
                    offset_s: 0.0,
                    offset_std_s: 0.0,
                    utc_offset_s: -f64::from(self.leap_seconds),
                    utc_year: u.year as u32,
                    utc_month: u.month as u8,
                    utc_day: u.day as u8,
                    utc_hour: u.hour as u8,
                    utc_min: u.minute as u8,
                    utc_ms: u.second * 1000 + u.nanos / 1_000_000,
                    utc_status: UtcStatus::Valid,
                };
                (HeaderKind::Long, *reported_gps_ns, Message::Time(tm))
            }
            PosMessage::MarkTime { mark_gps_ns, .. } => {
                let (mark_week, mark_seconds) = week_seconds(*mark_gps_ns);
                let mt = MarkTime {
                    mark_week,
                    mark_seconds,
                    offset_s: 0.0,
                    offset_std_s: 0.0,
                    utc_offset_s: -f64::from(self.leap_seconds),
                    clock_status: ClockStatus::Valid,
                };
                (HeaderKind::Long, *mark_gps_ns, Message::Mark1Time(mt))
            }
        };
        let mut h = self.header(header_kind, t);
        h.sequence = self.sequence;
        encode_frame(&h, &m, out);
        Ok(m.name())
    }

    fn nmea(&mut self, fix: &GnssFix, sentence: &str, out: &mut Vec<u8>) -> Result<(), WireError> {
        let u = fix.utc;
        let utc = NmeaUtc::new(u.hour as u8, u.minute as u8, u.second as u8, u.nanos)
            .ok_or_else(|| err("NMEA time", format!("{u:?}")))?;
        let date = NmeaDate::new(u.year as u16, u.month as u8, u.day as u8)
            .map_err(|e| err("NMEA date", format!("{e:?}")))?;
        let v = fix.valid;
        let lat = v.then(|| fix.geodetic.lat_rad.to_degrees());
        let lon = v.then(|| fix.geodetic.lon_rad.to_degrees());
        let body = match sentence {
            "GGA" => Body::Gga(Gga {
                utc_time: Some(utc),
                lat_deg: lat,
                lon_deg: lon,
                fix_quality: Some(fix.quality),
                num_sats: Some(fix.satellites.min(99) as u8),
                hdop: v.then_some(fix.hdop),
                alt_msl_m: v.then_some(fix.geodetic.h_m - fix.undulation_m),
                geoid_sep_m: v.then_some(fix.undulation_m),
                dgps_age_s: None,
                dgps_station: None,
            }),
            "RMC" => Body::Rmc(Rmc {
                utc_time: Some(utc),
                status: Some(if v { 'A' } else { 'V' }),
                lat_deg: lat,
                lon_deg: lon,
                speed_mps: v.then_some(fix.speed_knots * 1852.0 / 3600.0),
                course_deg: v.then_some(fix.course_deg),
                date: Some(date),
                magvar_deg: None,
                mode: Some(if v { 'R' } else { 'N' }),
                nav_status: None,
            }),
            "ZDA" => Body::Zda(Zda {
                utc_time: Some(utc),
                date: Some(date),
                zone_hours: Some(0),
                zone_minutes: Some(0),
            }),
            "GSA" => return gsa(fix, out),
            "GSV" => return gsv(fix, out),
            "GST" => Body::Gst(Gst {
                utc_time: Some(utc),
                range_rms_m: v.then_some(0.8),
                semi_major_sigma_m: v.then_some(fix.sigma_m[0].max(fix.sigma_m[1])),
                semi_minor_sigma_m: v.then_some(fix.sigma_m[0].min(fix.sigma_m[1])),
                orientation_deg: v.then_some(0.0),
                lat_sigma_m: v.then_some(fix.sigma_m[0]),
                lon_sigma_m: v.then_some(fix.sigma_m[1]),
                alt_sigma_m: v.then_some(fix.sigma_m[2]),
            }),
            other => return Err(err("NMEA sentence", format!("{other} is not generated"))),
        };
        protocols::nmea::encode::encode(&NmeaMessage::new(&fix.talker, body), out)
            .map_err(|e| err("NMEA", e))?;
        Ok(())
    }

    fn can(&mut self, msg: &CanMessage) -> Result<CanFrame, WireError> {
        match *msg {
            CanMessage::Sync { .. } => {
                CanOpenMessage::Sync { counter: None }.encode().map_err(|e| err("SYNC", e))
            }
            CanMessage::EncoderPosition { node, count, .. } => {
                let cfg = EncoderAxisConfig { node, ..EncoderAxisConfig::default() };
                cfg.encode_position(i64::from(count)).map_err(|e| err("encoder TPDO", e))
            }
            CanMessage::Heartbeat { node, state } => {
                let state = NmtState::from_code(state).unwrap_or(NmtState::Operational);
                CanOpenMessage::Heartbeat { node, state, toggle: false }
                    .encode()
                    .map_err(|e| err("heartbeat", e))
            }
            CanMessage::TriggerExposure { node, frame_counter, board_us, exposure_us } => {
                TriggerMessage::Exposure(ExposureReport {
                    board_time_us: board_us as u32,
                    frame_counter: frame_counter as u16,
                    exposure_us: exposure_us.min(0xFFFF) as u16,
                })
                .encode(node)
                .map_err(|e| err("trigger exposure", e))
            }
            CanMessage::TriggerPps { node, pps_counter, board_us } => {
                TriggerMessage::Pps(PpsReport {
                    board_time_us: board_us as u32,
                    pps_counter: pps_counter as u16,
                })
                .encode(node)
                .map_err(|e| err("trigger PPS", e))
            }
            CanMessage::ErrorFrame { class } => {
                CanFrame::error_frame(class, &[0; 8]).map_err(|e| err("error frame", e))
            }
        }
    }
}

/// GSA: with talker GN one sentence per constellation (NMEA 4.11 system ids 1 GPS, 3 Galileo),
/// else one for all; at most 12 used satellites each (the sentence's slots).
fn gsa(fix: &GnssFix, out: &mut Vec<u8>) -> Result<(), WireError> {
    let [pdop, hdop, vdop] = fix.dop.map_or([None; 3], |d| d.map(Some));
    let groups: Vec<(Option<u8>, Vec<u16>)> = if fix.talker == "GN" {
        [(Constellation::Gps, 1u8), (Constellation::Galileo, 3)]
            .into_iter()
            .map(|(c, sys)| {
                let ids = fix
                    .sky
                    .iter()
                    .filter(|s| s.used && s.constellation == c)
                    .map(|s| s.id)
                    .collect();
                (Some(sys), ids)
            })
            .collect()
    } else {
        vec![(None, fix.sky.iter().filter(|s| s.used).map(|s| s.id).collect())]
    };
    for (system_id, ids) in groups {
        let mut sat_ids = SatIds::default();
        for id in ids.into_iter().take(12) {
            sat_ids.push(id);
        }
        let body = Body::Gsa(Gsa {
            selection_mode: Some('A'),
            fix_type: Some(if fix.valid { 3 } else { 1 }),
            sat_ids,
            pdop,
            hdop,
            vdop,
            system_id,
            tdop: None,
        });
        protocols::nmea::encode::encode(&NmeaMessage::new(&fix.talker, body), out)
            .map_err(|e| err("NMEA GSA", e))?;
    }
    Ok(())
}

/// GSV: per constellation (talkers GP, GA), four satellites a sentence.
fn gsv(fix: &GnssFix, out: &mut Vec<u8>) -> Result<(), WireError> {
    for (c, talker) in [(Constellation::Gps, "GP"), (Constellation::Galileo, "GA")] {
        let sats: Vec<_> = fix.sky.iter().filter(|s| s.constellation == c).collect();
        let n_msgs = sats.len().div_ceil(4).max(1);
        for (k, chunk) in sats.chunks(4).enumerate() {
            let mut v = GsvSats::default();
            for s in chunk {
                v.push(SatInView {
                    id: Some(s.id),
                    elevation_deg: Some(s.elevation_deg.round() as i16),
                    azimuth_deg: Some((s.azimuth_deg.round() as u16) % 360),
                    snr_dbhz: Some(s.snr_dbhz.round() as u8),
                });
            }
            let body = Body::Gsv(Gsv {
                num_msgs: Some(n_msgs as u8),
                msg_num: Some(k as u8 + 1),
                sats_in_view: Some(sats.len() as u16),
                sats: v,
                signal_id: None,
            });
            protocols::nmea::encode::encode(&NmeaMessage::new(talker, body), out)
                .map_err(|e| err("NMEA GSV", e))?;
        }
    }
    Ok(())
}
