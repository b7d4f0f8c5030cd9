//! Typed bodies of the sentences this module interprets, and their decoders.
//!
//! Every value the sentence leaves empty is `None` (never 0). Units are in the field names;
//! angles are degrees, speeds metres per second (converted from knots, 1 kn = 1852/3600 m/s),
//! lengths metres.

use super::error::{DecodeError, DecodeErrorKind};
use super::fields::{
    FieldIter, count_fields, parse_char, parse_ddmmyy, parse_f64, parse_i16, parse_latlon,
    parse_time, parse_u8, parse_u16,
};
use super::time::{NmeaDate, UtcTime};
use serde::{Serialize, Serializer};

/// Metres per second in one knot (exactly 1852 m per hour).
pub const MPS_PER_KNOT: f64 = 1852.0 / 3600.0;

/// Reads fields in order, remembering the index for error reports.
pub(crate) struct Reader<'a> {
    it: FieldIter<'a>,
    /// 1-based index of the last field read (field 0 is the address).
    index: u8,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(payload: &'a [u8]) -> Self {
        Reader { it: FieldIter::new(payload), index: 0 }
    }

    #[inline]
    fn raw(&mut self) -> &'a [u8] {
        self.index = self.index.saturating_add(1);
        self.it.next_or_empty()
    }

    /// Whether another field follows.
    #[inline]
    fn has_more(&self) -> bool {
        self.it.has_more()
    }

    #[inline]
    fn wrap<T>(&self, r: Result<T, DecodeErrorKind>) -> Result<T, DecodeError> {
        r.map_err(|kind| DecodeError { field: self.index, kind })
    }

    #[inline]
    fn f64(&mut self) -> Result<Option<f64>, DecodeError> {
        let f = self.raw();
        self.wrap(parse_f64(f))
    }
    #[inline]
    fn u8(&mut self) -> Result<Option<u8>, DecodeError> {
        let f = self.raw();
        self.wrap(parse_u8(f))
    }
    #[inline]
    fn u16(&mut self) -> Result<Option<u16>, DecodeError> {
        let f = self.raw();
        self.wrap(parse_u16(f))
    }
    #[inline]
    fn i16(&mut self) -> Result<Option<i16>, DecodeError> {
        let f = self.raw();
        self.wrap(parse_i16(f))
    }
    #[inline]
    fn char(&mut self) -> Result<Option<char>, DecodeError> {
        let f = self.raw();
        self.wrap(parse_char(f))
    }
    #[inline]
    fn time(&mut self) -> Result<Option<UtcTime>, DecodeError> {
        let f = self.raw();
        self.wrap(parse_time(f))
    }
    /// Latitude then longitude (four fields).
    #[inline]
    fn lat_lon(&mut self) -> Result<(Option<f64>, Option<f64>), DecodeError> {
        let v = self.raw();
        let h = self.raw();
        let lat = self.wrap(parse_latlon(v, h, 90, b'N', b'S'))?;
        let v = self.raw();
        let h = self.raw();
        let lon = self.wrap(parse_latlon(v, h, 180, b'E', b'W'))?;
        Ok((lat, lon))
    }
    /// A unit letter that must be `unit` or empty.
    #[inline]
    fn unit(&mut self, unit: u8) -> Result<(), DecodeError> {
        let f = self.raw();
        match f {
            [] => Ok(()),
            [u] if *u == unit => Ok(()),
            _ => Err(DecodeError { field: self.index, kind: DecodeErrorKind::BadUnit }),
        }
    }
    /// A value with a trailing unit letter, like `278.161,M`.
    #[inline]
    fn f64_unit(&mut self, unit: u8) -> Result<Option<f64>, DecodeError> {
        let v = self.f64()?;
        self.unit(unit)?;
        Ok(v)
    }
}

/// Up to eight mode-indicator letters (GNS prints one per constellation: `AAAN`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ModeIndicators {
    bytes: [u8; 8],
    len: u8,
}

