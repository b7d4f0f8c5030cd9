//! The podd configuration file: one TOML document for devices, geometry, camera, clock, engine,
//! outputs and recording.
//!
//! Every table denies unknown keys. [`load`]/[`parse`] report the first problem as a
//! [`ConfigError`] whose message names the dotted key path and the `line:column` (1-based) of the
//! offending key or value, e.g. `podd.toml:12:8: devices.pos.baud: invalid value: integer
//! `-9600`, expected u32`. Schema errors come from serde/toml (their byte span is mapped back to
//! a key through toml's spanned parse tree); semantic checks ([`Config::validate`]) run after
//! and are located the same way. The annotated example is `daemon/podd.example.toml`.
//!
//! On SIGHUP the runtime re-reads the file and calls [`diff`] to learn which devices must be
//! reopened; devices whose settings are equal keep running.

use std::net::IpAddr;
use std::ops::Range;
use std::path::{Path, PathBuf};

use georef::camera::{CameraConfig, CameraModel};
use georef::chain::ChainConfig;
use protocols::canopen::profile::GimbalCanProfile;
use serde::{Deserialize, Serialize};
use toml::de::{DeTable, DeValue};

use podd_core::clock::envelope::EnvelopeConfig;
use podd_core::clock::pps::PpsConfig;
use podd_core::clock::sync_grid::SyncGridConfig;
use podd_core::fusion::engine::{EngineConfig, FusionOptions};

/// Default TCP port of the client socket (gpsd keeps 2947).
pub const DEFAULT_TCP_PORT: u16 = 2948;

/// Baud rates a Linux tty accepts (termios `Bxxx` constants).
pub const STANDARD_BAUDS: &[u32] = &[
    1200, 2400, 4800, 9600, 19_200, 38_400, 57_600, 115_200, 230_400, 460_800, 500_000, 576_000,
    921_600, 1_000_000, 1_152_000, 1_500_000, 2_000_000, 2_500_000, 3_000_000, 3_500_000,
    4_000_000,
];

/// The whole configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Device connections.
    pub devices: Devices,
    /// Kinematic chain (mount, lever arm, gimbal zeros, boresight).
    pub geometry: ChainConfig,
    /// Interior orientation.
    pub camera: CameraConfig,
    /// Clock discipline.
    #[serde(default)]
    pub clock: ClockConfig,
    /// Fusion engine options.
    pub engine: FusionOptions,
    /// Client socket and chrony outputs.
    #[serde(default)]
    pub outputs: Outputs,
    /// On-disk recording.
    #[serde(default)]
    pub recording: Recording,
    /// Target location (`?LOCATE`): the surface pixel rays are intersected with.
    #[serde(default)]
    pub target: TargetConfig,
    /// A calibration file (`podctl calibrate --out`), relative to this file: its `[chain]` and
    /// `[camera]` replace `[geometry]` and `[camera]`, and its boresight σ replaces
    /// `engine.boresight_sigma_deg` (see [`apply_calibration_file`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<PathBuf>,
    /// A zoom lens's calibrated interior orientation (`[[lens.node]]`, written here or taken
    /// from the calibration file's `[lens]`): the interior orientation at each calibrated zoom
    /// position, interpolated between them (`georef::zoom`). Absent: `[camera]` holds at every
    /// zoom.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lens: Option<calib::output::LensTable>,
    /// Inputs other than devices: pixel detections for the ship tracker (`[inputs.detections]`).
    #[serde(default)]
    pub inputs: Inputs,
    /// The ship tracker (`[track]`, [`podd_core::track`]): detections from `?DETECT` and
    /// `[inputs.detections]` become `TRACK`s.
    #[serde(default)]
    pub track: TrackConfig,
}

pub use podd_core::locate::TargetConfig;
pub use podd_core::track::TrackConfig;

/// `[inputs]`: data podd takes from other programs.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inputs {
    /// A video detector's pixel detections (`[inputs.detections]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detections: Option<DetectionsInput>,
}

/// `[inputs.detections]`: where a detector that only sends puts its detections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectionsInput {
    /// UDP address podd listens on (`"127.0.0.1:5600"`, `"0.0.0.0:5600"`): one JSON detection
    /// `{"frame":N,"id":K,"u":U,"v":V,"sigma_px":S}` per datagram, as `?DETECT` takes it.
    pub udp: std::net::SocketAddr,
}

/// Why the `[target]` surface could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SurfaceLoadError {
    /// `surface = "sea-level"` without a grid.
    #[error("required with surface = \"sea-level\" (e.g. /usr/share/proj/egm96_15.gtx)")]
    NoGrid,
    /// `surface = "terrain"` without a DEM.
    #[error("required with surface = \"terrain\" (a GeoTIFF DEM, e.g. a Copernicus GLO-30 tile)")]
    NoDem,
    /// `dem_vertical = "geoid"` without a geoid grid.
    #[error("required with dem_vertical = \"egm96\" (e.g. /usr/share/proj/egm96_15.gtx)")]
    NoDemGeoid,
    /// The DEM cannot be a surface (no valid height, or the geoid grid does not cover it).
    #[error("{path}: {source}")]
    Terrain {
        /// The DEM file.
        path: String,
        /// What is wrong.
        source: georef::surface::SurfaceError,
    },
    /// The grid file could not be opened or read.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        message: String,
    },
    /// The grid file is not a valid grid.
    #[error("{path}: {source}")]
    Grid {
        /// The file.
        path: String,
        /// What is wrong with it.
        source: georef::geoid::GeoidError,
    },
}

/// The `[target] geoid_grid`, read, when one is configured: the geoid the KLV MSL tags use
/// ([`crate::klv::packet::PacketContext::geoid`]).
pub fn target_geoid(
    t: &TargetConfig,
) -> Result<Option<std::sync::Arc<georef::geoid::GeoidGrid>>, SurfaceLoadError> {
    t.geoid_grid.as_deref().map(|p| read_geoid_grid(p).map(std::sync::Arc::new)).transpose()
}

/// Reads a geoid grid file: its header is checked against the file's length before the rest
/// is read ([`georef::geoid::GeoidGrid::check_file_len`]).
pub fn read_geoid_grid(path: &Path) -> Result<georef::geoid::GeoidGrid, SurfaceLoadError> {
    use std::io::Read;
    let shown = || path.display().to_string();
    let io = |e: std::io::Error| SurfaceLoadError::Io { path: shown(), message: e.to_string() };
    let grid = |source| SurfaceLoadError::Grid { path: shown(), source };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    let mut start = Vec::with_capacity(40);
    (&mut f).take(40).read_to_end(&mut start).map_err(io)?;
    georef::geoid::GeoidGrid::check_file_len(&start, len).map_err(grid)?;
    // `take`: no more than the checked length, even if the file grows meanwhile.
    f.take(len - start.len() as u64).read_to_end(&mut start).map_err(io)?;
    georef::geoid::GeoidGrid::from_bytes(&start).map_err(grid)
}

/// The `[target]` surface `?LOCATE` intersects rays with: the constant height, sea level on
/// the `geoid_grid` file, or terrain on the `dem` file (and `geoid_grid` for an orthometric
/// DEM) (read here).
pub fn target_surface(
    t: &TargetConfig,
) -> Result<std::sync::Arc<dyn georef::surface::TargetSurface>, SurfaceLoadError> {
    use georef::surface::SurfaceKind;
    Ok(match t.surface {
        SurfaceKind::Ellipsoid => std::sync::Arc::new(t.ellipsoid()),
        SurfaceKind::SeaLevel => {
            let path = t.geoid_grid.as_deref().ok_or(SurfaceLoadError::NoGrid)?;
            let grid = read_geoid_grid(path)?;
            std::sync::Arc::new(t.sea_level(std::sync::Arc::new(grid)))
        }
        SurfaceKind::Terrain => {
            use georef::dem::{DemVertical, Terrain};
            use podd_core::locate::DemVerticalKind;
            let path = t.dem.as_deref().ok_or(SurfaceLoadError::NoDem)?;
            // The geoid module's reader takes GeoTIFFs of any heights (a DEM is a grid of
            // heights as a geoid grid is one of undulations).
            let dem = std::sync::Arc::new(read_geoid_grid(path)?);
            let vertical = match t.dem_vertical {
                DemVerticalKind::Ellipsoid => DemVertical::Ellipsoid,
                DemVerticalKind::Geoid => {
                    let g = t.geoid_grid.as_deref().ok_or(SurfaceLoadError::NoDemGeoid)?;
                    DemVertical::Geoid {
                        grid: std::sync::Arc::new(read_geoid_grid(g)?),
                        sigma_m: t.geoid_sigma_m,
                    }
                }
            };
            let terrain = Terrain::new(dem, vertical, t.dem_sigma_m).map_err(|source| {
                SurfaceLoadError::Terrain { path: path.display().to_string(), source }
            })?;
            std::sync::Arc::new(terrain)
        }
    })
}

