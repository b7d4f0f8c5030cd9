//! Shared by the KLV tests: a Python interpreter with the independent decoders, and the run of
//! `protocols/tests/klv_decoders.py` over a folder of packets.

use std::path::{Path, PathBuf};
use std::process::Command;

/// A Python interpreter that has klvdata and pymisb (pymisb needs Python ≥ 3.12, the default
/// `python3` may be older): `$PODD_KLV_PYTHON`, `python3`, `python3.13`, `python3.12`, then
/// pyenv's interpreters, newest first.
pub(crate) fn python_with_decoders() -> PathBuf {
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

/// Runs klvdata and pymisb (`protocols/tests/klv_decoders.py`) over the packets in `dir`
/// (`packets.bin`), with `expected` (one object of tag values per packet) written beside them
/// as `expected.json`; asserts the script agreed and returns its JSON verdict.
#[allow(dead_code)] // each test crate compiles this module; klv_truth runs its own comparison
pub(crate) fn run_decoders(dir: &Path, expected: &[serde_json::Value]) -> serde_json::Value {
    std::fs::write(dir.join("expected.json"), serde_json::to_vec(expected).unwrap()).unwrap();
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../protocols/tests/klv_decoders.py");
    let out = Command::new(python_with_decoders()).arg(&script).arg(dir).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("{e}: {stdout} {}", String::from_utf8_lossy(&out.stderr)));
    eprintln!("decoders: {v}");
    assert!(out.status.success(), "decoders disagree: {v:#}");
    v
}

/// The KLV packets of `bytes` back to back (16-byte key, BER length, value: SMPTE 336); panics
/// on a stream that does not split into whole packets.
#[allow(dead_code)] // not every test crate that compiles this module splits streams
pub(crate) fn split_packets(mut bytes: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::new();
    while !bytes.is_empty() {
        assert!(bytes.len() > 16, "{} trailing bytes", bytes.len());
        let (len, n) = protocols::klv::ber::read_length(&bytes[16..]).unwrap();
        let end = 16 + n + len;
        assert!(end <= bytes.len(), "packet of {end} bytes in {}", bytes.len());
        out.push(&bytes[..end]);
        bytes = &bytes[end..];
    }
    out
}
