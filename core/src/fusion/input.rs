//! What the fusion engine is fed: the [`Input`] enum and the sample types it carries.

use serde::{Deserialize, Serialize};

use super::series::Timed;
use crate::clock::{BoardNs, GpsNs, HostNs};

/// One POS navigation solution (INSPVA/INSPVAS/INSPVAX/MARKxPVA), on GPS time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PosSample {
    /// GPS time of the solution.
    pub gps_ns: GpsNs,
    /// Geodetic latitude, rad.
    pub lat_rad: f64,
    /// Longitude, rad.
    pub lon_rad: f64,
    /// Ellipsoidal height, m.
    pub height_m: f64,
    /// Velocity north, east, down, m/s.
    pub vel_ned_mps: [f64; 3],
    /// NovAtel roll, rad.
    pub roll_rad: f64,
    /// NovAtel pitch, rad.
    pub pitch_rad: f64,
    /// NovAtel azimuth, rad.
    pub azimuth_rad: f64,
    /// Whether the INS status is a usable solution (INS_SOLUTION_GOOD or better).
    pub status_ok: bool,
}

impl Timed for PosSample {
    fn gps_ns(&self) -> i64 {
        self.gps_ns.ns()
    }
}

/// POS standard deviations (INSSTDEV), on GPS time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PosSigma {
    /// GPS time, ns.
    pub gps_ns: GpsNs,
    /// Position σ north, east, down, m.
    pub position_ned_m: [f64; 3],
    /// Roll, pitch, azimuth σ, rad.
    pub attitude_rad: [f64; 3],
}

/// A gimbal axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    /// Axis 1, azimuth.
    Azimuth,
    /// Axis 2, elevation.
    Elevation,
}

/// A gimbal encoder angle on GPS time, as the engine keeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct AngleSample {
    /// Host time of the sample (its SYNC instant on the wire), ns: kept to re-time it when the
    /// host clock improves.
    pub(super) host_ns: i64,
    pub(super) gps_ns: i64,
    pub(super) angle_rad: f64,
    pub(super) sigma_t_ns: f64,
}

impl Timed for AngleSample {
    fn gps_ns(&self) -> i64 {
        self.gps_ns
    }
}

/// What the engine is fed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input {
    /// A POS navigation solution; `host_rx_ns` is its start-of-frame host time, if measured.
    Pos {
        /// Host monotonic time the frame began arriving.
        host_rx_ns: Option<HostNs>,
        /// The solution.
        sample: PosSample,
    },
    /// POS standard deviations.
    PosSigma(PosSigma),
    /// MARKxTIME: a strobe edge on GPS time.
    Mark {
        /// Event input 1..=4.
        input: u8,
        /// Edge time on GPS time.
        edge_gps_ns: GpsNs,
    },
    /// MARKxPVA: the POS solution at a strobe edge.
    MarkPva {
        /// Event input 1..=4.
        input: u8,
        /// The solution (its `gps_ns` is the edge time).
        sample: PosSample,
    },
    /// Leap seconds reported by the POS (TIME log: −utc_offset).
    LeapSeconds(i32),
    /// A PPS edge stamped on the host monotonic clock.
    HostPps {
        /// Host time of the edge.
        host_ns: HostNs,
    },
    /// A camera strobe stamped on the host monotonic clock (GPIO/PPS line).
    HostStrobe {
        /// Host time of the edge.
        host_ns: HostNs,
    },
    /// Trigger board: a PPS report.
    TriggerPps {
        /// Board time of the edge, ns (unwrapped µs × 1000).
        board_ns: BoardNs,
        /// Host time the frame arrived.
        host_rx_ns: HostNs,
    },
    /// Trigger board: an exposure report.
    TriggerExposure {
        /// Board time of the strobe edge, ns.
        board_ns: BoardNs,
        /// Frame counter (unwrapped).
        counter: u64,
        /// Exposure length, ns (0: not reported).
        exposure_ns: i64,
        /// Host time the frame was on the wire (kernel or sender stamp).
        host_rx_ns: HostNs,
        /// Time from the previous frame's wire stamp on the bus to this one's (None: no frame
        /// seen before): a report that follows another frame by no more than its own length
        /// may have waited behind it.
        bus_idle_ns: Option<i64>,
    },
    /// Trigger board: its boot-up message — its µs clock and frame counter start again.
    TriggerRestart,
    /// A gimbal encoder angle sampled at host time `host_ns` (the SYNC's kernel timestamp).
    Encoder {
        /// Which axis.
        axis: Axis,
        /// Host monotonic time of the sample instant.
        host_ns: HostNs,
        /// Angle, rad (resolution, direction and zero of the encoder already applied).
        angle_rad: f64,
    },
    /// A SYNC on the gimbal bus, stamped when its last bit was on the wire (kernel or sender
    /// stamp): a time-transfer point when the SYNC producer is GPS-locked
    /// ([`crate::clock::sync_grid`]), ignored otherwise.
    BusSync {
        /// Host time of the SYNC's wire stamp.
        host_ns: HostNs,
    },
    /// Nothing new: lets the engine finalise exposures whose data will not come.
    Tick,
}
