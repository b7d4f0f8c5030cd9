//! Self-calibrating bundle adjustment of the pod (the paper's §4.2).
//!
//! [`calibrate`] estimates, from image observations of surveyed control points, the reported POS
//! poses and the gimbal angles: the boresight rotation, the lever arm, the interior orientation
//! (f, x0, y0), Brown–Conrady distortion (each coefficient switchable), the gimbal encoder zero
//! offsets and the POS drift model of the paper's eqs. (4)–(9) (constant and linear-in-time
//! corrections of position and attitude, per flight or per strip), with tie-point coordinates
//! optional. The adjustment model and its solution are documented in [`adjust`]; the outputs
//! are a calibration file podd reads ([`output`]) and a report ([`report`]) and residual plots ([`plot`]) with every parameter
//! ± σ, the correlation matrix, σ₀ and a check-point table in the paper's Table 1 layout
//! ([`check`]). Blunders are found by robust (Huber) reweighting followed by a χ² test per image
//! point, excluded and listed — never silently.
//!
//! [`calibrate_zoom`] does the same across a zoom lens's held steps: one interior orientation
//! per zoom position, the mounting shared, the result a `[[lens.node]]` table ([`zoom`]).
//!
//! Inputs come from CSV ([`io`]): image observations (u, v, σ), control points in a declared
//! coordinate system (geodetic or a UTM/Gauss–Krüger grid on a named ellipsoid), and exposures.

pub mod adjust;
pub mod calibrate;
pub mod check;
pub mod consider;
pub mod correlated;
pub mod crs_spec;
pub mod determinable;
pub mod error;
pub mod io;
pub mod job;
pub mod model;
pub mod output;
pub mod params;
pub mod plot;
pub mod project;
pub mod report;
pub mod zoom;

pub use calibrate::{Calibration, calibrate};
pub use error::CalibError;
pub use model::{
    CalibInputs, CalibOptions, DriftGrouping, DriftModel, DriftTerms, ExposureInput, FreeParams,
    GroundPoint, ImageObservation, PointRole, PriorSigmas, RobustOptions,
};
pub use zoom::{ExposureZoom, ZoomCalibration, ZoomOptions, calibrate_zoom};
