//! gpsd's JSON protocol (`gpsd_json(5)`, protocol 3.14 as gpsd 3.22 speaks it), sans IO.
//!
//! Requests are lines starting with `?`, each holding one or more commands (`?WATCH={…};`,
//! `?POLL;`, `?DEVICES;`, `?VERSION;`) plus podd's `?LOCATE={"frame":N,"u":PX,"v":PX};` and
//! `?DETECT={"frame":N,"id":K,"u":PX,"v":PX,"sigma_px":S};`;
//! [`parse_request_line`] splits and parses them and turns anything else into an error that the
//! server answers with an `ERROR` object, as gpsd does. Responses are [`Message`]s, one JSON
//! object per line ending in CR LF (the Python client insists on `}\r\n`), with a `class`
//! attribute; like gpsd, absent or non-finite values are omitted, never `null`.
//!
//! gpsd classes: VERSION, DEVICES/DEVICE, WATCH, POLL, TPV, SKY, ATT, PPS, TOFF, ERROR. podd's:
//! EO (one per exposure), TARGET (answer to `?LOCATE`), TRACK (a confirmed ship track, from
//! detections), CLOCK (per-source sync state), HEALTH.
//! Error estimates follow gpsd's convention of 95 % confidence: 1.96σ per axis, 2.4477σ for a
//! circular horizontal error (`eph`), from the 1σ values podd carries.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use podd_core::clock::SyncState;
use podd_core::fusion::engine::{ExposureEo, PosSample, PosSigma};
use protocols::time::{NS_PER_S, civil_from_days, gps_to_utc};

/// gpsd protocol major version spoken.
pub const PROTO_MAJOR: u32 = 3;
/// gpsd protocol minor version spoken (gpsd 3.22's).
pub const PROTO_MINOR: u32 = 14;
/// 95 % factor for one normally distributed axis.
pub const K95_1D: f64 = 1.96;
/// 95 % factor for a circular 2-D normal error (√(−2 ln 0.05)).
pub const K95_2D: f64 = 2.4477;

/// `?WATCH` arguments (every field optional, unknown ones ignored as gpsd does). How an absent
/// field is read is gpsd's (`json_watch_read` of gpsd 3.22): see [`Watch::apply`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WatchArgs {
    /// Start (true, the default when absent) or stop (false) streaming.
    #[serde(default)]
    pub enable: Option<bool>,
    /// JSON reports (absent: unchanged).
    #[serde(default)]
    pub json: Option<bool>,
    /// NMEA: a textual device's sentences as received, pseudo-NMEA made from a binary
    /// device's solution (absent: unchanged).
    #[serde(default)]
    pub nmea: Option<bool>,
    /// Raw device data: 1 textual sentences as received and binary packets hex-dumped, 2 binary
    /// data verbatim (absent: unchanged).
    #[serde(default)]
    pub raw: Option<i64>,
    /// Scaled AIS/subframe data (meaningless here, echoed; absent: false).
    #[serde(default)]
    pub scaled: Option<bool>,
    /// Timing information (absent: false).
    #[serde(default)]
    pub timing: Option<bool>,
    /// AIS split type 24 (meaningless here, echoed; absent: false).
    #[serde(default)]
    pub split24: Option<bool>,
    /// PPS/TOFF reports (absent: false).
    #[serde(default)]
    pub pps: Option<bool>,
    /// Only this device (absent: every device).
    #[serde(default)]
    pub device: Option<String>,
}

/// `?LOCATE` arguments: a pixel in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocateArgs {
    /// Frame number (as in EO's `frame`).
    pub frame: u64,
    /// Pixel column (px; podd's convention: (0, 0) is the centre of the top-left pixel).
    pub u: f64,
    /// Pixel row (px).
    pub v: f64,
}

/// One parsed command.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// `?WATCH;` (query) or `?WATCH={…};`.
    Watch(Option<WatchArgs>),
    /// `?POLL;`.
    Poll,
    /// `?DEVICES;`.
    Devices,
    /// `?VERSION;`.
    Version,
    /// `?LOCATE={…};`.
    Locate(LocateArgs),
    /// `?DETECT={…};`: a detector's pixel detection for the tracker.
    Detect(Detection),
}

/// Why a command was not understood; becomes an `ERROR` message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RequestError {
    /// The line does not start with `?`.
    #[error("Unrecognized request '{0}'")]
    NotARequest(String),
    /// An unknown command name.
    #[error("Unrecognized request '{0}'")]
    Unknown(String),
    /// The JSON argument did not parse.
    #[error("Invalid {command}: {reason}")]
    BadArgument {
        /// Command name.
        command: &'static str,
        /// What was wrong.
        reason: String,
    },
    /// A command that needs an argument came without one.
    #[error("{0} requires an argument")]
    MissingArgument(&'static str),
}

