//! podd's ST 0601 encoder read back by two independent decoders from PyPI, klvdata 0.0.3 and
//! pymisb 2.0.2 (`klv_decoders.py` beside this file): every packet decodes, every checksum is
//! valid, and every tag a decoder knows equals the value podd encoded within the tag's
//! quantisation (half an integer step: the encoder rounds to nearest).
//!
//! Neither decoder is optional: without a Python that has both, the test fails and says how to
//! install them. pymisb 2.0.2 requires Python ≥ 3.12, so the test looks beyond `python3` for
//! `python3.13`, `python3.12` and pyenv's interpreters (`$PODD_KLV_PYTHON` first, if set).
//!
//! What the decoders leave undecoded (kept as unknown elements) is asserted exactly, so a
//! change on either side shows: klvdata decodes every tag podd writes (of tag 48 only the
//! classification); pymisb's ST 0601 table has no entry for tags 40–78 (target location, error
//! estimates, generic flag, security LS, ground speed/range, UAS LS version, ellipsoid heights).

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;

use protocols::klv::st0102::SecurityLocalSet;
use protocols::klv::st0601::{self, UasDatalink};
use serde_json::{Value, json};

/// xorshift64*: a fixed, seeded sequence (the test must be repeatable).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [lo, hi].
    fn in_range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (self.next() >> 11) as f64 / ((1u64 << 53) - 1) as f64 * (hi - lo)
    }
}

fn range_of(tag: u64) -> (f64, f64) {
    match st0601::mapping(tag).unwrap() {
        st0601::Mapping::Unsigned { min, max, .. } => (min, max),
        st0601::Mapping::Signed { range, .. } => (-range, range),
    }
}

/// Packet `i`: every tag the encoder knows. Packet 0 holds each tag's minimum, packet 1 its
/// maximum, the others random in-range values; time stamps step at 30 frames/s.
fn packet(i: usize, rng: &mut Rng) -> UasDatalink {
    let mut p = UasDatalink {
        precision_time_stamp_us: Some(1_766_534_400_000_000 + (i as u64 * 1_000_000) / 30),
        mission_id: Some(format!("podd mission {i}")),
        platform_tail_number: Some("D-EPOD".into()),
        platform_designation: Some("podd test pod".into()),
        image_source_sensor: Some("EO nadir 24 MP".into()),
        image_coordinate_system: Some("Geodetic WGS84".into()),
        generic_flag_data: Some((rng.next() & 0xFF) as u8),
        security: Some(SecurityLocalSet::unclassified(14, "USA")),
        uas_ls_version: Some(st0601::UAS_LS_VERSION),
        ..UasDatalink::default()
    };
    for &tag in st0601::KNOWN_TAGS {
        if st0601::mapping(tag).is_none() {
            continue;
        }
        let (lo, hi) = range_of(tag);
        let v = match i {
            0 => lo,
            1 => hi,
            _ => rng.in_range(lo, hi),
        };
        p = with_mapped(p, tag, v);
    }
    p
}

/// `p` with the field of scaled tag `tag` set to `v` (the exact, unquantised value).
fn with_mapped(mut p: UasDatalink, tag: u64, v: f64) -> UasDatalink {
    *p.mapped_value_mut(tag).unwrap_or_else(|| panic!("tag {tag} has no field")) = Some(v);
    p
}

fn expected(p: &UasDatalink) -> Value {
    let mut m = BTreeMap::new();
    m.insert("2".to_string(), json!({"kind": "t", "v": p.precision_time_stamp_us, "tol": 1}));
    for (tag, s) in [
        (3, &p.mission_id),
        (4, &p.platform_tail_number),
        (10, &p.platform_designation),
        (11, &p.image_source_sensor),
        (12, &p.image_coordinate_system),
    ] {
        m.insert(tag.to_string(), json!({"kind": "s", "v": s}));
    }
    m.insert("47".into(), json!({"kind": "u", "v": p.generic_flag_data}));
    m.insert("65".into(), json!({"kind": "u", "v": p.uas_ls_version}));
    m.insert("48".into(), json!({"kind": "sec", "v": 1}));
    for &tag in st0601::KNOWN_TAGS {
        if let (Some(map), Some(v)) = (st0601::mapping(tag), p.mapped_value(tag)) {
            // Half a step (rounding to nearest), plus the decoders' own float arithmetic.
            let tol = map.step() / 2.0 * (1.0 + 1e-6) + 1e-9 * v.abs().max(1.0);
            m.insert(tag.to_string(), json!({"kind": "f", "v": v, "tol": tol}));
        }
    }
    json!(m)
}

fn python_with_decoders() -> PathBuf {
    let mut cands: Vec<PathBuf> = Vec::new();
    if let Some(p) = std::env::var_os("PODD_KLV_PYTHON") {
        cands.push(p.into());
    }
    cands.extend(["python3", "python3.13", "python3.12"].map(PathBuf::from));
    if let Some(home) = std::env::var_os("HOME") {
        let dir = PathBuf::from(home).join(".pyenv/versions");
        if let Ok(rd) = std::fs::read_dir(&dir) {
            let mut v: Vec<PathBuf> = rd.flatten().map(|e| e.path().join("bin/python3")).collect();
            v.sort();
            v.reverse();
            cands.extend(v);
        }
    }
    for c in &cands {
        let ok = Command::new(c)
            .args(["-c", "import klvdata, pymisb"])
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            return c.clone();
        }
    }
    panic!(
        "no Python with both klvdata and pymisb among {cands:?}: install them with \
         `python3.12 -m pip install klvdata==0.0.3 pymisb==2.0.2` (pymisb needs Python >= 3.12; \
         .ci/run does this), or point PODD_KLV_PYTHON at such an interpreter"
    );
}

#[test]
fn klvdata_and_pymisb_decode_every_packet_podd_encodes() {
    const N: usize = 40;
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let packets: Vec<UasDatalink> = (0..N).map(|i| packet(i, &mut rng)).collect();
    let mut bytes = Vec::new();
    for p in &packets {
        p.encode(&mut bytes);
    }
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("packets.bin"), &bytes).unwrap();
    let exp: Vec<Value> = packets.iter().map(expected).collect();
    std::fs::write(dir.path().join("expected.json"), serde_json::to_vec(&exp).unwrap()).unwrap();

    let py = python_with_decoders();
    println!("decoders run with {}", py.display());
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/klv_decoders.py");
    let out = Command::new(&py).arg(&script).arg(dir.path()).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let summary: Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("{e}: {} {stdout} {stderr}", py.display()));
    println!("{}", serde_json::to_string_pretty(&summary).unwrap());
    assert!(out.status.success(), "decoders disagree: {summary:#}\n{stderr}");
    for name in ["klvdata", "pymisb"] {
        let s = &summary[name];
        assert_eq!(s["packets"], N, "{name}");
        assert_eq!(s["checksums_valid"], N, "{name}");
        assert_eq!(s["failures"].as_array().map(Vec::len), Some(0), "{name}");
        assert!(s["worst_err_over_tol"].as_f64().unwrap() <= 1.0, "{name}");
    }
    assert_eq!(summary["klvdata"]["not_decoded"], json!([]));
    assert_eq!(
        summary["pymisb"]["not_decoded"],
        json!([40, 41, 42, 45, 46, 47, 48, 56, 57, 65, 75, 78])
    );
    // Every packet × every tag was compared by klvdata.
    let per_packet = exp[0].as_object().unwrap().len();
    assert_eq!(summary["klvdata"]["compared"], N * per_packet);
}
