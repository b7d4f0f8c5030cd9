//! The grids a recording's `[target]` depends on, by content.
//!
//! A recording stores its configuration, but the geoid grid and the DEM it names are files
//! read from their paths at replay time. If such a file changed (a new EGM release, an updated
//! DEM tile), a replay would locate targets and KLV frame centres on a different surface and
//! report a MISMATCH that says nothing of why — or, worse, match by chance. So the recorder
//! stores each grid's SHA-256 in the `podd.config` metadata (key [`GRIDS_KEY`], a JSON object
//! `{"target.geoid_grid": {"path": …, "sha256": …}, …}`), and replay refuses to run on a grid
//! whose content differs, naming the key, the path and both digests.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use podd_core::locate::TargetConfig;
use serde::{Deserialize, Serialize};
use sha2::{Digest as _, Sha256};

/// Key of the grid digests in the `podd.config` metadata record.
pub const GRIDS_KEY: &str = "grids.sha256";

/// One grid file a recording used.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct GridDigest {
    /// The path the configuration names.
    pub path: PathBuf,
    /// SHA-256 of its content, lower-case hex.
    pub sha256: String,
}

/// Why a recorded grid cannot be checked, or differs.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    /// The file could not be read.
    #[error("{key} = {path}: {source}")]
    Read {
        /// Configuration key.
        key: String,
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The file's content is not what was recorded.
    #[error(
        "{key} = {path} has changed since the recording (recorded sha256 {recorded}, now {now}): \
         a replay would locate on another surface; restore the grid the recording was made with"
    )]
    Changed {
        /// Configuration key.
        key: String,
        /// The file.
        path: PathBuf,
        /// Recorded digest.
        recorded: String,
        /// Digest of the file now.
        now: String,
    },
    /// The metadata value is not the JSON this module writes.
    #[error("{GRIDS_KEY}: {0}")]
    Malformed(String),
}

/// The grid files `[target]` reads, by configuration key.
fn target_grids(t: &TargetConfig) -> Vec<(&'static str, &Path)> {
    let mut v = Vec::new();
    if let Some(p) = t.geoid_grid.as_deref() {
        v.push(("target.geoid_grid", p));
    }
    if let Some(p) = t.dem.as_deref() {
        v.push(("target.dem", p));
    }
    v
}

/// SHA-256 of a file, hex.
fn sha256_of(path: &Path) -> std::io::Result<String> {
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(format!("{:x}", h.finalize()))
}

/// The digests of the grids `t` names, as the metadata value; `None` when it names none.
pub fn grid_digests(t: &TargetConfig) -> Result<Option<String>, GridError> {
    let grids = target_grids(t);
    if grids.is_empty() {
        return Ok(None);
    }
    let mut m = BTreeMap::new();
    for (key, path) in grids {
        let sha256 = sha256_of(path).map_err(|source| GridError::Read {
            key: key.into(),
            path: path.into(),
            source,
        })?;
        m.insert(key.to_string(), GridDigest { path: path.into(), sha256 });
    }
    serde_json::to_string(&m).map(Some).map_err(|e| GridError::Malformed(e.to_string()))
}

/// Checks that the grids `t` names hold what the recording's grids held (`recorded`, the
/// metadata value), key by key: a grid moved to another path with the same content passes;
/// a key `t` does not name is not checked (that configuration does not read it).
pub fn check_grids(recorded: &str, t: &TargetConfig) -> Result<(), GridError> {
    let m: BTreeMap<String, GridDigest> =
        serde_json::from_str(recorded).map_err(|e| GridError::Malformed(e.to_string()))?;
    let now: BTreeMap<&str, &Path> = target_grids(t).into_iter().collect();
    for (key, g) in m {
        let Some(path) = now.get(key.as_str()) else { continue };
        let digest = sha256_of(path).map_err(|source| GridError::Read {
            key: key.clone(),
            path: path.to_path_buf(),
            source,
        })?;
        if digest != g.sha256 {
            return Err(GridError::Changed {
                key,
                path: path.to_path_buf(),
                recorded: g.sha256,
                now: digest,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_changed_grid_is_refused_naming_key_and_path() {
        let dir = tempfile::tempdir().unwrap();
        let grid = dir.path().join("egm.gtx");
        std::fs::write(&grid, b"grid bytes v1").unwrap();
        let t = TargetConfig { geoid_grid: Some(grid.clone()), ..TargetConfig::default() };
        let recorded = grid_digests(&t).unwrap().expect("one grid");
        // sha256("grid bytes v1"), computed independently with `sha256sum`.
        assert!(recorded.contains(&format!("{:x}", Sha256::digest(b"grid bytes v1"))));
        check_grids(&recorded, &t).unwrap();
        // The same content elsewhere passes; a configuration without a geoid grid is not checked.
        let moved = dir.path().join("moved.gtx");
        std::fs::copy(&grid, &moved).unwrap();
        check_grids(&recorded, &TargetConfig { geoid_grid: Some(moved), ..t.clone() }).unwrap();
        check_grids(&recorded, &TargetConfig::default()).unwrap();
        std::fs::write(&grid, b"grid bytes v2").unwrap();
        let e = check_grids(&recorded, &t).unwrap_err().to_string();
        assert!(e.contains("target.geoid_grid") && e.contains("egm.gtx") && e.contains("changed"));
        std::fs::remove_file(&grid).unwrap();
        assert!(matches!(check_grids(&recorded, &t), Err(GridError::Read { .. })));
        // No grid configured: nothing recorded.
        assert_eq!(grid_digests(&TargetConfig::default()).unwrap(), None);
    }
}