/// Longest request line accepted (gpsd's limit is 80 characters; podd allows more for LOCATE
/// but still bounds what one client can make it buffer).
pub const MAX_REQUEST_LEN: usize = 1024;

/// Parses one request line (without or with its CR LF) into its commands, in order.
pub fn parse_request_line(line: &str) -> Vec<Result<Request, RequestError>> {
    let line = line.trim_matches(|c: char| c == '\r' || c == '\n' || c == ' ' || c == '\t');
    if line.is_empty() {
        return Vec::new();
    }
    let mut out = Vec::new();
    let mut rest = line;
    while !rest.is_empty() {
        let Some(body) = rest.strip_prefix('?') else {
            out.push(Err(RequestError::NotARequest(truncate(rest))));
            break;
        };
        let name_len = body.find(|c: char| !c.is_ascii_alphanumeric()).unwrap_or(body.len());
        let name = &body[..name_len];
        let after = &body[name_len..];
        let (arg, next) = if let Some(json) = after.strip_prefix('=') {
            let end = json_object_end(json);
            (Some(&json[..end]), &json[end..])
        } else {
            (None, after)
        };
        rest = next.trim_start_matches([';', '\r', '\n', ' ']);
        out.push(command(name, arg));
    }
    out
}

fn command(name: &str, arg: Option<&str>) -> Result<Request, RequestError> {
    fn json<'a, T: Deserialize<'a>>(command: &'static str, s: &'a str) -> Result<T, RequestError> {
        serde_json::from_str(s)
            .map_err(|e| RequestError::BadArgument { command, reason: e.to_string() })
    }
    match name {
        "WATCH" => Ok(Request::Watch(arg.map(|a| json("WATCH", a)).transpose()?)),
        "POLL" => Ok(Request::Poll),
        "DEVICES" => Ok(Request::Devices),
        "VERSION" => Ok(Request::Version),
        "LOCATE" => match arg {
            Some(a) => Ok(Request::Locate(json("LOCATE", a)?)),
            None => Err(RequestError::MissingArgument("LOCATE")),
        },
        "DETECT" => match arg {
            Some(a) => Ok(Request::Detect(json("DETECT", a)?)),
            None => Err(RequestError::MissingArgument("DETECT")),
        },
        other => Err(RequestError::Unknown(truncate(other))),
    }
}

/// Byte length of the JSON object at the start of `s` (braces balanced outside strings), or
/// up to the next `;` if it is not an object.
fn json_object_end(s: &str) -> usize {
    if !s.starts_with('{') {
        return s.find(';').unwrap_or(s.len());
    }
    let (mut depth, mut in_str, mut esc) = (0usize, false, false);
    for (i, c) in s.char_indices() {
        if in_str {
            match (esc, c) {
                (true, _) => esc = false,
                (false, '\\') => esc = true,
                (false, '"') => in_str = false,
                _ => {}
            }
            continue;
        }
        match c {
            '"' => in_str = true,
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return i + 1;
                }
            }
            _ => {}
        }
    }
    s.len()
}

fn truncate(s: &str) -> String {
    s.chars().take(40).collect()
}

/// ISO 8601 UTC with milliseconds, as gpsd writes it (`2026-12-12T15:30:43.123Z`).
pub fn iso8601_utc(gps_ns: i64, leap_s: i32) -> String {
    let (days, tod_ns) = gps_to_utc(gps_ns, leap_s);
    let (y, m, d) = civil_from_days(days);
    let ms = tod_ns / 1_000_000;
    let (h, min, s, ms) = (ms / 3_600_000, ms / 60_000 % 60, ms / 1000 % 60, ms % 1000);
    format!("{y:04}-{m:02}-{d:02}T{h:02}:{min:02}:{s:02}.{ms:03}Z")
}

/// ISO 8601 UTC with milliseconds from a UTC time in ns since the Unix epoch.
pub fn iso8601_unix_ns(unix_ns: i64) -> String {
    let days = unix_ns.div_euclid(86_400 * NS_PER_S);
    let ms = unix_ns.rem_euclid(86_400 * NS_PER_S) / 1_000_000;
    let (y, m, d) = civil_from_days(days);
    let (h, min, s, ms) = (ms / 3_600_000, ms / 60_000 % 60, ms / 1000 % 60, ms % 1000);
    format!("{y:04}-{m:02}-{d:02}T{h:02}:{min:02}:{s:02}.{ms:03}Z")
}

fn fin(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// `VERSION`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Version {
    /// podd release.
    pub release: String,
    /// Revision.
    pub rev: String,
    /// Protocol major version.
    pub proto_major: u32,
    /// Protocol minor version.
    pub proto_minor: u32,
}