/// Device connections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Devices {
    /// The POS (NovAtel SPAN) serial port.
    pub pos: PosDevice,
    /// An optional stand-alone GNSS receiver (NMEA).
    #[serde(default)]
    pub gnss: Option<SerialDevice>,
    /// The gimbal CAN bus.
    #[serde(default)]
    pub can: Option<CanDevice>,
    /// Kernel PPS inputs.
    #[serde(default)]
    pub pps: Vec<PpsInput>,
    /// GPIO edge inputs (strobes, event lines).
    #[serde(default)]
    pub gpio: Vec<GpioInput>,
    /// A zoom camera block read back over VISCA (`[devices.camera]`): podd polls its zoom
    /// position (and focus, `poll_focus`); needs a lens table (`[[lens.node]]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraDevice>,
}

/// The zoom camera's VISCA link (`[devices.camera]`): a serial port (`path`, `baud`,
/// `framing`) or VISCA over IP (`udp`), the poll rate and what is known of the camera's
/// processing time (`podd_core::ingest::visca::ViscaLink`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraDevice {
    /// Serial port of the camera's VISCA line, e.g. `/dev/ttyUSB1` (give this or `udp`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathBuf>,
    /// VISCA over IP: the camera's `HOST:PORT` (UDP; a Sony camera listens on 52381).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub udp: Option<String>,
    /// Baud rate of the serial line (VISCA: 9600 or 38400; default 9600).
    #[serde(default = "d_visca_baud")]
    pub baud: u32,
    /// Character framing of the serial line (default `"8N1"`, VISCA's).
    #[serde(default)]
    pub framing: Framing,
    /// The camera's VISCA address, 1 … 7 (default 1).
    #[serde(default = "d_visca_address")]
    pub address: u8,
    /// Zoom position inquiries per second (default 20).
    #[serde(default = "d_poll_hz")]
    pub poll_hz: f64,
    /// Poll the focus position too (`CAM_FocusPosInq` right after each zoom inquiry, at the
    /// same rate; default false): the focus at each exposure then indexes a lens table with
    /// focus (`[[lens.node]] focus`) and is carried on the EO (`interior.focus_position`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub poll_focus: bool,
    /// The camera's minimum time from a request's last byte to its reply's first byte, ns
    /// (its documented or bench-measured processing time; default 0: unknown).
    #[serde(default)]
    pub reply_latency_ns: i64,
    /// The width of the camera's processing-time spread above that minimum, ns (absent:
    /// unknown, only the read bound holds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reply_jitter_ns: Option<i64>,
    /// An inquiry unanswered this long is counted lost, ns (default 1 s).
    #[serde(default = "d_inquiry_timeout_ns")]
    pub inquiry_timeout_ns: i64,
}

fn d_visca_baud() -> u32 {
    9600
}
fn d_visca_address() -> u8 {
    1
}
fn d_poll_hz() -> f64 {
    20.0
}
fn d_inquiry_timeout_ns() -> i64 {
    1_000_000_000
}

/// The byte rate VISCA over IP is timed at in `ViscaLink`: the payload's line time on a
/// network is microseconds (the network's own delay is the read bound's).
pub const VISCA_IP_BAUD: u32 = 10_000_000;

impl CameraDevice {
    /// The VISCA link the pipeline times the conversation with.
    pub fn link(&self) -> podd_core::ingest::visca::ViscaLink {
        podd_core::ingest::visca::ViscaLink {
            baud: if self.udp.is_some() { VISCA_IP_BAUD } else { self.baud },
            reply_latency_ns: self.reply_latency_ns,
            reply_jitter_ns: self.reply_jitter_ns,
            inquiry_timeout_ns: self.inquiry_timeout_ns,
        }
    }

    /// The inquiries podd writes at each poll, in order: the zoom position (`8x 09 04 47 FF`,
    /// x = [`CameraDevice::address`]) and, with `poll_focus`, the focus position
    /// (`8x 09 04 48 FF`).
    pub fn inquiries(&self) -> Vec<Vec<u8>> {
        use protocols::visca::{Address, Inquiry, Request};
        let a = Address::new(self.address).unwrap_or(Address::ONE);
        let ask = |q| Request::inquiry(a, q).encode().as_bytes().to_vec();
        let mut v = vec![ask(Inquiry::ZoomPosition)];
        if self.poll_focus {
            v.push(ask(Inquiry::FocusPosition));
        }
        v
    }

    /// The bytes of one poll on a serial line: [`CameraDevice::inquiries`] in one write (the
    /// line queues them; `podd_core::ingest::visca` times each on it).
    pub fn inquiry(&self) -> Vec<u8> {
        self.inquiries().concat()
    }

    /// Where the camera is: its serial path or `udp:HOST:PORT`.
    pub fn at(&self) -> String {
        match (&self.path, &self.udp) {
            (Some(p), _) => p.display().to_string(),
            (None, Some(u)) => format!("udp:{u}"),
            (None, None) => String::new(),
        }
    }

    fn check(&self) -> Result<(), (String, String)> {
        let k = |s: &str| format!("devices.camera.{s}");
        match (&self.path, &self.udp) {
            (Some(_), Some(_)) => {
                return Err((k("udp"), "give path (serial) or udp, not both".into()));
            }
            (None, None) => {
                return Err(("devices.camera".into(), "give path (serial) or udp".into()));
            }
            (None, Some(u)) => {
                let port = u.rsplit_once(':').and_then(|(h, p)| {
                    (!h.is_empty()).then_some(())?;
                    p.parse::<u16>().ok().filter(|&p| p != 0)
                });
                if port.is_none() {
                    return Err((k("udp"), format!("`{u}` is not HOST:PORT, e.g. 10.0.0.5:52381")));
                }
            }
            (Some(_), None) => {}
        }
        if !STANDARD_BAUDS.contains(&self.baud) {
            return Err((
                k("baud"),
                format!("{} is not a standard baud rate {STANDARD_BAUDS:?}", self.baud),
            ));
        }
        if !(1..=7).contains(&self.address) {
            return Err((k("address"), format!("{} is outside 1 … 7", self.address)));
        }
        if !(self.poll_hz.is_finite() && self.poll_hz > 0.0 && self.poll_hz <= 200.0) {
            return Err((k("poll_hz"), format!("{} is outside (0, 200] Hz", self.poll_hz)));
        }
        if self.reply_latency_ns < 0 {
            return Err((k("reply_latency_ns"), "must be ≥ 0".into()));
        }
        if self.reply_jitter_ns.is_some_and(|j| j < 0) {
            return Err((k("reply_jitter_ns"), "must be ≥ 0".into()));
        }
        if self.inquiry_timeout_ns <= 0 {
            return Err((k("inquiry_timeout_ns"), "must be > 0".into()));
        }
        Ok(())
    }
}

/// Serial character framing, written `"8N1"`, `"7E1"`, `"8O2"`…
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Framing {
    /// Data bits, 5..=8.
    pub data_bits: u8,
    /// Parity.
    pub parity: Parity,
    /// Stop bits, 1 or 2.
    pub stop_bits: u8,
}

/// Serial parity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Parity {
    /// No parity (`N`).
    None,
    /// Even (`E`).
    Even,
    /// Odd (`O`).
    Odd,
}

impl Default for Framing {
    fn default() -> Self {
        Framing { data_bits: 8, parity: Parity::None, stop_bits: 1 }
    }
}

impl Framing {
    /// The same framing as the line-timing type the drivers and the pipeline use.
    pub fn line(self) -> protocols::line::Framing {
        use protocols::line::Parity as P;
        protocols::line::Framing {
            data_bits: self.data_bits,
            parity: match self.parity {
                Parity::None => P::None,
                Parity::Even => P::Even,
                Parity::Odd => P::Odd,
            },
            stop_bits: self.stop_bits,
        }
    }
}