impl ModeIndicators {
    /// From ASCII letters; `None` if more than eight or not letters.
    pub fn new(s: &[u8]) -> Option<Self> {
        if s.len() > 8 || !s.iter().all(u8::is_ascii_alphabetic) {
            return None;
        }
        let mut bytes = [0u8; 8];
        bytes[..s.len()].copy_from_slice(s);
        Some(ModeIndicators { bytes, len: s.len() as u8 })
    }
    /// The letters, e.g. `"AAAN"` (GPS autonomous, GLONASS autonomous, Galileo autonomous,
    /// BeiDou none).
    pub fn as_str(&self) -> &str {
        // Only ASCII letters are ever stored.
        core::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("")
    }
}

impl Serialize for ModeIndicators {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// GGA — global positioning system fix data.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Gga {
    /// UTC time of the position.
    pub utc_time: Option<UtcTime>,
    /// Latitude, degrees, north positive.
    pub lat_deg: Option<f64>,
    /// Longitude, degrees, east positive.
    pub lon_deg: Option<f64>,
    /// 0 invalid, 1 GPS, 2 DGPS, 3 PPS, 4 RTK fixed, 5 RTK float, 6 dead reckoning, 7 manual,
    /// 8 simulator.
    pub fix_quality: Option<u8>,
    /// Satellites used.
    pub num_sats: Option<u8>,
    /// Horizontal dilution of precision.
    pub hdop: Option<f64>,
    /// Antenna altitude above mean sea level (the geoid), metres.
    pub alt_msl_m: Option<f64>,
    /// Geoid separation (ellipsoid height − MSL height), metres.
    pub geoid_sep_m: Option<f64>,
    /// Age of differential corrections, seconds.
    pub dgps_age_s: Option<f64>,
    /// Differential reference station ID.
    pub dgps_station: Option<u16>,
}

impl Gga {
    #[inline]
    pub(crate) fn decode(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let utc_time = r.time()?;
        let (lat_deg, lon_deg) = r.lat_lon()?;
        Ok(Gga {
            utc_time,
            lat_deg,
            lon_deg,
            fix_quality: r.u8()?,
            num_sats: r.u8()?,
            hdop: r.f64()?,
            alt_msl_m: r.f64_unit(b'M')?,
            geoid_sep_m: r.f64_unit(b'M')?,
            dgps_age_s: r.f64()?,
            dgps_station: r.u16()?,
        })
    }
}

/// RMC — recommended minimum specific GNSS data.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Rmc {
    /// UTC time of the position.
    pub utc_time: Option<UtcTime>,
    /// `A` valid, `V` navigation receiver warning.
    pub status: Option<char>,
    /// Latitude, degrees, north positive.
    pub lat_deg: Option<f64>,
    /// Longitude, degrees, east positive.
    pub lon_deg: Option<f64>,
    /// Speed over ground, m/s (the sentence prints knots).
    pub speed_mps: Option<f64>,
    /// Course over ground, degrees true.
    pub course_deg: Option<f64>,
    /// Date (two-digit year as given).
    pub date: Option<NmeaDate>,
    /// Magnetic variation, degrees, east positive.
    pub magvar_deg: Option<f64>,
    /// NMEA 2.3+ mode indicator (A autonomous, D differential, E estimated, F float RTK,
    /// M manual, N not valid, P precise, R RTK, S simulator).
    pub mode: Option<char>,
    /// NMEA 4.1+ navigational status (S safe, C caution, U unsafe, V not valid).
    pub nav_status: Option<char>,
}