impl Default for Version {
    fn default() -> Self {
        Version {
            release: env!("CARGO_PKG_VERSION").to_string(),
            rev: concat!("podd-", env!("CARGO_PKG_VERSION")).to_string(),
            proto_major: PROTO_MAJOR,
            proto_minor: PROTO_MINOR,
        }
    }
}

/// One `DEVICE`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Device {
    /// Device path (or name, e.g. `can0`).
    pub path: String,
    /// Driver, e.g. `NovAtel`, `NMEA0183`, `CANopen`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub driver: Option<String>,
    /// When it was opened (ISO 8601).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub activated: Option<String>,
    /// Bit 1: has seen GPS data, bit 2: RTCM, bit 4: AIS… (gpsd `SEEN_*`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flags: Option<u32>,
    /// 0: NMEA mode, 1: binary (native).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub native: Option<u32>,
    /// Baud rate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bps: Option<u32>,
    /// Parity `N`/`E`/`O`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parity: Option<String>,
    /// Stop bits.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopbits: Option<u32>,
    /// Report cycle (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cycle: Option<f64>,
}

/// `DEVICES`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Devices {
    /// The devices, each serialised with `"class":"DEVICE"`.
    pub devices: Vec<Tagged<Device>>,
}

/// A nested object carrying its own `class` (gpsd's DEVICES list and POLL arrays).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Tagged<T> {
    /// The class name.
    pub class: String,
    /// The object.
    #[serde(flatten)]
    pub inner: T,
}

impl<T> Tagged<T> {
    /// Wraps `inner` with `class`.
    pub fn new(class: &str, inner: T) -> Self {
        Tagged { class: class.to_string(), inner }
    }
}

/// `WATCH` (the client's current watch policy).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Watch {
    /// Streaming on (gpsd's `watcher`).
    pub enable: bool,
    /// JSON reports on.
    pub json: bool,
    /// NMEA on: sentences of NMEA devices, pseudo-NMEA of binary ones.
    pub nmea: bool,
    /// Raw mode: 0 off, 1 sentences + hex-dumped binary packets, 2 verbatim.
    pub raw: i64,
    /// Echoed.
    pub scaled: bool,
    /// Timing reports.
    pub timing: bool,
    /// Echoed.
    pub split24: bool,
    /// PPS/TOFF reports.
    pub pps: bool,
    /// Only reports from this device (TPV, SKY, ATT, PPS, TOFF, NMEA and raw data); podd's own
    /// classes always pass.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub device: Option<String>,
}

/// What a device's raw data is, for [`Watch::raw_for`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RawKind {
    /// A textual (NMEA) sentence as the device sent it: to `raw` ≥ 1 or `nmea` clients.
    Sentence,
    /// Binary bytes from the device: verbatim to `raw` = 2 clients (`raw` = 1 gets a
    /// [`RawKind::Packet`] hex dump instead).
    Binary,
    /// One complete binary packet, for the `raw` = 1 hex dump.
    Packet,
    /// A pseudo-NMEA sentence podd made from a binary device's solution: to `nmea` clients.
    PseudoNmea,
}

impl Watch {
    /// Applies a `?WATCH={…}` argument the way gpsd 3.22's `json_watch_read` does: `enable`
    /// defaults to true; `json`, `nmea` and `raw` keep their value when absent; `pps`,
    /// `scaled`, `split24` and `timing` default to false; `device` to every device.
    pub fn apply(&mut self, a: &WatchArgs) {
        self.enable = a.enable.unwrap_or(true);
        self.json = a.json.unwrap_or(self.json);
        self.nmea = a.nmea.unwrap_or(self.nmea);
        self.raw = a.raw.unwrap_or(self.raw);
        self.scaled = a.scaled.unwrap_or(false);
        self.timing = a.timing.unwrap_or(false);
        self.split24 = a.split24.unwrap_or(false);
        self.pps = a.pps.unwrap_or(false);
        self.device = a.device.clone().filter(|d| !d.is_empty());
    }

    fn subscribed(&self, device: &str) -> bool {
        self.enable && self.device.as_deref().is_none_or(|d| d == device)
    }

    /// Whether a streamed message of this class goes to a client with this policy.
    pub fn wants(&self, m: &Message) -> bool {
        if !(self.enable && self.json) {
            return false;
        }
        let from = match m {
            Message::Tpv(t) => Some(&t.device),
            Message::Sky(s) => Some(&s.device),
            Message::Att(a) => Some(&a.device),
            Message::Pps(p) | Message::Toff(p) => {
                if !self.pps {
                    return false;
                }
                Some(&p.device)
            }
            _ => None,
        };
        from.is_none_or(|d| self.subscribed(d))
    }

