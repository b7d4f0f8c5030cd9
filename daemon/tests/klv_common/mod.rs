//! Shared by the KLV tests: a Python interpreter with the independent decoders.

use std::path::PathBuf;
use std::process::Command;

/// A Python interpreter that has klvdata and pymisb (pymisb needs Python ≥ 3.12, the default
/// `python3` may be older): `$PODD_KLV_PYTHON`, `python3`, `python3.13`, `python3.12`, then
/// pyenv's interpreters, newest first.
pub fn python_with_decoders() -> PathBuf {
    let mut cands: Vec<PathBuf> = Vec::new();
    if let Some(p) = std::env::var_os("PODD_KLV_PYTHON") {
        cands.push(p.into());
    }
    cands.extend(["python3", "python3.13", "python3.12"].map(PathBuf::from));
    if let Some(home) = std::env::var_os("HOME")
        && let Ok(rd) = std::fs::read_dir(PathBuf::from(home).join(".pyenv/versions"))
    {
        let mut v: Vec<PathBuf> = rd.flatten().map(|e| e.path().join("bin/python3")).collect();
        v.sort();
        v.reverse();
        cands.extend(v);
    }
    cands
        .into_iter()
        .find(|c| {
            Command::new(c)
                .args(["-c", "import klvdata, pymisb"])
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .expect(
            "no Python with klvdata and pymisb: `python3.12 -m pip install klvdata==0.0.3 \
             pymisb==2.0.2` (.ci/run does this), or set PODD_KLV_PYTHON",
        )
}