impl Rmc {
    #[inline]
    pub(crate) fn decode(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let utc_time = r.time()?;
        let status = r.char()?;
        let (lat_deg, lon_deg) = r.lat_lon()?;
        let speed_mps = r.f64()?.map(|kn| kn * MPS_PER_KNOT);
        let course_deg = r.f64()?;
        let f = r.raw();
        let date = r.wrap(parse_ddmmyy(f))?;
        let var = r.f64()?;
        let f = r.raw();
        let (magvar_deg, shifted_mode) = match (var, f) {
            (None, []) | (None, [b'E' | b'W']) => (None, None),
            (Some(v), [b'E']) => (Some(v), None),
            (Some(v), [b'W']) => (Some(-v), None),
            // The Saab R4 drops the empty variation's E/W field, so the mode lands here
            // (`…,010611,,A*6A`): a letter other than E/W after an empty variation is the mode.
            (None, [m]) if m.is_ascii_uppercase() => (None, Some(char::from(*m))),
            _ => return Err(DecodeError { field: r.index, kind: DecodeErrorKind::BadHemisphere }),
        };
        let (mode, nav_status) = match shifted_mode {
            Some(m) => (Some(m), r.char()?),
            None => (r.char()?, r.char()?),
        };
        Ok(Rmc {
            utc_time,
            status,
            lat_deg,
            lon_deg,
            speed_mps,
            course_deg,
            date,
            magvar_deg,
            mode,
            nav_status,
        })
    }
}

/// GNS — GNSS fix data (multi-constellation GGA).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Gns {
    /// UTC time of the position.
    pub utc_time: Option<UtcTime>,
    /// Latitude, degrees, north positive.
    pub lat_deg: Option<f64>,
    /// Longitude, degrees, east positive.
    pub lon_deg: Option<f64>,
    /// One mode letter per constellation (GPS, GLONASS, Galileo, BeiDou, QZSS, NavIC order).
    pub mode: ModeIndicators,
    /// Satellites used.
    pub num_sats: Option<u8>,
    /// Horizontal dilution of precision.
    pub hdop: Option<f64>,
    /// Altitude above mean sea level, metres.
    pub alt_msl_m: Option<f64>,
    /// Geoid separation, metres.
    pub geoid_sep_m: Option<f64>,
    /// Age of differential data, seconds.
    pub dgps_age_s: Option<f64>,
    /// Differential reference station ID.
    pub dgps_station: Option<u16>,
    /// NMEA 4.1+ navigational status.
    pub nav_status: Option<char>,
}

impl Gns {
    #[inline]
    pub(crate) fn decode(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let utc_time = r.time()?;
        let (lat_deg, lon_deg) = r.lat_lon()?;
        let f = r.raw();
        let mode = ModeIndicators::new(f)
            .ok_or(DecodeError { field: r.index, kind: DecodeErrorKind::BadChar })?;
        Ok(Gns {
            utc_time,
            lat_deg,
            lon_deg,
            mode,
            num_sats: r.u8()?,
            hdop: r.f64()?,
            alt_msl_m: r.f64()?,
            geoid_sep_m: r.f64()?,
            dgps_age_s: r.f64()?,
            dgps_station: r.u16()?,
            nav_status: r.char()?,
        })
    }
}

/// GLL — geographic position, latitude/longitude.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Gll {
    /// Latitude, degrees, north positive.
    pub lat_deg: Option<f64>,
    /// Longitude, degrees, east positive.
    pub lon_deg: Option<f64>,
    /// UTC time of the position.
    pub utc_time: Option<UtcTime>,
    /// `A` valid, `V` invalid.
    pub status: Option<char>,
    /// NMEA 2.3+ mode indicator.
    pub mode: Option<char>,
}

impl Gll {
    #[inline]
    pub(crate) fn decode(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let (lat_deg, lon_deg) = r.lat_lon()?;
        Ok(Gll { lat_deg, lon_deg, utc_time: r.time()?, status: r.char()?, mode: r.char()? })
    }
}

/// ZDA — time and date, with a four-digit year.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Zda {
    /// UTC time.
    pub utc_time: Option<UtcTime>,
    /// UTC date (full year).
    pub date: Option<NmeaDate>,
    /// Local zone hours (−13…+13), as printed.
    pub zone_hours: Option<i16>,
    /// Local zone minutes.
    pub zone_minutes: Option<u8>,
}

