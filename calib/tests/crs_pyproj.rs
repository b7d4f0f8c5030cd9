//! Control points in grid coordinates on other datums (issue 7: "surveyed control points as
//! CSV in a declared coordinate system (geodetic, or Gauss–Krüger / UTM grid on a named
//! ellipsoid, e.g. Xi'an-80)"): PROJ (through pyproj, an independent implementation) turns
//! WGS84 points into UTM and Gauss–Krüger grids on Xi'an 80 (IAG 1975), Beijing 54
//! (Krassovsky) and CGCS2000 with seven-parameter datum shifts in both rotation conventions;
//! calib's loader, given the same system as a `--cp-system` / `--cp-to-wgs84` spec, must give
//! back the WGS84 ECEF positions within a millimetre. Needs python3 with pyproj
//! (requirements-test.txt); the test fails without it.

#![allow(clippy::unwrap_used)]

use std::io::Write;
use std::process::{Command, Stdio};

use calib::PointRole;
use calib::crs_spec::parse_coordinate_system;
use calib::io::parse_control_points;

/// One case: our spec, our Helmert spec, the system's ellipsoid in PROJ, its grid projection
/// and its datum shift to WGS84 as PROJ steps. Points are made in the system's own datum
/// (geodetic on its ellipsoid): PROJ gives their grid coordinates and, forward, their WGS84
/// ECEF (PROJ's inverse Helmert is the transposed linearised rotation, not an exact inverse,
/// which alone leaves 1–2 mm at these rotations).
struct Case {
    spec: &'static str,
    helmert: Option<&'static str>,
    ellps: &'static str,
    grid: &'static str,
    to_wgs84: &'static str,
}

const CASES: &[Case] = &[
    Case {
        spec: "utm:50N",
        helmert: None,
        ellps: "WGS84",
        grid: "+proj=utm +zone=50",
        to_wgs84: "",
    },
    Case {
        spec: "gk3:38:XIAN80",
        helmert: Some("-20,80,60,1.2,-0.8,2.1,3"),
        ellps: "IAU76",
        grid: "+proj=tmerc +lat_0=0 +lon_0=114 +k=1 +x_0=500000 +y_0=0",
        to_wgs84: "+step +proj=helmert +x=-20 +y=80 +z=60 +rx=1.2 +ry=-0.8 +rz=2.1 +s=3 \
                   +convention=position_vector",
    },
    Case {
        spec: "gk6:20:BEIJING54",
        helmert: Some("15.8,-154.4,-82.3,0.9,-1.7,3.1,-2.5,cf"),
        ellps: "krass",
        grid: "+proj=tmerc +lat_0=0 +lon_0=117 +k=1 +x_0=500000 +y_0=0",
        to_wgs84: "+step +proj=helmert +x=15.8 +y=-154.4 +z=-82.3 +rx=0.9 +ry=-1.7 +rz=3.1 \
                   +s=-2.5 +convention=coordinate_frame",
    },
    Case {
        spec: "gk3:38:prefixed:CGCS2000",
        helmert: None,
        ellps: "GRS80",
        grid: "+proj=tmerc +lat_0=0 +lon_0=114 +k=1 +x_0=38500000 +y_0=0",
        to_wgs84: "",
    },
];

#[test]
fn grid_control_points_on_other_datums_match_proj() {
    // 5 × 5 points over ±0.05° around the tower-crane site, heights 20–120 m.
    let pts: Vec<(String, f64, f64, f64)> = (0..25)
        .map(|k| {
            let (i, j) = ((k / 5) as f64, (k % 5) as f64);
            (format!("P{k:02}"), 30.4783 + 0.025 * i, 114.3072 + 0.025 * j, 20.0 + 4.0 * k as f64)
        })
        .collect();
    for case in CASES {
        let input: String =
            pts.iter().map(|(_, lat, lon, h)| format!("{lon:.12} {lat:.12} {h:.6}\n")).collect();
        let grid = format!("+proj=pipeline +step {} +ellps={}", case.grid, case.ellps);
        let ecef = format!(
            "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad \
             +step +proj=cart +ellps={} {}",
            case.ellps, case.to_wgs84
        );
        let script = "import sys, pyproj\n\
                      g = pyproj.Transformer.from_pipeline(sys.argv[1])\n\
                      c = pyproj.Transformer.from_pipeline(sys.argv[2])\n\
                      for l in sys.stdin:\n\
                      \x20   x, y, z = map(float, l.split())\n\
                      \x20   e, n, h = g.transform(x, y, z)\n\
                      \x20   X, Y, Z = c.transform(x, y, z)\n\
                      \x20   print(f'{e:.6f} {n:.6f} {h:.6f} {X:.6f} {Y:.6f} {Z:.6f}')\n";
        let mut child = Command::new("python3")
            .args(["-c", script, &grid, &ecef])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("python3");
        child.stdin.take().unwrap().write_all(input.as_bytes()).unwrap();
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "pyproj failed (pip install -r requirements-test.txt): {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        let rows: Vec<Vec<f64>> = text
            .lines()
            .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), pts.len());
        let mut csv = String::from("id,easting_m,northing_m,h_m\n");
        for ((id, ..), v) in pts.iter().zip(&rows) {
            csv += &format!("{id},{:.6},{:.6},{:.6}\n", v[0], v[1], v[2]);
        }
        let system = parse_coordinate_system(case.spec, case.helmert).unwrap();
        let loaded =
            parse_control_points(case.spec, &csv, &system, [0.01; 3], PointRole::Control).unwrap();
        assert_eq!(loaded.len(), pts.len());
        let mut worst = 0.0f64;
        for ((p, (id, ..)), v) in loaded.iter().zip(&pts).zip(&rows) {
            assert_eq!(&p.id, id);
            let truth = nalgebra::Vector3::new(v[3], v[4], v[5]);
            worst = worst.max((p.ecef_m - truth).norm());
        }
        eprintln!("{:28} worst ECEF difference to PROJ {:.2e} m", case.spec, worst);
        assert!(worst < 1e-4, "{}: {worst} m", case.spec);
    }
}
