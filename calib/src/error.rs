//! Errors of the calibration crate.

use georef::camera::CameraError;
use georef::chain::ChainError;

/// Everything that can go wrong in loading inputs or adjusting.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// The camera config is invalid.
    #[error(transparent)]
    Camera(CameraError),
    /// The chain config is invalid.
    #[error(transparent)]
    Chain(ChainError),
    /// Inputs are inconsistent (unknown ids, bad σ, too few observations…).
    #[error("calibration input: {0}")]
    Input(String),
    /// A CSV file could not be read or parsed.
    #[error("{path}:{line}: {msg}")]
    Csv {
        /// File.
        path: String,
        /// 1-based line number (0 = the file itself).
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// The normal equations are singular: some parameters are not determined by the data.
    #[error("normal equations singular (parameters not determinable: {0})")]
    Singular(String),
    /// A calibration file holds values no determined calibration can give (names the key).
    #[error(
        "calibration file: {key} = {value}: not a determined calibration (an ill-posed adjustment wrote it?)"
    )]
    NotDetermined {
        /// The key, e.g. `sigma.boresight_rpy_deg (roll)`.
        key: String,
        /// Its value, with unit.
        value: String,
    },
    /// Writing an output failed.
    #[error("output: {0}")]
    Output(String),
}