impl TryFrom<String> for Framing {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        let b = s.as_bytes();
        let bad =
            || format!("framing `{s}` is not <data bits 5-8><N|E|O><stop bits 1|2>, e.g. \"8N1\"");
        if b.len() != 3 {
            return Err(bad());
        }
        let data_bits = match b[0] {
            c @ b'5'..=b'8' => c - b'0',
            _ => return Err(bad()),
        };
        let parity = match b[1].to_ascii_uppercase() {
            b'N' => Parity::None,
            b'E' => Parity::Even,
            b'O' => Parity::Odd,
            _ => return Err(bad()),
        };
        let stop_bits = match b[2] {
            c @ b'1'..=b'2' => c - b'0',
            _ => return Err(bad()),
        };
        Ok(Framing { data_bits, parity, stop_bits })
    }
}

impl From<Framing> for String {
    fn from(f: Framing) -> String {
        let p = match f.parity {
            Parity::None => 'N',
            Parity::Even => 'E',
            Parity::Odd => 'O',
        };
        format!("{}{}{}", f.data_bits, p, f.stop_bits)
    }
}

/// The POS serial port and what to send it at start-up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PosDevice {
    /// Device path, e.g. `/dev/ttyUSB0`.
    pub path: PathBuf,
    /// Baud rate (one of [`STANDARD_BAUDS`]).
    pub baud: u32,
    /// Character framing (default `"8N1"`).
    #[serde(default)]
    pub framing: Framing,
    /// The protocol the POS speaks (default `"novatel-oem7"`, NovAtel OEM7 / SPAN logs; the
    /// list is [`podd_core::pipeline::PosDialect::ALL`]).
    #[serde(default)]
    pub protocol: podd_core::pipeline::PosDialect,
    /// Commands written one per line (CR LF) after opening, e.g. `LOG INSPVASB ONTIME 0.02`.
    #[serde(default)]
    pub startup_commands: Vec<String>,
    /// Correlation time of the POS's errors from its spec sheet (s): one value, or six for
    /// north, east, down, roll, pitch, heading. Fusion does not use it; it travels with the
    /// recording so that `podctl calibrate` on a recording models the POS errors as
    /// Gauss–Markov (without it: white, which is overconfident for the boresight).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_correlation_time_s: Option<Vec<f64>>,
}

/// A plain serial device.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialDevice {
    /// Device path.
    pub path: PathBuf,
    /// Baud rate (one of [`STANDARD_BAUDS`]).
    pub baud: u32,
    /// Character framing (default `"8N1"`).
    #[serde(default)]
    pub framing: Framing,
}

/// How CAN frames reach podd.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CanTransport {
    /// A kernel SocketCAN interface (`iface`).
    Socketcan,
    /// The datagram bus in folder `path` (`drivers::can::datagram`): a test transport for hosts
    /// without CAN, e.g. podsim or a bridge.
    Datagram,
}

/// The gimbal CAN bus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanDevice {
    /// Transport.
    pub transport: CanTransport,
    /// SocketCAN interface name (transport `socketcan`).
    #[serde(default)]
    pub iface: Option<String>,
    /// The datagram bus folder (transport `datagram`).
    #[serde(default)]
    pub path: Option<PathBuf>,
    /// Bus profile: encoder nodes and conventions, trigger board.
    #[serde(default)]
    pub profile: GimbalCanProfile,
    /// SYNC period when podd is the bus's SYNC producer, ns; 0 (default): another node
    /// produces SYNC.
    #[serde(default)]
    pub sync_period_ns: u64,
}

/// What a timing input marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputRole {
    /// The POS receiver's PPS at the host.
    HostPps,
    /// The camera strobe at the host.
    HostStrobe,
}

/// A kernel PPS device (`/dev/ppsN`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpsInput {
    /// Device path.
    pub path: PathBuf,
    /// What the pulse marks.
    pub role: InputRole,
}

/// A GPIO line read through the character device.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpioInput {
    /// Chip path, e.g. `/dev/gpiochip0`.
    pub chip: PathBuf,
    /// Line offset on the chip.
    pub line: u32,
    /// What the edge marks.
    pub role: InputRole,
    /// Trigger on the falling edge instead of the rising one.
    #[serde(default)]
    pub falling_edge: bool,
}

/// Clock discipline.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClockConfig {
    /// GPS − UTC leap seconds until a device reports them (none: wait for the device).
    #[serde(default)]
    pub leap_seconds: Option<i32>,
    /// Host PPS discipline.
    #[serde(default)]
    pub host_pps: PpsConfig,
    /// Host envelope model (message-arrival minima).
    #[serde(default)]
    pub envelope: EnvelopeConfig,
    /// Trigger board PPS discipline.
    #[serde(default)]
    pub trigger_pps: PpsConfig,
    /// Host clock from the trigger board's PPS reports (`[clock.trigger_pps_reports]`, an
    /// envelope table whose `latency_min_ns` is the least time from the GPS second to the
    /// report's receive stamp); absent: not used.
    #[serde(default)]
    pub trigger_pps_reports: Option<EnvelopeConfig>,
    /// Host clock from the trigger board's exposure reports
    /// (`[clock.trigger_exposure_reports]`: `frame_ns`, the report frame's longest wire time
    /// plus the interframe space, and an `[clock.trigger_exposure_reports.envelope]` table
    /// whose `latency_min_ns` is the least time from the strobe's falling edge to the report's
    /// receive stamp); absent: not used.
    #[serde(default)]
    pub trigger_exposure_reports: Option<podd_core::clock::host::ExposureReportConfig>,
    /// Host clock from a GPS-locked SYNC producer on the gimbal bus (`[clock.sync_grid]`:
    /// `period_ns`, `phase_ns` and an `[clock.sync_grid.envelope]` table whose `latency_min_ns`
    /// is the least time from the grid instant to the SYNC's receive stamp); absent: not used.
    #[serde(default)]
    pub sync_grid: Option<SyncGridConfig>,
}

/// Client socket and chrony outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Outputs {
    /// Unix socket for clients (mode 0660); none: no Unix socket.
    pub unix_socket: Option<PathBuf>,
    /// TCP listen address (loopback by default).
    pub tcp_addr: IpAddr,
    /// TCP port; 0 disables TCP.
    pub tcp_port: u16,
    /// Messages queued per client before the oldest are dropped.
    pub client_queue: usize,
    /// Most connected clients (Unix and TCP together); one more gets `ERROR` "too many
    /// clients" and is closed. Also held below the descriptor limit less a reserve for the
    /// devices and recordings ([`crate::service::server::FD_RESERVE`]).
    pub max_clients: usize,
    /// `?LOCATE` requests per second one client may make, sustained; beyond it (and the burst)
    /// a request gets `ERROR` "rate limited" and is not located.
    pub locate_rate_hz: f64,
    /// `?LOCATE` requests one client may make at once before the rate applies.
    pub locate_burst: u32,
    /// chrony SOCK refclock socket (created by chronyd); none: no chrony feed.
    pub chrony_sock: Option<PathBuf>,
    /// Most TPV + ATT pairs per second published from the POS solutions (the POS logs at
    /// 100–200 Hz; gpsd clients expect about 1–10 Hz). 0 publishes every solution.
    pub tpv_rate_hz: f64,
    /// MISB KLV (ST 0601) naming: what every packet says about the mission and the sensor.
    pub klv: KlvOutput,
}

