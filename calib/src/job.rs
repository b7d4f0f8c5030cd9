//! File-level entry points for a CLI (`podctl calibrate`): read the initial system (TOML with
//! `[chain]` and `[camera]` tables, the same shape as the calibration file without `[sigma]`),
//! and write every output into a folder.

use std::path::{Path, PathBuf};

use georef::camera::CameraConfig;
use georef::chain::ChainConfig;
use serde::{Deserialize, Serialize};

use crate::calibrate::Calibration;
use crate::error::CalibError;
use crate::output::CalibrationFile;
use crate::{plot, report};

/// The nominal system the adjustment starts from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InitialSystem {
    /// Nominal chain.
    pub chain: ChainConfig,
    /// Nominal camera.
    pub camera: CameraConfig,
}

/// Reads the initial system; a previous calibration file is accepted too (its `[sigma]`
/// table is ignored).
pub fn load_initial(path: &Path) -> Result<InitialSystem, CalibError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CalibError::Input(format!("{}: {e}", path.display())))?;
    if let Ok(f) = CalibrationFile::from_toml(&text) {
        return Ok(InitialSystem { chain: f.chain, camera: f.camera });
    }
    toml::from_str(&text).map_err(|e| CalibError::Input(format!("{}: {e}", path.display())))
}

/// Writes `calibration.toml` (only when every free parameter is determined), `report.json`,
/// `report.txt` and the residual plots of [`crate::plot`] as SVG and PNG (`residual_field`,
/// `residual_histograms`, `residual_points`) into `dir` (created if missing); returns the
/// paths, in that order.
pub fn write_outputs(cal: &Calibration, dir: &Path) -> Result<Vec<PathBuf>, CalibError> {
    std::fs::create_dir_all(dir).map_err(|e| CalibError::Output(e.to_string()))?;
    // A calibration with undetermined parameters gets its report, never a calibration file.
    let calibration = match cal.undetermined.is_empty() {
        true => Some(("calibration.toml", CalibrationFile::from_calibration(cal).to_toml()?)),
        false => None,
    };
    let mut files: Vec<(&str, Vec<u8>)> = calibration
        .into_iter()
        .chain([("report.json", report::to_json(cal)?), ("report.txt", report::to_text(cal))])
        .map(|(name, text)| (name, text.into_bytes()))
        .collect();
    for p in plot::residual_plots(cal)? {
        files.push((p.svg_name, p.svg.into_bytes()));
        files.push((p.png_name, p.png));
    }
    let mut out = Vec::new();
    for (name, text) in files {
        let p = dir.join(name);
        std::fs::write(&p, text)
            .map_err(|e| CalibError::Output(format!("{}: {e}", p.display())))?;
        out.push(p);
    }
    Ok(out)
}