    /// Whether raw data of `kind` from `device` goes to this client (gpsd's `raw_report` and
    /// `pseudonmea_report`).
    pub fn raw_for(&self, device: &str, kind: RawKind) -> bool {
        self.subscribed(device)
            && match kind {
                RawKind::Sentence => self.raw > 0 || self.nmea,
                RawKind::Binary => self.raw > 1,
                RawKind::Packet => self.raw == 1,
                RawKind::PseudoNmea => self.nmea,
            }
    }
}

/// gpsd's hex dump of a binary packet (`gpsd_hexdump`: two lowercase digits a byte, no
/// separator), with the CR LF `raw_report` adds.
pub fn hexdump_line(bytes: &[u8]) -> String {
    use std::fmt::Write;
    let mut s = String::with_capacity(bytes.len() * 2 + 2);
    for b in bytes {
        let _ = write!(s, "{b:02x}");
    }
    s.push_str("\r\n");
    s
}

/// `TPV`: time, position, velocity.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Tpv {
    /// Source device.
    pub device: String,
    /// 0 unknown, 1 no fix, 2 2-D, 3 3-D.
    pub mode: u8,
    /// 1 normal, 2 DGPS, … (omitted: unknown).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub status: Option<u8>,
    /// UTC, ISO 8601.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<String>,
    /// Time error, s, 95 %.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ept: Option<f64>,
    /// GPS − UTC, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leapseconds: Option<i32>,
    /// Latitude, deg.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lat: Option<f64>,
    /// Longitude, deg.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lon: Option<f64>,
    /// Height above the WGS 84 ellipsoid, m.
    #[serde(rename = "altHAE", skip_serializing_if = "Option::is_none")]
    pub alt_hae: Option<f64>,
    /// Height above mean sea level, m (needs the geoid separation).
    #[serde(rename = "altMSL", skip_serializing_if = "Option::is_none")]
    pub alt_msl: Option<f64>,
    /// Geoid separation (HAE − MSL), m.
    #[serde(rename = "geoidSep", skip_serializing_if = "Option::is_none")]
    pub geoid_sep: Option<f64>,
    /// Course over ground, deg from true north.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub track: Option<f64>,
    /// Horizontal speed, m/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// Vertical speed (up), m/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub climb: Option<f64>,
    /// Velocity north, m/s.
    #[serde(rename = "velN", skip_serializing_if = "Option::is_none")]
    pub vel_n: Option<f64>,
    /// Velocity east, m/s.
    #[serde(rename = "velE", skip_serializing_if = "Option::is_none")]
    pub vel_e: Option<f64>,
    /// Velocity down, m/s.
    #[serde(rename = "velD", skip_serializing_if = "Option::is_none")]
    pub vel_d: Option<f64>,
    /// Longitude error, m, 95 %.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub epx: Option<f64>,
    /// Latitude error, m, 95 %.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub epy: Option<f64>,
    /// Vertical error, m, 95 %.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub epv: Option<f64>,
    /// Horizontal error, m, 95 %.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eph: Option<f64>,
}

impl Tpv {
    /// From a POS solution. `leap_s`: GPS − UTC (None: time omitted); `sigma`: the latest
    /// INSSTDEV if fresh; `time_sigma_ns`: 1σ of the solution's time; `geoid_sep_m`: undulation
    /// when the POS reported one. A solution with a bad INS status is reported as mode 1.
    pub fn from_pos(
        device: &str,
        pos: &PosSample,
        leap_s: Option<i32>,
        sigma: Option<&PosSigma>,
        time_sigma_ns: Option<f64>,
        geoid_sep_m: Option<f64>,
    ) -> Self {
        let time = leap_s.map(|l| iso8601_utc(pos.gps_ns.ns(), l));
        let ept = time_sigma_ns.filter(|_| time.is_some()).and_then(|s| fin(K95_1D * s * 1e-9));
        if !pos.status_ok {
            return Tpv {
                device: device.to_string(),
                mode: 1,
                time,
                ept,
                leapseconds: leap_s,
                ..Tpv::default()
            };
        }
        let [n, e, d] = pos.vel_ned_mps;
        let track = fin(e.atan2(n).to_degrees().rem_euclid(360.0));
        let (epx, epy, epv, eph) = match sigma {
            Some(s) => {
                let [sn, se, sd] = s.position_ned_m;
                (
                    fin(K95_1D * se),
                    fin(K95_1D * sn),
                    fin(K95_1D * sd),
                    fin(K95_2D * ((sn * sn + se * se) / 2.0).sqrt()),
                )
            }
            None => (None, None, None, None),
        };
        Tpv {
            device: device.to_string(),
            mode: 3,
            status: Some(1),
            time,
            ept,
            leapseconds: leap_s,
            lat: fin(pos.lat_rad.to_degrees()),
            lon: fin(pos.lon_rad.to_degrees()),
            alt_hae: fin(pos.height_m),
            alt_msl: geoid_sep_m.and_then(|g| fin(pos.height_m - g)),
            geoid_sep: geoid_sep_m.and_then(fin),
            track,
            speed: fin(n.hypot(e)),
            climb: fin(-d),
            vel_n: fin(n),
            vel_e: fin(e),
            vel_d: fin(d),
            epx,
            epy,
            epv,
            eph,
        }
    }