/// `[outputs.klv]`: the names MISB ST 0601 carries in every packet (tags 3, 10, 11) and the
/// ST 0102 security marking (tag 48; always UNCLASSIFIED).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KlvOutput {
    /// Tag 3, mission id (1..127 ASCII characters).
    pub mission_id: String,
    /// Tag 10, platform designation, e.g. the aircraft type (1..127 ASCII characters).
    pub platform_designation: String,
    /// Tag 11, image source sensor, e.g. the camera's name (1..127 ASCII characters).
    pub image_source_sensor: String,
    /// ST 0102 classifying and object country, in the coding of `country_coding_method`
    /// (e.g. "DEU" for ISO 3166 three-letter).
    pub classifying_country: String,
    /// ST 0102 country coding method (tags 2 and 12; ST 0102's table: 14 = GENC three-letter).
    pub country_coding_method: u8,
    /// Live output: send each packet as UDP datagrams to `HOST:PORT` (unicast or multicast);
    /// none: no UDP output.
    pub udp: Option<String>,
    /// Live output: append each packet to this file; none: no file output.
    pub file: Option<PathBuf>,
    /// What the live outputs carry: the bare packets, or an MPEG transport stream.
    pub transport: KlvTransport,
    /// IPv4 multicast TTL of the UDP datagrams (1: the local network only).
    pub multicast_ttl: u32,
    /// Also send a packet for EOs flagged degraded (their pose may be wrong; off, like
    /// `podctl export` without `--include-degraded`).
    pub include_degraded: bool,
    /// Follow each ST 0601 packet with an ST 1107 Metric Geopositioning packet of the same
    /// exposure: ECEF pose, interior orientation and the pose's 6×6 covariance (ST 1010
    /// SDCC-FLP), [`crate::klv::packet::metric_geopositioning`]. Off by default: the two
    /// packets then travel together (one datagram, one TS access unit, one `/klv` message).
    pub st1107: bool,
    /// Nest an ST 0903 VMTI local set in each ST 0601 packet (tag 74) with the confirmed and
    /// coasting ship tracks podd has at that exposure ([`crate::klv::vmti`]); no track, no tag
    /// 74. Off by default, so recordings made before it replay bit for bit.
    pub vmti: bool,
}

/// `[outputs.klv] transport`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KlvTransport {
    /// One ST 0601 packet per UDP datagram; a file holds the packets back to back.
    #[default]
    Klv,
    /// An MPEG-TS with one asynchronous KLV stream (`klv::ts`): each exposure's 188-byte TS
    /// packets in datagrams of at most 7 (1316 bytes); a file holds the TS packets.
    Ts,
}

impl KlvOutput {
    /// The packet content part (everything but the destinations): a change of it starts a new
    /// recording, whose `/klv` channel must replay from its own configuration.
    pub fn same_packets(&self, other: &KlvOutput) -> bool {
        self.mission_id == other.mission_id
            && self.platform_designation == other.platform_designation
            && self.image_source_sensor == other.image_source_sensor
            && self.classifying_country == other.classifying_country
            && self.country_coding_method == other.country_coding_method
            && self.include_degraded == other.include_degraded
            && self.st1107 == other.st1107
            && self.vmti == other.vmti
    }

    /// Whether a live destination (UDP or file) is configured.
    pub fn has_destination(&self) -> bool {
        self.udp.is_some() || self.file.is_some()
    }
}

/// Checks a `HOST:PORT` (a host name, an IPv4 address, or an IPv6 address in brackets, and a
/// port 1..65535) without resolving it.
pub fn check_host_port(s: &str) -> Result<(), String> {
    if s.parse::<std::net::SocketAddr>().is_ok_and(|a| a.port() != 0) {
        return Ok(());
    }
    let Some((host, port)) = s.rsplit_once(':') else {
        return Err(format!("{s:?} is not HOST:PORT"));
    };
    match port.parse::<u16>() {
        Ok(p) if p != 0 => {}
        _ => return Err(format!("{s:?}: port {port:?} is not 1..65535")),
    }
    let name_ok = !host.is_empty()
        && host.len() <= 253
        && host.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'.');
    if !name_ok {
        return Err(format!("{s:?}: {host:?} is not a host name or address (IPv6 in [ ])"));
    }
    Ok(())
}

impl Default for KlvOutput {
    fn default() -> Self {
        KlvOutput {
            mission_id: "podd".into(),
            platform_designation: "podd pod".into(),
            image_source_sensor: "EO".into(),
            classifying_country: "USA".into(),
            country_coding_method: 14,
            udp: None,
            file: None,
            transport: KlvTransport::Klv,
            multicast_ttl: 1,
            include_degraded: false,
            st1107: false,
            vmti: false,
        }
    }
}

impl Default for Outputs {
    fn default() -> Self {
        Outputs {
            unix_socket: Some(PathBuf::from("/run/podd/podd.sock")),
            tcp_addr: IpAddr::from([127, 0, 0, 1]),
            tcp_port: DEFAULT_TCP_PORT,
            client_queue: 1024,
            max_clients: 256,
            locate_rate_hz: 20.0,
            locate_burst: 40,
            chrony_sock: None,
            tpv_rate_hz: 10.0,
            klv: KlvOutput::default(),
        }
    }
}

/// On-disk recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Recording {
    /// Whether to record at all.
    pub enabled: bool,
    /// Directory for recordings.
    pub dir: PathBuf,
    /// Start a new file after this many bytes.
    pub rotate_bytes: u64,
    /// Start a new file after this many seconds.
    pub rotate_s: u64,
    /// Delete the oldest recordings (whole, never the one being written) while the folder
    /// holds more than this many bytes of them (0 = no limit).
    pub keep_bytes: u64,
    /// Delete recordings last written longer ago than this, s (0 = no limit).
    pub keep_age_s: u64,
    /// Removed: it counted files, so reloads (each starts a recording) pruned real data.
    /// Refused with a pointer to `keep_bytes` / `keep_age_s`.
    #[serde(skip_serializing)]
    pub keep_files: Option<u32>,
}

impl Default for Recording {
    fn default() -> Self {
        Recording {
            enabled: true,
            dir: PathBuf::from("/var/lib/podd/recordings"),
            rotate_bytes: 1 << 30,
            rotate_s: 3600,
            keep_bytes: 0,
            keep_age_s: 0,
            keep_files: None,
        }
    }
}

impl Config {
    /// The fusion engine configuration this file describes.
    pub fn engine_config(&self) -> EngineConfig {
        EngineConfig {
            chain: self.geometry.clone(),
            host_pps: self.clock.host_pps,
            envelope: self.clock.envelope,
            trigger_pps: self.clock.trigger_pps,
            trigger_pps_reports: self.clock.trigger_pps_reports,
            trigger_exposure_reports: self.clock.trigger_exposure_reports,
            sync_grid: self.clock.sync_grid,
            options: self.engine.clone(),
        }
    }