impl Zda {
    #[inline]
    pub(crate) fn decode(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let utc_time = r.time()?;
        let day = r.u8()?;
        let month = r.u8()?;
        let year = r.u16()?;
        let date = match (day, month, year) {
            (None, None, None) => None,
            (Some(d), Some(m), Some(y)) => Some(r.wrap(NmeaDate::new(y, m, d))?),
            _ => return Err(DecodeError { field: r.index, kind: DecodeErrorKind::BadDate }),
        };
        Ok(Zda { utc_time, date, zone_hours: r.i16()?, zone_minutes: r.u8()? })
    }
}

/// GST — GNSS pseudorange error statistics (1σ).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Gst {
    /// UTC time of the associated fix.
    pub utc_time: Option<UtcTime>,
    /// RMS of the pseudorange residuals, metres.
    pub range_rms_m: Option<f64>,
    /// Error ellipse semi-major axis 1σ, metres.
    pub semi_major_sigma_m: Option<f64>,
    /// Error ellipse semi-minor axis 1σ, metres.
    pub semi_minor_sigma_m: Option<f64>,
    /// Orientation of the semi-major axis, degrees from true north.
    pub orientation_deg: Option<f64>,
    /// Latitude error 1σ, metres.
    pub lat_sigma_m: Option<f64>,
    /// Longitude error 1σ, metres.
    pub lon_sigma_m: Option<f64>,
    /// Altitude error 1σ, metres.
    pub alt_sigma_m: Option<f64>,
}

impl Gst {
    #[inline]
    pub(crate) fn decode(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(Gst {
            utc_time: r.time()?,
            range_rms_m: r.f64()?,
            semi_major_sigma_m: r.f64()?,
            semi_minor_sigma_m: r.f64()?,
            orientation_deg: r.f64()?,
            lat_sigma_m: r.f64()?,
            lon_sigma_m: r.f64()?,
            alt_sigma_m: r.f64()?,
        })
    }
}

/// Satellite IDs of a GSA (standard: 12 slots; longer vendor variants up to 16).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SatIds {
    ids: [u16; 16],
    len: u8,
}

impl SatIds {
    /// The non-empty IDs in the order printed.
    pub fn as_slice(&self) -> &[u16] {
        &self.ids[..usize::from(self.len)]
    }
    /// Appends an ID; `false` when full.
    pub fn push(&mut self, id: u16) -> bool {
        if usize::from(self.len) >= self.ids.len() {
            return false;
        }
        self.ids[usize::from(self.len)] = id;
        self.len += 1;
        true
    }
}

impl Serialize for SatIds {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.as_slice())
    }
}

/// GSA — DOP and active satellites.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Gsa {
    /// `M` manual, `A` automatic 2D/3D.
    pub selection_mode: Option<char>,
    /// 1 no fix, 2 2D, 3 3D.
    pub fix_type: Option<u8>,
    /// IDs of satellites used (empty slots skipped).
    pub sat_ids: SatIds,
    /// Position DOP.
    pub pdop: Option<f64>,
    /// Horizontal DOP.
    pub hdop: Option<f64>,
    /// Vertical DOP.
    pub vdop: Option<f64>,
    /// NMEA 4.11 GNSS system ID (1 GPS, 2 GLONASS, 3 Galileo, 4 BeiDou, 5 QZSS, 6 NavIC).
    pub system_id: Option<u8>,
    /// A fourth DOP some receivers print where NMEA 4.11 has the system ID (SiRF TriG:
    /// `…,5.1,1.3,4.9,3.3*3D`; by the P/H/V order, presumably time DOP). Never encoded.
    pub tdop: Option<f64>,
}