    /// From an exposure's EO: the POS solution interpolated to mid-exposure, with the
    /// exposure's time σ and the camera pose's position σ (NED diagonal of its covariance).
    pub fn from_eo(device: &str, eo: &ExposureEo, leap_s: Option<i32>) -> Self {
        let c = &eo.covariance;
        let sigma = PosSigma {
            gps_ns: eo.exposure.mid_gps_ns,
            position_ned_m: [c[0][0].sqrt(), c[1][1].sqrt(), c[2][2].sqrt()],
            attitude_rad: [c[3][3].sqrt(), c[4][4].sqrt(), c[5][5].sqrt()],
        };
        let mut pos = eo.pos;
        pos.gps_ns = eo.exposure.mid_gps_ns;
        pos.status_ok &= eo.flags.pos_status_ok;
        Tpv::from_pos(device, &pos, leap_s, Some(&sigma), Some(eo.exposure.sigma_ns), None)
    }
}

/// One satellite in `SKY` (gpsd 3.22's names; PRN in gpsd's NMEA numbering: GPS 1–32, SBAS
/// 33–64, GLONASS 65–96, Galileo 301–336, BeiDou 401–463).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SkySat {
    /// PRN (see above).
    #[serde(rename = "PRN")]
    pub prn: u16,
    /// Elevation, deg.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub el: Option<f64>,
    /// Azimuth, deg from true north.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub az: Option<f64>,
    /// Signal strength (C/N0), dB-Hz.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ss: Option<f64>,
    /// Used in the current solution.
    pub used: bool,
    /// GNSS id (0 GPS, 1 SBAS, 2 Galileo, 3 BeiDou, 5 QZSS, 6 GLONASS).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnssid: Option<u8>,
    /// Satellite id within its GNSS.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub svid: Option<u16>,
}

/// `SKY`: the satellites a receiver sees (from its GSV sentences) and uses (GSA), with the
/// dilutions of precision (GSA).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Sky {
    /// Source device.
    pub device: String,
    /// UTC of the fix these belong to, ISO 8601.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<String>,
    /// Horizontal dilution of precision.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hdop: Option<f64>,
    /// Vertical dilution of precision.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vdop: Option<f64>,
    /// Position (3-D) dilution of precision.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pdop: Option<f64>,
    /// Satellites in view.
    #[serde(rename = "nSat")]
    pub n_sat: u32,
    /// Satellites used.
    #[serde(rename = "uSat")]
    pub u_sat: u32,
    /// The satellites.
    pub satellites: Vec<SkySat>,
}

/// `ATT`: attitude.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Att {
    /// Source device.
    pub device: String,
    /// UTC, ISO 8601.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<String>,
    /// Heading (true), deg [0, 360).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heading: Option<f64>,
    /// Pitch, deg.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pitch: Option<f64>,
    /// Roll, deg.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub roll: Option<f64>,
    /// Yaw, deg (same as heading for an INS).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub yaw: Option<f64>,
}

impl Att {
    /// From a POS solution (NovAtel roll, pitch, azimuth).
    pub fn from_pos(device: &str, pos: &PosSample, leap_s: Option<i32>) -> Self {
        let heading = fin(pos.azimuth_rad.to_degrees().rem_euclid(360.0));
        Att {
            device: device.to_string(),
            time: leap_s.map(|l| iso8601_utc(pos.gps_ns.ns(), l)),
            heading,
            pitch: fin(pos.pitch_rad.to_degrees()),
            roll: fin(pos.roll_rad.to_degrees()),
            yaw: heading,
        }
    }

    /// From an exposure's EO (the POS attitude at mid-exposure).
    pub fn from_eo(device: &str, eo: &ExposureEo, leap_s: Option<i32>) -> Self {
        let mut pos = eo.pos;
        pos.gps_ns = eo.exposure.mid_gps_ns;
        Att::from_pos(device, &pos, leap_s)
    }
}