    /// Semantic checks the schema cannot express. Returns the key path and what is wrong.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let baud = |key: &str, b: u32| {
            if STANDARD_BAUDS.contains(&b) {
                Ok(())
            } else {
                Err((
                    key.to_string(),
                    format!("{b} is not a standard baud rate {STANDARD_BAUDS:?}"),
                ))
            }
        };
        baud("devices.pos.baud", self.devices.pos.baud)?;
        if let Some(t) = &self.devices.pos.error_correlation_time_s
            && (!(t.len() == 1 || t.len() == 6) || t.iter().any(|x| !x.is_finite() || *x < 0.0))
        {
            return Err((
                "devices.pos.error_correlation_time_s".into(),
                format!("{t:?}: give one value or six, each ≥ 0 s"),
            ));
        }
        if let Some(g) = &self.devices.gnss {
            baud("devices.gnss.baud", g.baud)?;
        }
        if let Some(c) = &self.devices.can {
            match c.transport {
                CanTransport::Socketcan if c.iface.is_none() => {
                    return Err((
                        "devices.can.iface".into(),
                        "required with transport = \"socketcan\"".into(),
                    ));
                }
                CanTransport::Datagram if c.path.is_none() => {
                    return Err((
                        "devices.can.path".into(),
                        "required with transport = \"datagram\"".into(),
                    ));
                }
                _ => {}
            }
            c.profile.validate().map_err(|e| (profile_key(&c.profile, &e), e.to_string()))?;
        }
        if let Some(c) = &self.devices.camera {
            c.check()?;
            if self.lens.is_none() {
                return Err((
                    "devices.camera".into(),
                    "a zoom camera needs its lens table ([[lens.node]] here or the calibration \
                     file's [lens]) to use the zoom it reads"
                        .into(),
                ));
            }
        }
        if let Some((field, _)) = self.camera.sigma.invalid() {
            let key = field.split_whitespace().next().unwrap_or(field);
            return Err((
                format!("camera.sigma.{key}"),
                format!("camera config: {field} σ must be finite and ≥ 0"),
            ));
        }
        CameraModel::from_config(&self.camera)
            .map_err(|e| (camera_key(&self.camera, &e), e.to_string()))?;
        if let Some(lens) = &self.lens
            && let Err(e) = lens.zoom_lens(self.camera.image_width_px, self.camera.image_height_px)
        {
            let key = match &e {
                georef::zoom::ZoomLensError::Unsorted { index, .. }
                | georef::zoom::ZoomLensError::FocusUnsorted { index, .. }
                | georef::zoom::ZoomLensError::NotMonotone { index, .. }
                | georef::zoom::ZoomLensError::Invalid { index, .. } => {
                    format!("lens.node.{index}")
                }
                _ => "lens.node".to_string(),
            };
            return Err((key, e.to_string()));
        }
        georef::chain::KinematicChain::from_config(&self.geometry)
            .map_err(|e| (geometry_key(&self.geometry, &e), e.to_string()))?;
        let range = |prefix: &str, r: Result<(), podd_core::clock::RangeError>| {
            r.map_err(|e| {
                let e = e.within(prefix);
                (e.key, e.message)
            })
        };
        range("engine", self.engine.check())?;
        range("clock.host_pps", self.clock.host_pps.check())?;
        range("clock.envelope", self.clock.envelope.check())?;
        range("clock.trigger_pps", self.clock.trigger_pps.check())?;
        if let Some(r) = &self.clock.trigger_pps_reports {
            range("clock.trigger_pps_reports", r.check())?;
        }
        if let Some(r) = &self.clock.trigger_exposure_reports {
            range("clock.trigger_exposure_reports", r.check())?;
        }
        if let Some(g) = &self.clock.sync_grid {
            range("clock.sync_grid", g.check())?;
        }
        if let Some((key, why)) = self.track.invalid() {
            return Err((format!("track.{key}"), why.to_string()));
        }
        let rec = &self.recording;
        // Each file is a whole MCAP (header, schemas, summary): smaller than 1 MiB would rotate
        // several times a second.
        if rec.rotate_bytes < 1 << 20 {
            return Err((
                "recording.rotate_bytes".into(),
                format!("{} is below 1 MiB (1048576)", rec.rotate_bytes),
            ));
        }
        if rec.rotate_s == 0 {
            return Err(("recording.rotate_s".into(), "must be ≥ 1 s".into()));
        }
        if rec.keep_files.is_some() {
            return Err((
                "recording.keep_files".into(),
                "is no longer read: it counted files, and every reload starts a new recording, \
                 so reloads pruned real recordings away; give recording.keep_bytes (bytes on \
                 disk) or recording.keep_age_s (seconds) instead"
                    .into(),
            ));
        }
        // Below a few files' worth the folder would be pruned to the running recording alone.
        if rec.keep_bytes != 0 && rec.keep_bytes < rec.rotate_bytes {
            return Err((
                "recording.keep_bytes".into(),
                format!(
                    "{} is below one file (recording.rotate_bytes = {}); 0 keeps everything",
                    rec.keep_bytes, rec.rotate_bytes
                ),
            ));
        }
        if !(1..=1_000_000).contains(&self.outputs.client_queue) {
            return Err((
                "outputs.client_queue".into(),
                format!("{} is outside 1 … 1000000", self.outputs.client_queue),
            ));
        }
        if !(1..=100_000).contains(&self.outputs.max_clients) {
            return Err((
                "outputs.max_clients".into(),
                format!("{} is outside 1 … 100000", self.outputs.max_clients),
            ));
        }
        let r = self.outputs.locate_rate_hz;
        if !(r.is_finite() && (0.01..=1000.0).contains(&r)) {
            return Err(("outputs.locate_rate_hz".into(), format!("{r} is outside 0.01 … 1000")));
        }
        if !(1..=10_000).contains(&self.outputs.locate_burst) {
            return Err((
                "outputs.locate_burst".into(),
                format!("{} is outside 1 … 10000", self.outputs.locate_burst),
            ));
        }
        if !(self.outputs.tpv_rate_hz.is_finite() && self.outputs.tpv_rate_hz >= 0.0) {
            return Err(("outputs.tpv_rate_hz".into(), "must be a number ≥ 0".into()));
        }
        let k = &self.outputs.klv;
        for (key, v) in [
            ("outputs.klv.mission_id", &k.mission_id),
            ("outputs.klv.platform_designation", &k.platform_designation),
            ("outputs.klv.image_source_sensor", &k.image_source_sensor),
            ("outputs.klv.classifying_country", &k.classifying_country),
        ] {
            // ST 0601 strings are ISO 646 (ASCII), 1..127 bytes.
            if v.is_empty() || v.len() > 127 || !v.bytes().all(|b| (0x20..0x7f).contains(&b)) {
                return Err((
                    key.into(),
                    format!("{v:?} must be 1..127 printable ASCII characters"),
                ));
            }
        }
        if let Some(u) = &k.udp {
            check_host_port(u).map_err(|e| ("outputs.klv.udp".to_string(), e))?;
        }
        if !(1..=255).contains(&k.multicast_ttl) {
            return Err(("outputs.klv.multicast_ttl".into(), "must be 1..255".into()));
        }
        if let Some(f) = &k.file
            && f.as_os_str().is_empty()
        {
            return Err(("outputs.klv.file".into(), "must be a path".into()));
        }
        let t = &self.target;
        for (key, v) in [
            ("target.height_m", t.height_m),
            ("target.height_sigma_m", t.height_sigma_m),
            ("target.pixel_sigma_px", t.pixel_sigma_px),
            ("target.tide_m", t.tide_m),
            ("target.tide_sigma_m", t.tide_sigma_m),
            ("target.geoid_sigma_m", t.geoid_sigma_m),
            ("target.dem_sigma_m", t.dem_sigma_m),
        ] {
            if !v.is_finite() {
                return Err((key.into(), format!("{v} is not finite")));
            }
        }
        for (key, v) in [
            ("target.height_sigma_m", t.height_sigma_m),
            ("target.pixel_sigma_px", t.pixel_sigma_px),
        ] {
            if v < 0.0 {
                return Err((key.into(), format!("{v}: σ values must be ≥ 0")));
            }
        }
        for (key, v) in [
            ("target.tide_sigma_m", t.tide_sigma_m),
            ("target.geoid_sigma_m", t.geoid_sigma_m),
            ("target.dem_sigma_m", t.dem_sigma_m),
        ] {
            if v < 0.0 {
                return Err((key.into(), format!("{v} is not a σ (must be ≥ 0)")));
            }
        }
        if let Some(g) = &t.geoid_grid
            && !g.is_absolute()
        {
            return Err((
                "target.geoid_grid".into(),
                format!("{}: give an absolute path", g.display()),
            ));
        }
        if t.surface == georef::surface::SurfaceKind::SeaLevel && t.geoid_grid.is_none() {
            return Err((
                "target.surface".into(),
                format!("target.geoid_grid is {}", SurfaceLoadError::NoGrid),
            ));
        }
        if let Some(g) = &t.dem
            && !g.is_absolute()
        {
            return Err(("target.dem".into(), format!("{}: give an absolute path", g.display())));
        }
        if t.surface == georef::surface::SurfaceKind::Terrain {
            if t.dem.is_none() {
                return Err((
                    "target.surface".into(),
                    format!("target.dem is {}", SurfaceLoadError::NoDem),
                ));
            }
            if t.dem_vertical == podd_core::locate::DemVerticalKind::Geoid && t.geoid_grid.is_none()
            {
                return Err((
                    "target.dem_vertical".into(),
                    format!("target.geoid_grid is {}", SurfaceLoadError::NoDemGeoid),
                ));
            }
        }
        if t.keep_exposures == 0 {
            return Err(("target.keep_exposures".into(), "must be ≥ 1".into()));
        }
        if let Some(c) = &self.devices.can
            && c.sync_period_ns != 0
            && !(100_000..=10_000_000_000).contains(&c.sync_period_ns)
        {
            return Err((
                "devices.can.sync_period_ns".into(),
                format!("{} is outside 100 µs … 10 s (0 = no SYNC from podd)", c.sync_period_ns),
            ));
        }
        if self.clock.sync_grid.is_some()
            && self.devices.can.as_ref().is_some_and(|c| c.sync_period_ns != 0)
        {
            return Err((
                "clock.sync_grid".into(),
                "podd produces SYNC (devices.can.sync_period_ns): its SYNCs follow the \
                 host's timer, not a GPS grid"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// A configuration problem, located in the file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: {message}")]
    Io {
        /// File path.
        path: String,
        /// OS error text.
        message: String,
    },
    /// The file is not valid TOML or does not fit the schema, or a value is unacceptable.
    #[error("{file}:{line}:{column}: {key}: {message}")]
    Invalid {
        /// File name as given (or `<string>`).
        file: String,
        /// Dotted key path (`devices.pos.baud`; `<root>` for the top level).
        key: String,
        /// 1-based line.
        line: usize,
        /// 1-based column (characters).
        column: usize,
        /// What is wrong.
        message: String,
    },
}

/// The `[camera]` key a camera model refusal is about (the model names its own fields: a
/// focal length in px comes from `focal_length_mm` over `pixel_pitch_um`, the principal point
/// from the image centre plus `principal_point_offset_px`).
fn camera_key(c: &CameraConfig, e: &georef::camera::CameraError) -> String {
    use georef::camera::CameraError as E;
    let key = match e {
        E::FocalLengthAmbiguous => "focal_length_mm",
        E::Invalid { field: "pixel_pitch_um", .. } => "pixel_pitch_um",
        E::Invalid { field: "focal_length_px", .. } => match c.focal_length_mm {
            // A sound focal length over a pitch too small for it.
            Some(mm) if mm.is_finite() && mm > 0.0 => "pixel_pitch_um",
            Some(_) => "focal_length_mm",
            None => "focal_length_px",
        },
        E::Invalid { field: "cx_px" | "cy_px", .. } => "principal_point_offset_px",
        E::Invalid { field: "image size", .. } if c.image_width_px == 0 => "image_width_px",
        E::Invalid { field: "image size", .. } => "image_height_px",
        E::Invalid { field: f @ ("k1" | "k2" | "k3" | "p1" | "p2"), .. } => {
            return format!("camera.distortion.{f}");
        }
        _ => return "camera".into(),
    };
    format!("camera.{key}")
}

/// The `[geometry]` key a kinematic-chain refusal is about.
fn geometry_key(g: &ChainConfig, e: &georef::chain::ChainError) -> String {
    match e {
        georef::chain::ChainError::NotFinite { field: "gimbal" } => {
            if g.gimbal.azimuth_zero_offset_deg.is_finite() {
                "geometry.gimbal.elevation_zero_offset_deg".into()
            } else {
                "geometry.gimbal.azimuth_zero_offset_deg".into()
            }
        }
        georef::chain::ChainError::NotFinite { field } => format!("geometry.{field}"),
        _ => "geometry".into(),
    }
}

/// The `[devices.can.profile]` key a profile refusal is about.
fn profile_key(p: &GimbalCanProfile, e: &protocols::canopen::profile::ProfileError) -> String {
    use protocols::canopen::encoder::EncoderConfigError as C;
    use protocols::canopen::profile::ProfileError as P;
    let (axis, error) = match e {
        P::Axis { axis, error } => (axis, error),
        P::TriggerNode(_) => return "devices.can.profile.trigger_node".into(),
        // The trigger board's node, or else the elevation encoder's, repeats another.
        P::DuplicateNode(n) if p.trigger_board && p.trigger_node == *n => {
            return "devices.can.profile.trigger_node".into();
        }
        P::DuplicateNode(_) => return "devices.can.profile.elevation.node".into(),
    };
    let axis = match axis {
        protocols::canopen::profile::Axis::Azimuth => "azimuth",
        protocols::canopen::profile::Axis::Elevation => "elevation",
    };
    let key = match error {
        C::Node(_) => "node",
        C::Tpdo(_) => "tpdo",
        C::Placement { .. } => "offset_bytes",
        C::Resolution => "steps_per_turn",
        C::ZeroOffset => "zero_offset_rad",
    };
    format!("devices.can.profile.{axis}.{key}")
}

/// Reads and validates a configuration file, and the files it names ([`parse_checked`]).
pub fn load(path: &Path) -> Result<Config, ConfigError> {
    let text = read_text(path)?;
    parse_checked(&text, &path.display().to_string())
}

/// Most bytes a configuration file may have: the annotated example is ~15 KB, and
/// `--config /dev/zero` must not read until memory runs out.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// A configuration file's text: at most [`MAX_CONFIG_BYTES`], UTF-8.
pub fn read_text(path: &Path) -> Result<String, ConfigError> {
    use std::io::Read;
    let io = |message: String| ConfigError::Io { path: path.display().to_string(), message };
    let f = std::fs::File::open(path).map_err(|e| io(e.to_string()))?;
    let mut bytes = Vec::new();
    f.take(MAX_CONFIG_BYTES + 1).read_to_end(&mut bytes).map_err(|e| io(e.to_string()))?;
    if bytes.len() as u64 > MAX_CONFIG_BYTES {
        return Err(io(format!("larger than {MAX_CONFIG_BYTES} bytes: not a configuration file")));
    }
    String::from_utf8(bytes).map_err(|e| io(format!("not UTF-8: {e}")))
}

/// [`parse`], then reads the files the configuration names for the daemon — the `[target]`
/// geoid grid — and reports a problem with one located at its key. [`parse`] alone does not
/// read them, so a recording's configuration can be read where the grid is absent (only
/// re-answering its `?LOCATE`s needs it).
pub fn parse_checked(text: &str, file: &str) -> Result<Config, ConfigError> {
    let config = parse(text, file)?;
    if let Some(p) = &config.outputs.unix_socket
        && let Err(message) = check_unix_socket_path(p)
    {
        return Err(invalid_at(text, file, "outputs.unix_socket", message));
    }
    if let Err(e) = target_surface(&config.target) {
        let t = &config.target;
        let key = match &e {
            SurfaceLoadError::Io { path, .. } | SurfaceLoadError::Grid { path, .. }
                if t.dem.as_deref().is_some_and(|d| d.display().to_string() == *path) =>
            {
                "target.dem"
            }
            SurfaceLoadError::Terrain { .. } => "target.dem",
            _ if t.geoid_grid.is_some() => "target.geoid_grid",
            _ => "target.surface",
        };
        return Err(invalid_at(text, file, key, e.to_string()));
    }
    Ok(config)
}

/// [`ConfigError::Invalid`] for `key` of `text` (from `file`), at the key's line and column
/// (1:1 when the key is not written in the text).
fn invalid_at(text: &str, file: &str, key: &str, message: String) -> ConfigError {
    let span = DeTable::parse(text).ok().and_then(|t| span_of(t.get_ref(), key));
    let (line, column) = span.map_or((1, 1), |s| line_col(text, s.start));
    ConfigError::Invalid { file: file.to_string(), key: key.into(), line, column, message }
}

/// The server binds `outputs.unix_socket` after removing a stale socket there; anything else
/// at that path (a regular file, a folder) would make the bind fail, and is never removed.
fn check_unix_socket_path(p: &Path) -> Result<(), String> {
    use std::os::unix::fs::FileTypeExt;
    match std::fs::symlink_metadata(p) {
        Ok(m) if !m.file_type().is_socket() => {
            Err(format!("{} exists and is not a socket (it is never removed)", p.display()))
        }
        _ => Ok(()),
    }
}

/// Parses and validates configuration text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<Config, ConfigError> {
    let located = |key: String, span: Option<Range<usize>>, message: String| {
        let (line, column) = span.map_or((1, 1), |s| line_col(text, s.start));
        ConfigError::Invalid { file: file.to_string(), key, line, column, message }
    };
    let config: Config = match toml::from_str(text) {
        Ok(c) => c,
        Err(e) => {
            let tree = DeTable::parse(text).ok();
            let message = e.message().trim().to_string();
            let span = e.span();
            let mut key = match (&tree, &span) {
                (Some(t), Some(s)) => key_at(t.get_ref(), s),
                // Not even TOML: name the key from the text around the error.
                (None, Some(s)) => key_from_text(text, s.start),
                _ => Vec::new(),
            };
            if let Some(field) = backticked(&message, "missing field `") {
                key.push(field);
            }
            return Err(located(dotted(&key), span, message));
        }
    };
    let mut config = config;
    let base = Path::new(file).parent().unwrap_or(Path::new(""));
    if let Err(e) = apply_calibration_file(&mut config, base) {
        let span = DeTable::parse(text).ok().and_then(|t| span_of(t.get_ref(), "calibration"));
        return Err(located("calibration".into(), span, e.to_string()));
    }
    if let Err((key, message)) = config.validate() {
        let span = DeTable::parse(text).ok().and_then(|t| span_of(t.get_ref(), &key));
        return Err(located(key, span, message));
    }
    Ok(config)
}

impl Config {
    /// This configuration as a self-contained TOML document: the `calibration` file already
    /// applied (its key dropped), every default written out. A recording stores it, so that a
    /// replay needs nothing but the recording; [`parse`] of it gives back an equal `Config`.
    pub fn to_effective_toml(&self) -> Result<String, toml::ser::Error> {
        let mut c = self.clone();
        c.calibration = None;
        toml::to_string(&c)
    }
}

/// Why the `calibration` file could not be applied.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationFileError {
    /// It could not be read.
    #[error("{}: {error}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        error: std::io::Error,
    },
    /// It is not a valid calibration file (calib's own validation, naming the key).
    #[error("{}: {error}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What calib found.
        error: calib::CalibError,
    },
}