impl Gsa {
    #[inline]
    pub(crate) fn decode(r: &mut Reader<'_>, n_fields: usize) -> Result<Self, DecodeError> {
        let selection_mode = r.char()?;
        let fix_type = r.u8()?;
        // 17 payload fields: NMEA ≤ 4.10 (12 IDs + 3 DOPs); 18: NMEA 4.11 adds the system ID.
        // Other counts: every field between the fix type and the three DOPs is an ID.
        let (n_ids, has_sys) = match n_fields {
            18 => (12, true),
            n => (n.saturating_sub(5), false),
        };
        let mut sat_ids = SatIds::default();
        for _ in 0..n_ids {
            if let Some(id) = r.u16()?
                && !sat_ids.push(id)
            {
                return Err(DecodeError { field: r.index, kind: DecodeErrorKind::TooManyFields });
            }
        }
        let (pdop, hdop, vdop) = (r.f64()?, r.f64()?, r.f64()?);
        let (mut system_id, mut tdop) = (None, None);
        if has_sys {
            let f = r.raw();
            if f.contains(&b'.') {
                tdop = r.wrap(super::fields::parse_f64(f))?;
            } else {
                system_id = r.wrap(super::fields::parse_u8(f))?;
            }
        }
        Ok(Gsa { selection_mode, fix_type, sat_ids, pdop, hdop, vdop, system_id, tdop })
    }
}

/// One satellite of a GSV sentence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct SatInView {
    /// Satellite ID (PRN or NMEA ID).
    pub id: Option<u16>,
    /// Elevation, degrees (−90…90).
    pub elevation_deg: Option<i16>,
    /// Azimuth, degrees true (0…359).
    pub azimuth_deg: Option<u16>,
    /// Carrier-to-noise density, dB-Hz; `None` when not tracking.
    pub snr_dbhz: Option<u8>,
}

/// Up to four [`SatInView`] of one GSV sentence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GsvSats {
    sats: [SatInView; 4],
    len: u8,
}

impl GsvSats {
    /// The satellites in the order printed.
    pub fn as_slice(&self) -> &[SatInView] {
        &self.sats[..usize::from(self.len)]
    }
    /// Appends a satellite; `false` when four are already there.
    pub fn push(&mut self, s: SatInView) -> bool {
        if usize::from(self.len) >= 4 {
            return false;
        }
        self.sats[usize::from(self.len)] = s;
        self.len += 1;
        true
    }
}

impl Serialize for GsvSats {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.as_slice())
    }
}

/// GSV — satellites in view.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Gsv {
    /// Number of GSV sentences in this cycle.
    pub num_msgs: Option<u8>,
    /// This sentence's number (1-based).
    pub msg_num: Option<u8>,
    /// Total satellites in view.
    pub sats_in_view: Option<u16>,
    /// The satellites this sentence describes (0–4).
    pub sats: GsvSats,
    /// NMEA 4.10+ signal ID.
    pub signal_id: Option<u8>,
}

impl Gsv {
    #[inline]
    pub(crate) fn decode(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let num_msgs = r.u8()?;
        let msg_num = r.u8()?;
        let sats_in_view = r.u16()?;
        let mut sats = GsvSats::default();
        let mut signal_id = None;
        // Groups of four fields per satellite; a single field left over is the NMEA 4.10
        // signal ID.
        while r.has_more() {
            let id = r.raw();
            if !r.has_more() {
                signal_id = r.wrap(super::fields::parse_u8(id))?;
                break;
            }
            let id = r.wrap(parse_u16(id))?;
            let s =
                SatInView { id, elevation_deg: r.i16()?, azimuth_deg: r.u16()?, snr_dbhz: r.u8()? };
            if !sats.push(s) {
                return Err(DecodeError { field: r.index, kind: DecodeErrorKind::TooManyFields });
            }
        }
        Ok(Gsv { num_msgs, msg_num, sats_in_view, sats, signal_id })
    }
}

/// VTG — course over ground and ground speed.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Vtg {
    /// Course over ground, degrees true.
    pub course_deg: Option<f64>,
    /// Course over ground, degrees magnetic.
    pub course_mag_deg: Option<f64>,
    /// Speed over ground, m/s (from the knots field, else from the km/h field).
    pub speed_mps: Option<f64>,
    /// NMEA 2.3+ mode indicator.
    pub mode: Option<char>,
}

