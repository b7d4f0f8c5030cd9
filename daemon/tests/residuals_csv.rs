//! `podd --residuals R.csv`: one row per located observation with the located point, its
//! covariance in local north/east/up and the EO's flags — enough for anyone to check podd's σ
//! against the survey without podd's own evaluation. This test does exactly that: it reads the
//! CSV and podsim's surveyed points (the truth folder kept with `--keep`) and computes the
//! normalised errors itself.
#![allow(clippy::unwrap_used)]

use std::collections::HashMap;
use std::process::Command;

const HEADER: &str = "frame,point_id,lat_deg,lon_deg,h_m,cov_nn_m2,cov_ne_m2,cov_nu_m2,cov_ee_m2,cov_eu_m2,cov_uu_m2,degraded,reasons";

#[test]
fn residual_rows_let_an_outsider_check_the_sigmas() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, csv, report) =
        (tmp.path().join("rig"), tmp.path().join("r.csv"), tmp.path().join("r.json"));
    let o = Command::new(env!("CARGO_BIN_EXE_podd"))
        .args(["--offline", "--scenario", "helicopter-orbit", "--duration", "20", "--seed", "5"])
        .arg("--keep")
        .arg(&dir)
        .arg("--residuals")
        .arg(&csv)
        .arg("--report")
        .arg(&report)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(HEADER));
    // Surveyed points, from podsim's truth.
    let cps = std::fs::read_to_string(dir.join("truth/control_points.csv")).unwrap();
    let mut head = cps.lines().next().unwrap().split(',');
    let col = |name: &str, h: &mut std::str::Split<'_, char>| h.position(|c| c == name).unwrap();
    let (ci, clat, clon) = (
        col("id", &mut head.clone()),
        col("lat_deg", &mut head.clone()),
        col("lon_deg", &mut head),
    );
    let points: HashMap<String, (f64, f64)> = cps
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[ci].to_string(), (f[clat].parse().unwrap(), f[clon].parse().unwrap()))
        })
        .collect();
    // WGS 84 radii of curvature at the point turn degrees into metres.
    let (a, e2) = (6_378_137.0f64, 6.694_379_990_14e-3);
    let (mut n_good, mut sum_d2, mut degraded) = (0usize, 0.0, 0usize);
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f.len(), 13, "{l}");
        let v = |k: usize| f[k].parse::<f64>().unwrap();
        if f[11] == "1" {
            degraded += 1;
            assert!(!f[12].is_empty(), "a degraded row without reasons: {l}");
            continue;
        }
        assert_eq!((f[11], f[12]), ("0", ""), "{l}");
        let (lat0, lon0) = points[f[1]];
        let s = lat0.to_radians().sin();
        let m = a * (1.0 - e2) / (1.0 - e2 * s * s).powf(1.5);
        let n = a / (1.0 - e2 * s * s).sqrt();
        let dn = (v(2) - lat0).to_radians() * m;
        let de = (v(3) - lon0).to_radians() * n * lat0.to_radians().cos();
        let (cnn, cne, cee) = (v(5), v(6), v(8));
        let det = cnn * cee - cne * cne;
        assert!(det > 0.0 && v(10) >= 0.0, "covariance not positive: {l}");
        let d2 = (cee * dn * dn - 2.0 * cne * dn * de + cnn * de * de) / det;
        assert!(d2 < 30.0, "hazardous row: d2 {d2:.1}: {l}");
        sum_d2 += d2;
        n_good += 1;
    }
    let nees = sum_d2 / n_good as f64;
    eprintln!("{n_good} good rows, {degraded} degraded, NEES {nees:.2}");
    // The report's observation count is the good rows.
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["observations"].as_u64(), Some(n_good as u64));
    // Honest σ: 2 for 2 dof. POS errors are correlated over a minute, so one 20 s run is one
    // draw of them; the band is wide, but an overconfident σ (NEES ≫ 2) or a useless one
    // (≪ 1) fails.
    assert!((0.5..4.0).contains(&nees), "NEES {nees}");
}