/// Applies the `calibration` key: reads the file (a relative path is taken from `base`, the
/// configuration file's folder) and replaces the geometry, the camera and the mounting and
/// interior σ by the calibrated ones. No key: nothing changes.
pub fn apply_calibration_file(
    config: &mut Config,
    base: &Path,
) -> Result<(), CalibrationFileError> {
    let Some(rel) = &config.calibration else { return Ok(()) };
    let path = base.join(rel);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| CalibrationFileError::Read { path: path.clone(), error: e })?;
    let cal = calib::output::CalibrationFile::from_toml(&text)
        .map_err(|e| CalibrationFileError::Invalid { path: path.clone(), error: e })?;
    config.geometry = cal.chain;
    config.camera = cal.camera;
    config.camera.sigma = cal.sigma.interior();
    config.engine.boresight_sigma_deg = cal.sigma.boresight_rpy_deg;
    config.engine.lever_arm_sigma_m = cal.sigma.lever_arm_m;
    config.engine.zero_offset_sigma_deg = cal.sigma.zero_offset_deg;
    config.engine.mounting_correlation = cal.sigma.mounting_correlation;
    if cal.lens.is_some() {
        config.lens = cal.lens;
    }
    Ok(())
}

/// 1-based line and column (in characters) of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// For syntax errors: the last `[table]` header above `offset` plus the key before `=` on the
/// error's line, as far as they can be read.
fn key_from_text(text: &str, offset: usize) -> Vec<String> {
    let (line_no, _) = line_col(text, offset);
    let lines: Vec<&str> = text.lines().collect();
    let mut key: Vec<String> = lines[..line_no.saturating_sub(1).min(lines.len())]
        .iter()
        .rev()
        .map(|l| l.trim())
        .find(|l| l.starts_with('['))
        .map(|h| {
            h.trim_matches(|c| c == '[' || c == ']')
                .split('.')
                .map(|p| p.trim().to_string())
                .collect()
        })
        .unwrap_or_default();
    if let Some(line) = lines.get(line_no.saturating_sub(1))
        && let Some((k, _)) = line.split_once('=')
    {
        let k = k.trim();
        if !k.is_empty() && !k.starts_with('[') && !k.starts_with('#') {
            key.extend(k.split('.').map(|p| p.trim().to_string()));
        }
    }
    key
}