impl Vtg {
    #[inline]
    pub(crate) fn decode(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let course_deg = r.f64_unit(b'T')?;
        let course_mag_deg = r.f64_unit(b'M')?;
        let knots = r.f64_unit(b'N')?;
        let kmh = r.f64_unit(b'K')?;
        let speed_mps = knots.map(|k| k * MPS_PER_KNOT).or(kmh.map(|k| k / 3.6));
        Ok(Vtg { course_deg, course_mag_deg, speed_mps, mode: r.char()? })
    }
}

/// HDT — true heading.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Hdt {
    /// Heading, degrees true.
    pub heading_deg: Option<f64>,
}

impl Hdt {
    #[inline]
    pub(crate) fn decode(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(Hdt { heading_deg: r.f64_unit(b'T')? })
    }
}

/// THS — true heading and status.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Ths {
    /// Heading, degrees true.
    pub heading_deg: Option<f64>,
    /// A autonomous, E estimated (dead reckoning), M manual, S simulator, V not valid.
    pub mode: Option<char>,
}

impl Ths {
    #[inline]
    pub(crate) fn decode(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(Ths { heading_deg: r.f64()?, mode: r.char()? })
    }
}

/// `$PASHR` attitude (the TSS/Applanix/NovAtel/Trimble form:
/// `$PASHR,hhmmss.sss,heading,T,roll,pitch,heave,roll_acc,pitch_acc,heading_acc,aiding,ins*hh`).
///
/// Sources: Applanix POS MV V5 guide table 20, NovAtel OEM7 PASHR log, Trimble PASHR page. The
/// last field is absent before NovAtel firmware 7.03. Ashtech's other `$PASHR,<id>,…` replies
/// (`POS`, `ATT`, `MCA`, …) are not this sentence; they decode as unknown.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Pashr {
    /// UTC time.
    pub utc_time: Option<UtcTime>,
    /// Heading, degrees true.
    pub heading_deg: Option<f64>,
    /// Roll, degrees (sign and convention per the sender: Tait-Bryan or TSS).
    pub roll_deg: Option<f64>,
    /// Pitch, degrees.
    pub pitch_deg: Option<f64>,
    /// Heave, metres.
    pub heave_m: Option<f64>,
    /// Roll 1σ, degrees.
    pub roll_sigma_deg: Option<f64>,
    /// Pitch 1σ, degrees.
    pub pitch_sigma_deg: Option<f64>,
    /// Heading 1σ, degrees.
    pub heading_sigma_deg: Option<f64>,
    /// Aiding / GNSS quality flag (Applanix: 0 none, 1 GNSS, 2 GNSS+GAMS).
    pub aiding_status: Option<u8>,
    /// IMU / INS status flag (Applanix: 0 IMU out, 1 satisfactory).
    pub ins_status: Option<u8>,
}

impl Pashr {
    /// Whether a `$PASHR` payload is the attitude sentence: its first field is a time of day.
    pub(crate) fn is_attitude(payload: &[u8]) -> bool {
        let first = FieldIter::new(payload).next_or_empty();
        parse_time(first).is_ok_and(|t| t.is_some())
    }

    #[inline]
    pub(crate) fn decode(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let utc_time = r.time()?;
        let heading_deg = r.f64_unit(b'T')?;
        Ok(Pashr {
            utc_time,
            heading_deg,
            roll_deg: r.f64()?,
            pitch_deg: r.f64()?,
            heave_m: r.f64()?,
            roll_sigma_deg: r.f64()?,
            pitch_sigma_deg: r.f64()?,
            heading_sigma_deg: r.f64()?,
            aiding_status: r.u8()?,
            ins_status: r.u8()?,
        })
    }
}

/// Field count helper re-exported for the dispatcher.
pub(crate) fn n_fields(payload: &[u8]) -> usize {
    count_fields(payload)
}