/// `PPS` or `TOFF`: a pulse (or a serial time message) as the device and the host saw it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TimeOffset {
    /// Source device.
    pub device: String,
    /// True (GPS-derived UTC) time, s.
    pub real_sec: i64,
    /// True time, ns part.
    pub real_nsec: i64,
    /// Host CLOCK_REALTIME at the event, s.
    pub clock_sec: i64,
    /// Host time, ns part.
    pub clock_nsec: i64,
    /// Precision, log2 s (e.g. −20 ≈ 1 µs).
    pub precision: i32,
}

impl TimeOffset {
    /// From a true UTC time and the host realtime clock, both ns since the Unix epoch.
    pub fn new(device: &str, real_unix_ns: i64, clock_unix_ns: i64, precision: i32) -> Self {
        TimeOffset {
            device: device.to_string(),
            real_sec: real_unix_ns.div_euclid(NS_PER_S),
            real_nsec: real_unix_ns.rem_euclid(NS_PER_S),
            clock_sec: clock_unix_ns.div_euclid(NS_PER_S),
            clock_nsec: clock_unix_ns.rem_euclid(NS_PER_S),
            precision,
        }
    }
}

/// podd `EO`: one exposure's exterior orientation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Eo {
    /// Source (the pod).
    pub device: String,
    /// Frame number.
    pub frame: u64,
    /// Mid-exposure UTC, ISO 8601 (ms; omitted while leap seconds are unknown).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<String>,
    /// Mid-exposure GPS time, ns since 1980-01-06.
    pub gps_ns: i64,
    /// 1σ of the exposure time, ns.
    pub time_sigma_ns: f64,
    /// Sync state of the exposure time.
    pub time_state: SyncState,
    /// Camera perspective centre, ECEF m.
    pub camera_ecef_m: [f64; 3],
    /// Camera → ECEF quaternion `[w, x, y, z]`.
    pub ecef_from_cam_wxyz: [f64; 4],
    /// Camera latitude, deg (POS point interpolated, as in TPV).
    pub lat: f64,
    /// Longitude, deg.
    pub lon: f64,
    /// Ellipsoidal height of the POS point, m.
    #[serde(rename = "altHAE")]
    pub alt_hae: f64,
    /// POS roll, pitch, heading at mid-exposure, deg.
    pub pos_rph_deg: [f64; 3],
    /// Gimbal azimuth, elevation, deg.
    pub gimbal_deg: [f64; 2],
    /// Camera position 1σ north, east, down, m.
    pub sigma_ned_m: [f64; 3],
    /// Camera attitude 1σ about north, east, down, deg.
    pub sigma_att_deg: [f64; 3],
    /// Full 6×6 covariance (position NED m², attitude rad²).
    pub covariance: [[f64; 6]; 6],
    /// Untrustworthy (stale/missing inputs, bad POS status, unsynced time).
    pub degraded: bool,
    /// Per-stream quality.
    pub flags: podd_core::fusion::engine::EoFlags,
    /// MARKxPVA − interpolation: position m, attitude rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mark_check_m_rad: Option<[f64; 2]>,
    /// A zoom camera's interior orientation at this exposure (zoom position and its σ, focal
    /// length px, principal point px, distortion, their σ); absent for a fixed camera.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interior: Option<podd_core::fusion::eo::InteriorUsed>,
}

impl Eo {
    /// From the engine's output.
    pub fn from_eo(device: &str, eo: &ExposureEo, leap_s: Option<i32>) -> Self {
        let c = &eo.covariance;
        let p = &eo.pos;
        Eo {
            device: device.to_string(),
            frame: eo.exposure.frame,
            time: leap_s.map(|l| iso8601_utc(eo.exposure.mid_gps_ns.ns(), l)),
            gps_ns: eo.exposure.mid_gps_ns.ns(),
            time_sigma_ns: eo.exposure.sigma_ns,
            time_state: eo.exposure.state,
            camera_ecef_m: eo.camera_ecef_m,
            ecef_from_cam_wxyz: eo.ecef_from_cam_wxyz,
            lat: p.lat_rad.to_degrees(),
            lon: p.lon_rad.to_degrees(),
            alt_hae: p.height_m,
            pos_rph_deg: [
                p.roll_rad.to_degrees(),
                p.pitch_rad.to_degrees(),
                p.azimuth_rad.to_degrees().rem_euclid(360.0),
            ],
            gimbal_deg: [eo.gimbal_rad[0].to_degrees(), eo.gimbal_rad[1].to_degrees()],
            sigma_ned_m: [c[0][0].sqrt(), c[1][1].sqrt(), c[2][2].sqrt()],
            sigma_att_deg: [
                c[3][3].sqrt().to_degrees(),
                c[4][4].sqrt().to_degrees(),
                c[5][5].sqrt().to_degrees(),
            ],
            covariance: eo.covariance,
            degraded: eo.flags.degraded,
            flags: eo.flags,
            mark_check_m_rad: eo.mark_check.map(|m| [m.position_m, m.attitude_rad]),
            interior: eo.interior,
        }
    }
}