fn dotted(key: &[String]) -> String {
    if key.is_empty() { "<root>".to_string() } else { key.join(".") }
}

fn backticked(message: &str, prefix: &str) -> Option<String> {
    let rest = &message[message.find(prefix)? + prefix.len()..];
    Some(rest[..rest.find('`')?].to_string())
}

/// The key path of the smallest key or value span that contains `span`. Tables from
/// `[header]` lines span only their header, so every entry of the tree is considered.
fn key_at(table: &DeTable<'_>, span: &Range<usize>) -> Vec<String> {
    fn walk(
        table: &DeTable<'_>,
        prefix: &mut Vec<String>,
        span: &Range<usize>,
        best: &mut Option<(usize, Vec<String>)>,
    ) {
        fn consider(
            r: Range<usize>,
            path: &[String],
            span: &Range<usize>,
            best: &mut Option<(usize, Vec<String>)>,
        ) {
            let contains = r.start <= span.start && span.end <= r.end.max(r.start + 1);
            let len = r.end - r.start;
            if contains
                && best
                    .as_ref()
                    .is_none_or(|(l, p)| len < *l || (len == *l && path.len() > p.len()))
            {
                *best = Some((len, path.to_vec()));
            }
        }
        for (k, v) in table.iter() {
            prefix.push(k.get_ref().to_string());
            consider(k.span(), prefix, span, best);
            consider(v.span(), prefix, span, best);
            match v.get_ref() {
                DeValue::Table(t) => walk(t, prefix, span, best),
                DeValue::Array(a) => {
                    for (i, item) in a.iter().enumerate() {
                        prefix.push(i.to_string());
                        consider(item.span(), prefix, span, best);
                        if let DeValue::Table(t) = item.get_ref() {
                            walk(t, prefix, span, best);
                        }
                        prefix.pop();
                    }
                }
                _ => {}
            }
            prefix.pop();
        }
    }
    let mut best = None;
    walk(table, &mut Vec::new(), span, &mut best);
    best.map(|(_, p)| p).unwrap_or_default()
}

/// The span of the value at a dotted key path (the deepest existing prefix).
fn span_of(table: &DeTable<'_>, key: &str) -> Option<Range<usize>> {
    let mut current = table;
    let mut best = None;
    let mut parts = key.split('.');
    while let Some(part) = parts.next() {
        let Some((_, v)) = current.iter().find(|(k, _)| k.get_ref() == part) else { break };
        best = Some(v.span());
        match v.get_ref() {
            DeValue::Table(t) => current = t,
            // `key.N`: the N-th table of an array of tables (`[[lens.node]]`).
            DeValue::Array(a) => {
                let Some(index) = parts.next().and_then(|i| i.parse::<usize>().ok()) else {
                    break;
                };
                let Some(item) = a.get(index) else { break };
                best = Some(item.span());
                match item.get_ref() {
                    DeValue::Table(t) => current = t,
                    _ => break,
                }
            }
            _ => break,
        }
    }
    best
}

/// A device of the configuration: the one identity the device set, HEALTH's counters and
/// [`diff`] key by. Its [`Display`](std::fmt::Display) is the name logs, `HEALTH` and `--check`
/// show (`pos`, `gnss`, `can`, `pps:/dev/pps0`, `gpio:/dev/gpiochip0:17`); nothing parses it
/// back.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DeviceId {
    /// `devices.pos`.
    Pos,
    /// `devices.gnss`.
    Gnss,
    /// `devices.can`.
    Can,
    /// `devices.pps`, by path.
    Pps(PathBuf),
    /// `devices.gpio`, by chip and line.
    Gpio(PathBuf, u32),
    /// `devices.camera`.
    Camera,
}

impl std::fmt::Display for DeviceId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DeviceId::Pos => f.write_str("pos"),
            DeviceId::Gnss => f.write_str("gnss"),
            DeviceId::Can => f.write_str("can"),
            DeviceId::Pps(p) => write!(f, "pps:{}", p.display()),
            DeviceId::Gpio(c, l) => write!(f, "gpio:{}:{l}", c.display()),
            DeviceId::Camera => f.write_str("camera"),
        }
    }
}

/// What changed between two configurations (SIGHUP).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ConfigDiff {
    /// Devices to close and reopen (added, removed or with different settings).
    pub devices: Vec<DeviceId>,
    /// Geometry, camera, clock or engine options changed: rebuild the fusion engine.
    pub engine: bool,
    /// Client socket or chrony settings changed: rebind them.
    pub outputs: bool,
    /// Recording settings changed: close the current file and reopen.
    pub recording: bool,
}

impl ConfigDiff {
    /// Whether nothing changed.
    pub fn is_empty(&self) -> bool {
        self.devices.is_empty() && !self.engine && !self.outputs && !self.recording
    }
}

/// Which parts of the running configuration `new` changes.
pub fn diff(old: &Config, new: &Config) -> ConfigDiff {
    let (o, n) = (&old.devices, &new.devices);
    let mut devices = Vec::new();
    if o.pos != n.pos {
        devices.push(DeviceId::Pos);
    }
    if o.gnss != n.gnss {
        devices.push(DeviceId::Gnss);
    }
    if o.can != n.can {
        devices.push(DeviceId::Can);
    }
    let mut pps: Vec<DeviceId> = Vec::new();
    for p in o.pps.iter().chain(&n.pps) {
        let (a, b) =
            (o.pps.iter().find(|x| x.path == p.path), n.pps.iter().find(|x| x.path == p.path));
        let id = DeviceId::Pps(p.path.clone());
        if a != b && !pps.contains(&id) {
            pps.push(id);
        }
    }
    devices.extend(pps);
    let mut gpio: Vec<DeviceId> = Vec::new();
    for g in o.gpio.iter().chain(&n.gpio) {
        let same = |x: &&GpioInput| x.chip == g.chip && x.line == g.line;
        let (a, b) = (o.gpio.iter().find(same), n.gpio.iter().find(same));
        let id = DeviceId::Gpio(g.chip.clone(), g.line);
        if a != b && !gpio.contains(&id) {
            gpio.push(id);
        }
    }
    devices.extend(gpio);
    if o.camera != n.camera {
        devices.push(DeviceId::Camera);
    }
    ConfigDiff {
        devices,
        engine: old.geometry != new.geometry
            || old.target != new.target
            || old.camera != new.camera
            || old.lens != new.lens
            // The VISCA link times the zoom samples: a pipeline (and recording) of its own.
            || o.camera.as_ref().map(CameraDevice::link) != n.camera.as_ref().map(CameraDevice::link)
            || old.clock != new.clock
            || old.engine != new.engine,
        outputs: old.outputs != new.outputs,
        // The recording's `/klv` (and `/track`, which the VMTI of `/klv` is made of) replays
        // from the recording's configuration: packets made differently, or another tracker,
        // belong in a new recording.
        recording: old.recording != new.recording
            || !old.outputs.klv.same_packets(&new.outputs.klv)
            || old.track != new.track,
    }
}

/// SIGHUP: re-reads `path` and reports what differs from `current`. On error the caller keeps
/// running `current` and logs the error (which names the key and line).
pub fn reload(path: &Path, current: &Config) -> Result<(Config, ConfigDiff), ConfigError> {
    let new = load(path)?;
    let d = diff(current, &new);
    Ok((new, d))
}

impl Config {
    /// One line for `podd --check` and the startup log: what will be opened and served.
    pub fn summary(&self) -> String {
        let d = &self.devices;
        let mut parts = vec![format!(
            "pos {} {} {}",
            d.pos.path.display(),
            d.pos.baud,
            String::from(d.pos.framing)
        )];
        if let Some(g) = &d.gnss {
            parts.push(format!("gnss {} {}", g.path.display(), g.baud));
        }
        if let Some(c) = &d.can {
            let at = match c.transport {
                CanTransport::Socketcan => c.iface.clone().unwrap_or_default(),
                CanTransport::Datagram => {
                    c.path.as_ref().map(|p| p.display().to_string()).unwrap_or_default()
                }
            };
            parts.push(format!("can {:?} {at}", c.transport).to_lowercase());
        }
        if let Some(c) = &d.camera {
            parts.push(format!("camera {} (VISCA, {} Hz)", c.at(), c.poll_hz));
        }
        parts.push(format!("{} pps, {} gpio", d.pps.len(), d.gpio.len()));
        let o = &self.outputs;
        if o.tcp_port != 0 {
            parts.push(format!("tcp {}:{}", o.tcp_addr, o.tcp_port));
        }
        if let Some(u) = &o.unix_socket {
            parts.push(format!("unix {}", u.display()));
        }
        if let Some(c) = &o.chrony_sock {
            parts.push(format!("chrony {}", c.display()));
        }
        if self.recording.enabled {
            parts.push(format!("recording {}", self.recording.dir.display()));
        }
        parts.join("; ")
    }
}

/// A device the configuration names, for `podd --check`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfiguredDevice {
    /// The key that names it, e.g. `devices.pos.path`, `devices.pps[0].path`.
    pub key: String,
    /// What it is.
    pub kind: DeviceKind,
    /// Path, interface name or bus folder.
    pub at: String,
}

/// What kind of thing a [`ConfiguredDevice`] is (what must exist for it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceKind {
    /// A serial port or pty: a character device.
    Serial,
    /// A SocketCAN interface: `/sys/class/net/IFACE`.
    SocketCan,
    /// A datagram CAN bus: a folder (podd creates it when absent).
    DatagramBus,
    /// A kernel PPS device: a character device.
    Pps,
    /// A GPIO chip: a character device.
    GpioChip,
    /// A UDP peer (VISCA over IP): resolvable as `HOST:PORT` (nothing to look at).
    Udp,
}

impl Config {
    /// Every device the configuration names.
    pub fn configured_devices(&self) -> Vec<ConfiguredDevice> {
        let d = &self.devices;
        let dev = |key: String, kind, at: &Path| ConfiguredDevice {
            key,
            kind,
            at: at.display().to_string(),
        };
        let mut v = vec![dev("devices.pos.path".into(), DeviceKind::Serial, &d.pos.path)];
        if let Some(g) = &d.gnss {
            v.push(dev("devices.gnss.path".into(), DeviceKind::Serial, &g.path));
        }
        if let Some(c) = &d.can {
            match c.transport {
                CanTransport::Socketcan => v.push(ConfiguredDevice {
                    key: "devices.can.iface".into(),
                    kind: DeviceKind::SocketCan,
                    at: c.iface.clone().unwrap_or_default(),
                }),
                CanTransport::Datagram => v.push(dev(
                    "devices.can.path".into(),
                    DeviceKind::DatagramBus,
                    c.path.as_deref().unwrap_or(Path::new("")),
                )),
            }
        }
        for (i, p) in d.pps.iter().enumerate() {
            v.push(dev(format!("devices.pps[{i}].path"), DeviceKind::Pps, &p.path));
        }
        for (i, g) in d.gpio.iter().enumerate() {
            v.push(dev(format!("devices.gpio[{i}].chip"), DeviceKind::GpioChip, &g.chip));
        }
        if let Some(c) = &d.camera {
            match (&c.path, &c.udp) {
                (Some(p), _) => v.push(dev("devices.camera.path".into(), DeviceKind::Serial, p)),
                (None, Some(u)) => v.push(ConfiguredDevice {
                    key: "devices.camera.udp".into(),
                    kind: DeviceKind::Udp,
                    at: u.clone(),
                }),
                (None, None) => {}
            }
        }
        v
    }
}

impl ConfiguredDevice {
    /// Why the device is not there (`None`: it exists and is of the right kind). Looks only
    /// (stat, no open).
    pub fn missing(&self) -> Option<String> {
        use std::os::unix::fs::FileTypeExt;
        let char_device = |p: &str| match std::fs::metadata(p) {
            Ok(m) if m.file_type().is_char_device() => None,
            Ok(_) => Some("exists but is not a character device".to_string()),
            Err(e) => Some(e.to_string()),
        };
        match self.kind {
            DeviceKind::Serial | DeviceKind::Pps | DeviceKind::GpioChip => char_device(&self.at),
            DeviceKind::SocketCan => {
                let sys = Path::new("/sys/class/net").join(&self.at);
                (self.at.is_empty() || self.at.contains('/') || !sys.exists())
                    .then(|| format!("no network interface {} ({} absent)", self.at, sys.display()))
            }
            DeviceKind::Udp => {
                use std::net::ToSocketAddrs;
                match self.at.to_socket_addrs().map(|mut a| a.next()) {
                    Ok(Some(_)) => None,
                    Ok(None) => Some(format!("{} resolves to no address", self.at)),
                    Err(e) => Some(e.to_string()),
                }
            }
            // podd creates an absent bus folder (and waits for peers on it).
            DeviceKind::DatagramBus => match std::fs::metadata(&self.at) {
                Ok(m) if !m.is_dir() => Some("exists but is not a bus folder".to_string()),
                _ => None,
            },
        }
    }
}