pub use podd_core::locate::Target;
pub use podd_core::track::{Detection, TrackReport};

/// One clock source in `CLOCK`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClockSource {
    /// Source name (`host_pps`, `pos`, `trigger_board`, `can`…).
    pub name: String,
    /// Sync state.
    pub state: SyncState,
    /// Offset source − GPS time at the last update, ns.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub offset_ns: Option<i64>,
    /// Fractional frequency error, parts per 10⁹.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub freq_ppb: Option<f64>,
    /// 1σ of a mapped time, ns.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma_ns: Option<f64>,
}

/// podd `CLOCK`: per-source sync state and offsets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    /// UTC of the report.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<String>,
    /// GPS − UTC in use.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leapseconds: Option<i32>,
    /// Where `leapseconds` came from: `device` (the POS's TIME log) or `configured`
    /// (`clock.leap_seconds`); left out while unknown.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leapsource: Option<String>,
    /// The sources.
    pub sources: Vec<ClockSource>,
}

/// One device in `HEALTH`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeviceHealth {
    /// Device name/path.
    pub name: String,
    /// The device's path as listed in `DEVICES` (serial path, CAN interface or bus folder,
    /// PPS/GPIO device), when the name is a short one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    /// Open and delivering valid, useful messages within its staleness bound (every part too).
    pub ok: bool,
    /// Valid, useful messages per second lately.
    pub rate_hz: f64,
    /// Decode/IO errors since start.
    pub errors: u64,
    /// Why the device is not ok (silent, not open, a part silent); absent when ok.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// How late podd's loop handled this device's data in the last report interval, after its
    /// own time (CAN: the wire stamp; POS: the log's GPS time on the host clock); absent when
    /// there was none (`runtime::timing`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency: Option<LatencyHealth>,
    /// The gimbal bus's SYNC regularity against its configured period (`runtime::timing`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sync: Option<SyncHealth>,
    /// The zoom camera's read-back (`[devices.camera]` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraHealth>,
}

/// HEALTH `devices[].camera` of the zoom camera: its last zoom reading and the VISCA
/// conversation's counters (since the pipeline was built: start or the last engine reload).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraHealth {
    /// Zoom encoder position of the last reading, counts (0x0000 wide … 0x4000 optical tele).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zoom_position: Option<u16>,
    /// The lens table's focal length at that position, px.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focal_length_px: Option<f64>,
    /// The same in mm (with `[camera] pixel_pitch_um`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focal_length_mm: Option<f64>,
    /// Age of the last reading (its stamp) at the report, ms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample_age_ms: Option<f64>,
    /// Focus encoder position of the last focus reading, counts (0x1000 far … 0xC000 near;
    /// `poll_focus`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focus_position: Option<u16>,
    /// Age of the last focus reading at the report, ms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focus_age_ms: Option<f64>,
    /// Inquiries written.
    pub inquiries: u64,
    /// Zoom position replies turned into samples.
    pub replies: u64,
    /// Focus position replies turned into samples (`poll_focus`).
    #[serde(default, skip_serializing_if = "is_zero_u64")]
    pub focus_replies: u64,
    /// Error replies, answers that did not parse, answers with no inquiry waiting.
    pub errors: u64,
    /// Inquiries left unanswered past `inquiry_timeout_ns`.
    pub timeouts: u64,
    /// Polls skipped because the link was down or its queue full.
    pub polls_skipped: u64,
}

/// HEALTH `devices[].latency`: the delay from a datum's own time to the moment podd's loop
/// handled it, over the last report interval, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencyHealth {
    /// Samples in the interval.
    pub samples: u64,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Largest, µs.
    pub max_us: f64,
    /// Largest since start, µs.
    pub max_ever_us: f64,
}

/// HEALTH `devices[].sync` of the gimbal bus: SYNC against its nominal period.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SyncHealth {
    /// The nominal period, µs.
    pub period_us: f64,
    /// SYNCs seen in the last report interval.
    pub syncs: u64,
    /// SYNCs missing in the last report interval (a gap of k periods counts k − 1; a silence
    /// beyond 1000 periods is an outage, counted as none).
    pub missed: u64,
    /// SYNCs missing since start.
    pub missed_total: u64,
    /// Longest interval between two SYNCs in the last report interval, µs.
    pub max_gap_us: f64,
    /// 99th percentile of |interval − whole periods| in the last report interval, µs: the
    /// producer's jitter plus this host's stamping noise.
    pub jitter_p99_us: f64,
}

/// podd `HEALTH`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Health {
    /// One-line summary (also systemd's STATUS=).
    pub status: String,
    /// Devices.
    pub devices: Vec<DeviceHealth>,
    /// EOs produced.
    pub eos: u64,
    /// Of which degraded.
    pub degraded: u64,
    /// Degraded EOs since start per reason (an EO with two reasons counts under both; the
    /// names of the EO's `reasons`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub degraded_reasons: BTreeMap<String, u64>,
    /// Connected clients.
    pub clients: u64,
    /// Messages dropped to slow clients since start (all clients).
    pub dropped: u64,
    /// The live KLV output (`[outputs.klv] udp`/`file`), when configured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub klv: Option<KlvHealth>,
    /// The recording, when `[recording] enabled`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<RecordingHealth>,
}

/// HEALTH `recording`: the recorder's state and its losses since start.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordingHealth {
    /// `recording`, `suspended` (a file-system error, e.g. a full disk: waiting for space) or
    /// `finished`.
    pub state: String,
    /// The file being written, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// Why it is suspended.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Times the current recording was suspended.
    pub suspensions: u64,
    /// Times it resumed into a new file.
    pub resumes: u64,
    /// Messages not recorded while suspended.
    pub lost_messages: u64,
}

/// HEALTH `klv`: counters of the live KLV output since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct KlvHealth {
    /// ST 0601 packets made (one per EO sent).
    pub packets: u64,
    /// UDP datagrams sent.
    pub sent: u64,
    /// UDP datagrams that could not be sent (dropped).
    pub dropped: u64,
    /// Bytes appended to the file.
    pub file_bytes: u64,
    /// Failed file writes.
    pub file_errors: u64,
}

/// `POLL`: the latest fix per device.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Poll {
    /// UTC now.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<String>,
    /// Devices delivering.
    pub active: u32,
    /// Latest TPV per device.
    pub tpv: Vec<Tagged<Tpv>>,
    /// Latest ATT per device.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub att: Vec<Tagged<Att>>,
    /// Latest SKY per device (receivers that report satellites).
    pub sky: Vec<Tagged<Sky>>,
}

/// `ERROR`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Error {
    /// What went wrong.
    pub message: String,
}

/// Every object podd sends.
///
/// Values are short-lived (built, serialised once, dropped), so the size spread between
/// variants does not matter; the EO, by far the largest, is boxed.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "class")]
pub enum Message {
    /// gpsd `VERSION`.
    #[serde(rename = "VERSION")]
    Version(Version),
    /// gpsd `DEVICES`.
    #[serde(rename = "DEVICES")]
    Devices(Devices),
    /// gpsd `WATCH`.
    #[serde(rename = "WATCH")]
    Watch(Watch),
    /// gpsd `POLL`.
    #[serde(rename = "POLL")]
    Poll(Poll),
    /// gpsd `TPV`.
    #[serde(rename = "TPV")]
    Tpv(Tpv),
    /// gpsd `SKY`.
    #[serde(rename = "SKY")]
    Sky(Sky),
    /// gpsd `ATT`.
    #[serde(rename = "ATT")]
    Att(Att),
    /// gpsd `PPS`.
    #[serde(rename = "PPS")]
    Pps(TimeOffset),
    /// gpsd `TOFF`.
    #[serde(rename = "TOFF")]
    Toff(TimeOffset),
    /// gpsd `ERROR`.
    #[serde(rename = "ERROR")]
    Error(Error),
    /// podd `EO`.
    #[serde(rename = "EO")]
    Eo(Box<Eo>),
    /// podd `TARGET`.
    #[serde(rename = "TARGET")]
    Target(Target),
    /// podd `TRACK`.
    #[serde(rename = "TRACK")]
    Track(TrackReport),
    /// podd `CLOCK`.
    #[serde(rename = "CLOCK")]
    Clock(Clock),
    /// podd `HEALTH`.
    #[serde(rename = "HEALTH")]
    Health(Health),
}

impl Message {
    /// The wire form: compact JSON plus CR LF. Non-finite numbers, which JSON cannot carry,
    /// become `null` in serde_json; the constructors above omit them instead, and this
    /// function never fails for these types.
    pub fn to_line(&self) -> String {
        let mut s = serde_json::to_string(self).unwrap_or_else(|e| {
            format!(r#"{{"class":"ERROR","message":"serialisation failed: {e}"}}"#)
        });
        s.push_str("\r\n");
        s
    }

    /// An `ERROR` for a request problem.
    pub fn error(e: &RequestError) -> Self {
        Message::Error(Error { message: e.to_string() })
    }
}

fn is_zero_u64(n: &u64) -> bool {
    *n == 0
}
