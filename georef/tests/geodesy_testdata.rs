//! Geodesy against independent references in `testdata/geodesy/` (GeographicLib's exact
//! transverse Mercator test set, CartConvert outputs, upstream regression vectors), published
//! Helmert examples, and property tests for the round trips.
//!
//! Every test that reads testdata fails (never skips) when the data is missing.

#![allow(clippy::unwrap_used)]

use georef::helmert::{Helmert7, RotationConvention};
use georef::local::LocalFrame;
use georef::projection::{Hemisphere, TransverseMercator, Zone, project, unproject};
use georef::{Ecef, Ellipsoid, Geodetic};
use podd_testkit::testdata;
use proptest::prelude::*;

fn geodesy_file(name: &str) -> String {
    let p = testdata().join("geodesy").join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("testdata {} missing: {e}", p.display()))
}

/// Numeric rows of a whitespace-separated table (lines starting with `#` are comments).
fn rows(text: &str, columns: usize) -> Vec<Vec<f64>> {
    let out: Vec<Vec<f64>> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .map(|t| {
                    t.parse::<f64>().unwrap_or_else(|e| panic!("bad number {t:?} in {l:?}: {e}"))
                })
                .collect();
            assert_eq!(v.len(), columns, "wrong column count in {l:?}");
            v
        })
        .collect();
    assert!(!out.is_empty(), "no data rows");
    out
}

/// Horizontal/vertical position error in metres between two geodetic positions, measured
/// along the meridian, the parallel and the normal (well defined at the poles too).
fn geodetic_error_m(ell: &Ellipsoid, a: &Geodetic, b: &Geodetic) -> f64 {
    let m = ell.meridian_radius_m(b.lat_rad) + b.height_m;
    let n = (ell.prime_vertical_radius_m(b.lat_rad) + b.height_m) * b.lat_rad.cos();
    let mut dlon = (a.lon_rad - b.lon_rad) % std::f64::consts::TAU;
    if dlon > std::f64::consts::PI {
        dlon -= std::f64::consts::TAU;
    } else if dlon < -std::f64::consts::PI {
        dlon += std::f64::consts::TAU;
    }
    let d_north = (a.lat_rad - b.lat_rad) * m;
    let d_east = dlon * n;
    let d_up = a.height_m - b.height_m;
    (d_north * d_north + d_east * d_east + d_up * d_up).sqrt()
}

// ---------------------------------------------------------------------------------------------
// Transverse Mercator vs GeographicLib's exact TM (TMcoords.dat subset)
// ---------------------------------------------------------------------------------------------

/// Error statistics of one group of TM rows.
#[derive(Default, Debug)]
struct TmStats {
    rows: usize,
    fwd_xy_m: f64,
    fwd_gamma_deg: f64,
    fwd_k: f64,
    inv_pos_m: f64,
    inv_gamma_deg: f64,
    inv_k: f64,
}

/// Inner domain of the 6th-order Krüger series: rows whose exact easting (k0 = 0.9996) is at
/// most this far from the central meridian. Karney (2011) quotes 5 nm for the 6th-order series
/// within 3900 km; there we require 10 nm. All other rows of the file (lon < 50°, up to
/// ~6000 km off the meridian) must still be within the 1 mm requirement.
const TM_INNER_EASTING_M: f64 = 3_900_000.0;

#[test]
fn tm_matches_exact_tm_test_set() {
    let data = rows(&geodesy_file("Geodesy.jl_TMcoords_lite_5000rows.txt"), 6);
    let ell = Ellipsoid::WGS84;
    let tm = TransverseMercator::new(&ell, 0.0, 0.9996, 0.0, 0.0);
    let (mut inner, mut outer) = (TmStats::default(), TmStats::default());
    for r in &data {
        let (lat, lon, x, y, gamma, k) = (r[0], r[1], r[2], r[3], r[4], r[5]);
        let s = if x.abs() <= TM_INNER_EASTING_M { &mut inner } else { &mut outer };
        s.rows += 1;
        let f = tm.forward(lat.to_radians(), lon.to_radians()).expect("forward");
        s.fwd_xy_m = s.fwd_xy_m.max((f.easting_m - x).hypot(f.northing_m - y));
        s.fwd_gamma_deg = s.fwd_gamma_deg.max((f.convergence_rad.to_degrees() - gamma).abs());
        s.fwd_k = s.fwd_k.max((f.scale - k).abs());

        let inv = tm.inverse(x, y).expect("inverse");
        let g_ref = Geodetic::from_degrees(lat, lon, 0.0);
        let g = Geodetic::new(inv.lat_rad, inv.lon_rad, 0.0);
        s.inv_pos_m = s.inv_pos_m.max(geodetic_error_m(&ell, &g, &g_ref));
        s.inv_gamma_deg = s.inv_gamma_deg.max((inv.convergence_rad.to_degrees() - gamma).abs());
        s.inv_k = s.inv_k.max((inv.scale - k).abs());
    }
    println!("TM vs exact, |x| <= {TM_INNER_EASTING_M} m: {inner:?}");
    println!("TM vs exact, |x| >  {TM_INNER_EASTING_M} m: {outer:?}");
    assert_eq!(inner.rows + outer.rows, data.len());
    assert!(inner.rows > 4000 && outer.rows > 500, "{} / {}", inner.rows, outer.rows);
    // Inner domain: nanometres.
    assert!(inner.fwd_xy_m < 1e-8 && inner.inv_pos_m < 1e-8, "{inner:?}");
    assert!(inner.fwd_gamma_deg < 1e-12 && inner.inv_gamma_deg < 1e-12, "{inner:?}");
    assert!(inner.fwd_k < 1e-13 && inner.inv_k < 1e-13, "{inner:?}");
    // Every row of the file: far inside the 1 mm requirement.
    assert!(outer.fwd_xy_m < 1e-6 && outer.inv_pos_m < 1e-6, "{outer:?}");
    assert!(outer.fwd_gamma_deg < 1e-10 && outer.inv_gamma_deg < 1e-10, "{outer:?}");
    assert!(outer.fwd_k < 1e-12 && outer.inv_k < 1e-12, "{outer:?}");
}

// ---------------------------------------------------------------------------------------------
// Geodetic ⇄ ECEF and ENU vs CartConvert
// ---------------------------------------------------------------------------------------------

#[test]
fn ecef_matches_cartconvert_both_directions() {
    let data = rows(
        &geodesy_file("GENERATED_GeographicLib-2.1.2_CartConvert_geodetic_to_ECEF_WGS84.txt"),
        6,
    );
    let ell = Ellipsoid::WGS84;
    let (mut max_fwd, mut max_rev) = (0.0f64, 0.0f64);
    for r in &data {
        let g_ref = Geodetic::from_degrees(r[0], r[1], r[2]);
        let e_ref = Ecef::new(r[3], r[4], r[5]);
        let e = ell.geodetic_to_ecef(&g_ref);
        max_fwd = max_fwd.max(e.distance_m(&e_ref));
        let g = ell.ecef_to_geodetic(&e_ref);
        max_rev = max_rev.max(geodetic_error_m(&ell, &g, &g_ref));
    }
    println!(
        "CartConvert ECEF ({} rows): forward max {max_fwd:.3e} m, reverse max {max_rev:.3e} m",
        data.len()
    );
    assert!(max_fwd <= 1e-6, "forward {max_fwd} m");
    assert!(max_rev <= 1e-6, "reverse {max_rev} m");
}

#[test]
fn enu_matches_cartconvert() {
    let data = rows(
        &geodesy_file("GENERATED_GeographicLib-2.1.2_CartConvert_geodetic_to_ENU_47N_8E_500m.txt"),
        6,
    );
    let frame = LocalFrame::new(Ellipsoid::WGS84, Geodetic::from_degrees(47.0, 8.0, 500.0));
    let (mut max_fwd, mut max_rev, mut max_ned) = (0.0f64, 0.0f64, 0.0f64);
    for r in &data {
        let g_ref = Geodetic::from_degrees(r[0], r[1], r[2]);
        let enu = frame.geodetic_to_enu(&g_ref);
        let d = (enu.east_m - r[3]).hypot(enu.north_m - r[4]).hypot(enu.up_m - r[5]);
        max_fwd = max_fwd.max(d);
        let ned = frame.geodetic_to_ned(&g_ref);
        max_ned =
            max_ned.max((ned.north_m - r[4]).hypot(ned.east_m - r[3]).hypot(ned.down_m + r[5]));
        let back =
            frame.enu_to_geodetic(&georef::local::Enu { east_m: r[3], north_m: r[4], up_m: r[5] });
        max_rev = max_rev.max(geodetic_error_m(frame.ellipsoid(), &back, &g_ref));
    }
    println!(
        "CartConvert ENU ({} rows): forward max {max_fwd:.3e} m, NED {max_ned:.3e} m, reverse max {max_rev:.3e} m",
        data.len()
    );
    assert!(max_fwd <= 1e-6 && max_ned <= 1e-6 && max_rev <= 1e-6);
}

// ---------------------------------------------------------------------------------------------
// Upstream fixed vectors: GeographicLib CLI regression tests (run through an emulation of the
// CLI output format and checked with the upstream PASS_REGULAR_EXPRESSION), Geodesy.jl's
// fixed vector and the CartConvert doc example.
// ---------------------------------------------------------------------------------------------

/// A tiny backtracking regex engine for the subset the upstream tests use: literals, `\.`,
/// `[...]` classes with ranges, `+`, `?`, `*`, `^` and `( | )` groups. Unsupported syntax panics
/// (so a new upstream vector cannot be silently mis-read).
mod mini_regex {
    #[derive(Debug)]
    enum Node {
        Start,
        Char(char),
        Class(Vec<(char, char)>),
        Group(Vec<Vec<Node>>),
        Repeat(Box<Node>, usize, usize),
    }

    pub(super) struct Regex(Vec<Vec<Node>>);

    fn parse_alts(c: &[char], i: &mut usize) -> Vec<Vec<Node>> {
        let mut alts = vec![Vec::new()];
        while *i < c.len() {
            let ch = c[*i];
            *i += 1;
            let atom = match ch {
                ')' => return alts,
                '|' => {
                    alts.push(Vec::new());
                    continue;
                }
                '^' => Node::Start,
                '\\' => {
                    let e = c[*i];
                    *i += 1;
                    assert!(!e.is_ascii_alphanumeric(), "unsupported escape \\{e}");
                    Node::Char(e)
                }
                '[' => {
                    let mut ranges = Vec::new();
                    while c[*i] != ']' {
                        let lo = c[*i];
                        if c[*i + 1] == '-' && c[*i + 2] != ']' {
                            ranges.push((lo, c[*i + 2]));
                            *i += 3;
                        } else {
                            ranges.push((lo, lo));
                            *i += 1;
                        }
                    }
                    *i += 1;
                    Node::Class(ranges)
                }
                '(' => Node::Group(parse_alts(c, i)),
                '.' | '$' | '{' => panic!("unsupported regex syntax {ch:?}"),
                other => Node::Char(other),
            };
            let atom = match c.get(*i) {
                Some('+') => Node::Repeat(Box::new(atom), 1, usize::MAX),
                Some('?') => Node::Repeat(Box::new(atom), 0, 1),
                Some('*') => Node::Repeat(Box::new(atom), 0, usize::MAX),
                _ => atom,
            };
            if matches!(atom, Node::Repeat(..)) {
                *i += 1;
            }
            alts.last_mut().expect("non-empty").push(atom);
        }
        alts
    }

    fn m(nodes: &[Node], s: &[char], i: usize, cont: &dyn Fn(usize) -> bool) -> bool {
        let Some((n, rest)) = nodes.split_first() else { return cont(i) };
        match n {
            Node::Start => i == 0 && m(rest, s, i, cont),
            Node::Char(ch) => i < s.len() && s[i] == *ch && m(rest, s, i + 1, cont),
            Node::Class(r) => {
                i < s.len()
                    && r.iter().any(|&(lo, hi)| (lo..=hi).contains(&s[i]))
                    && m(rest, s, i + 1, cont)
            }
            Node::Group(alts) => alts.iter().any(|alt| m(alt, s, i, &|j| m(rest, s, j, cont))),
            Node::Repeat(inner, min, max) => rep(inner, *min, *max, 0, rest, s, i, cont),
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn rep(
        inner: &Node,
        min: usize,
        max: usize,
        count: usize,
        rest: &[Node],
        s: &[char],
        i: usize,
        cont: &dyn Fn(usize) -> bool,
    ) -> bool {
        (count < max
            && m(std::slice::from_ref(inner), s, i, &|j| {
                j != i && rep(inner, min, max, count + 1, rest, s, j, cont)
            }))
            || (count >= min && m(rest, s, i, cont))
    }

    impl Regex {
        pub(super) fn new(pattern: &str) -> Self {
            let c: Vec<char> = pattern.chars().collect();
            let mut i = 0;
            let alts = parse_alts(&c, &mut i);
            assert_eq!(i, c.len(), "unbalanced ')' in {pattern:?}");
            Regex(alts)
        }

        /// Whether the pattern matches anywhere in `text` (CTest semantics).
        pub(super) fn is_match(&self, text: &str) -> bool {
            let s: Vec<char> = text.chars().collect();
            (0..=s.len()).any(|start| self.0.iter().any(|alt| m(alt, &s, start, &|_| true)))
        }
    }

    #[test]
    fn engine_self_check() {
        assert!(Regex::new("^0\\.0+ 1").is_match("0.000 1"));
        assert!(!Regex::new("^0\\.0+ 1").is_match("-0.000 1"));
        assert!(Regex::new("(a|b[0-9]+) -?c").is_match("xb12 -c"));
        assert!(!Regex::new("(a|b[0-9]+) -?c").is_match("b -c"));
    }
}

/// Splits CMake arguments on whitespace, keeping double-quoted strings together.
fn cmake_tokens(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut had = false;
    for ch in s.chars() {
        match ch {
            '"' => {
                quoted = !quoted;
                had = true;
            }
            c if c.is_whitespace() && !quoted => {
                if had || !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
                had = false;
            }
            c => cur.push(c),
        }
    }
    if had || !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Parses a CLI number that may be a fraction such as `1/150` or `-1/100`.
fn cli_number(s: &str) -> f64 {
    match s.split_once('/') {
        Some((a, b)) => {
            a.parse::<f64>().expect("numerator") / b.parse::<f64>().expect("denominator")
        }
        None => s.parse().unwrap_or_else(|e| panic!("bad number {s:?}: {e}")),
    }
}

/// Runs one upstream CLI test through this crate and formats the output the way the
/// GeographicLib tools do at their default precision 6 (metres with 6 decimals, latitude and
/// longitude with 11, convergence and scale with 12).
fn emulate_geographiclib_cli(program: &str, args: &[String]) -> String {
    let mut ell = Ellipsoid::WGS84;
    let (mut reverse, mut k0, mut lon0) = (false, 0.9996, 0.0);
    let mut input = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "-e" => {
                let a_m = cli_number(it.next().expect("a"));
                let f = cli_number(it.next().expect("f"));
                ell = Ellipsoid::new("cli", a_m, f).expect("ellipsoid");
            }
            "-r" => reverse = true,
            "-s" => {} // series: this crate always uses the series
            "-k" => k0 = cli_number(it.next().expect("k0")),
            "-l" => lon0 = cli_number(it.next().expect("lon0")),
            "--input-string" => input = Some(it.next().expect("input").clone()),
            other => panic!("unsupported option {other} for {program}"),
        }
    }
    let v: Vec<f64> = input.expect("input").split_whitespace().map(cli_number).collect();
    match (program, reverse) {
        ("CartConvert", true) => {
            let g = ell.ecef_to_geodetic(&Ecef::new(v[0], v[1], v[2]));
            format!("{:.11} {:.11} {:.6}", g.lat_deg(), g.lon_deg(), g.height_m)
        }
        ("CartConvert", false) => {
            let e = ell.geodetic_to_ecef(&Geodetic::from_degrees(v[0], v[1], v[2]));
            format!("{:.6} {:.6} {:.6}", e.x_m, e.y_m, e.z_m)
        }
        ("TransverseMercatorProj", false) => {
            let tm = TransverseMercator::new(&ell, lon0.to_radians(), k0, 0.0, 0.0);
            let f = tm.forward(v[0].to_radians(), v[1].to_radians()).expect("forward");
            format!(
                "{:.6} {:.6} {:.12} {:.12}",
                f.easting_m,
                f.northing_m,
                f.convergence_rad.to_degrees(),
                f.scale
            )
        }
        ("TransverseMercatorProj", true) => {
            let tm = TransverseMercator::new(&ell, lon0.to_radians(), k0, 0.0, 0.0);
            let r = tm.inverse(v[0], v[1]).expect("inverse");
            format!(
                "{:.11} {:.11} {:.12} {:.12}",
                r.lat_rad.to_degrees(),
                r.lon_rad.to_degrees(),
                r.convergence_rad.to_degrees(),
                r.scale
            )
        }
        _ => panic!("unsupported program {program}"),
    }
}

fn upstream_text() -> String {
    geodesy_file("upstream_fixed_geodesy_vectors.txt")
}

#[test]
fn geographiclib_cli_regression_vectors() {
    let text = upstream_text();
    let section = &text[..text.find("## JuliaGeo").expect("Geodesy.jl section")];
    // add_test (NAME n COMMAND prog args...)
    let mut tests = std::collections::BTreeMap::new();
    for chunk in section.split("add_test (").skip(1) {
        let body = &chunk[..chunk.find(')').expect("closing paren")];
        let t = cmake_tokens(body);
        assert_eq!((t[0].as_str(), t[2].as_str()), ("NAME", "COMMAND"), "{body}");
        tests.insert(t[1].clone(), (t[3].clone(), t[4..].to_vec()));
    }
    // set_tests_properties (names... PROPERTIES PASS_REGULAR_EXPRESSION "re")
    let mut checked = std::collections::BTreeSet::new();
    for chunk in section.split("set_tests_properties (").skip(1) {
        let (names, rest) = chunk.split_once("PROPERTIES").expect("PROPERTIES");
        let rest =
            rest.trim_start().strip_prefix("PASS_REGULAR_EXPRESSION").expect("regex property");
        let q0 = rest.find('"').expect("open quote") + 1;
        let q1 = q0 + rest[q0..].find('"').expect("close quote");
        let pattern = rest[q0..q1].replace("\\\\", "\\");
        let re = mini_regex::Regex::new(&pattern);
        for name in names.split_whitespace() {
            let (prog, args) = tests.get(name).unwrap_or_else(|| panic!("no add_test {name}"));
            let out = emulate_geographiclib_cli(prog, args);
            println!("{name}: {out}   (expect /{pattern}/)");
            assert!(re.is_match(&out), "{name}: output {out:?} does not match {pattern:?}");
            checked.insert(name.to_string());
        }
    }
    assert_eq!(checked.len(), tests.len(), "every upstream test has an expectation");
    assert!(checked.len() >= 10);

    // The quarter meridian quoted in the comment, tighter than the regex (k0 = 1, at the pole).
    let qm_text = section.split("quarter meridian = ").nth(1).expect("quarter meridian");
    let qm: f64 = qm_text[..qm_text.find('m').expect("unit")].parse().expect("number");
    let tm = TransverseMercator::new(&Ellipsoid::WGS84, 0.0, 1.0, 0.0, 0.0);
    let pole = tm.forward(90f64.to_radians(), 75f64.to_radians()).expect("pole");
    assert!((pole.northing_m - qm).abs() < 1e-8, "{} vs {qm}", pole.northing_m);
    assert!(pole.easting_m.abs() < 1e-8);
    assert!(
        (pole.convergence_rad.to_degrees() - 75.0).abs() < 1e-12
            && (pole.scale - 1.0).abs() < 1e-14
    );
}

/// All numbers inside the parenthesised tuples of a line (`lat 42.3673` style labels skipped).
fn tuples(line: &str) -> Vec<Vec<f64>> {
    line.split('(')
        .skip(1)
        .filter_map(|c| c.split(')').next())
        .filter_map(|inner| {
            inner
                .split(',')
                .map(|f| f.split_whitespace().last().and_then(|t| t.parse::<f64>().ok()))
                .collect::<Option<Vec<f64>>>()
        })
        .collect()
}

#[test]
fn geodesy_jl_fixed_vector_and_cartconvert_doc_example() {
    let text = upstream_text();
    let line = |prefix: &str| {
        text.lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("line {prefix:?}"))
            .to_string()
    };
    let ell = Ellipsoid::WGS84;
    let lla = &tuples(&line("lla ="))[0];
    let g = Geodetic::from_degrees(lla[0], lla[1], lla[2]);
    let ecef = &tuples(&line("ecef ="))[0];
    let e = ell.geodetic_to_ecef(&g);
    let d = e.distance_m(&Ecef::new(ecef[0], ecef[1], ecef[2]));
    println!("Geodesy.jl ECEF error {d:.3e} m");
    assert!(d < 1e-6);

    let enu_line = tuples(&line("lla_ref ="));
    let (origin, enu_ref) = (&enu_line[0], enu_line.last().expect("ENU tuple"));
    assert_eq!((origin.len(), enu_ref.len(), enu_line.len()), (3, 3, 2));
    let frame = LocalFrame::new(ell, Geodetic::from_degrees(origin[0], origin[1], origin[2]));
    let enu = frame.geodetic_to_enu(&g);
    let d = (enu.east_m - enu_ref[0]).hypot(enu.north_m - enu_ref[1]).hypot(enu.up_m - enu_ref[2]);
    println!("Geodesy.jl ENU error {d:.3e} m");
    assert!(d < 1e-6);

    let utm_line = line("UTM zone ");
    let number: u8 =
        utm_line.split_whitespace().nth(2).expect("zone").parse().expect("zone number");
    assert!(utm_line.contains("north"));
    let utm = &tuples(&utm_line)[0];
    let zone = Zone::utm(number, Hemisphere::North).expect("zone");
    assert_eq!(Zone::utm_for(g.lat_rad, g.lon_rad), zone);
    let p = project(&ell, &g, zone).expect("project");
    let d = (p.grid.easting_m - utm[0]).hypot(p.grid.northing_m - utm[1]);
    println!("Geodesy.jl UTM error {d:.3e} m");
    assert!(d < 1e-6);
    let back = unproject(&ell, &p.grid).expect("unproject");
    assert!(
        geodetic_error_m(
            &ell,
            &Geodetic::new(back.lat_rad, back.lon_rad, 0.0),
            &Geodetic { height_m: 0.0, ..g }
        ) < 1e-9
    );

    // "33.3 44.4 6000 -> 3816209.60 3737108.55 3485109.57" (values rounded to cm).
    let doc = line("## GeographicLib docs CartConvert example:");
    let (lhs, rhs) = doc.split_once(':').expect("colon").1.split_once("->").expect("arrow");
    let i: Vec<f64> = lhs.split_whitespace().map(cli_number).collect();
    let o: Vec<f64> = rhs.split_whitespace().map(cli_number).collect();
    let e = ell.geodetic_to_ecef(&Geodetic::from_degrees(i[0], i[1], i[2]));
    for (got, want) in [e.x_m, e.y_m, e.z_m].into_iter().zip(o) {
        assert!((got - want).abs() <= 0.005 + 1e-9, "{got} vs {want}");
    }
}

// ---------------------------------------------------------------------------------------------
// Helmert: published EPSG examples (IOGP Guidance Note 7-2, as transcribed in the EPSG dataset
// for methods 9603 and 9606/9607).
// ---------------------------------------------------------------------------------------------

/// EPSG method 9606 (Position Vector) example, WGS 72 → WGS 84 (EPSG:1237 parameters):
/// 55°N 4°E h = 0 on WGS 72 gives Xs = 3 657 660.66, Ys = 255 768.55, Zs = 5 201 382.11 m;
/// tZ = +4.5 m, rZ = +0.554″, dS = +0.219 ppm give Xt = 3 657 660.78, Yt = 255 778.43,
/// Zt = 5 201 387.75 m. Method 9607 (Coordinate Frame) gives the same with rZ = −0.554″.
/// All published values are rounded to the centimetre.
#[test]
fn helmert_epsg_wgs72_to_wgs84_example() {
    let wgs72 = Ellipsoid::from_inverse_flattening("WGS 72", 6_378_135.0, 298.26);
    let xs = wgs72.geodetic_to_ecef(&Geodetic::from_degrees(55.0, 4.0, 0.0));
    let close = |p: &Ecef, want: [f64; 3]| {
        (p.x_m - want[0]).abs() <= 0.005 + 1e-9
            && (p.y_m - want[1]).abs() <= 0.005 + 1e-9
            && (p.z_m - want[2]).abs() <= 0.005 + 1e-9
    };
    assert!(close(&xs, [3_657_660.66, 255_768.55, 5_201_382.11]), "{xs:?}");
    let pv = Helmert7::from_arcsec(
        [0.0, 0.0, 4.5],
        [0.0, 0.0, 0.554],
        0.219,
        RotationConvention::PositionVector,
    );
    let cf = Helmert7::from_arcsec(
        [0.0, 0.0, 4.5],
        [0.0, 0.0, -0.554],
        0.219,
        RotationConvention::CoordinateFrame,
    );
    let want = [3_657_660.78, 255_778.43, 5_201_387.75];
    let t_pv = pv.apply(&xs);
    let t_cf = cf.apply(&xs);
    println!("EPSG 9606 example: {t_pv:?}");
    assert!(close(&t_pv, want), "{t_pv:?}");
    assert!(t_pv.distance_m(&t_cf) < 1e-9);
    assert_eq!(pv.to_convention(RotationConvention::CoordinateFrame), cf);
    // The wrong convention is visibly wrong (≈ 2·rZ·|r| ≈ 20 m off), so the sign matters.
    let wrong = Helmert7 { convention: RotationConvention::CoordinateFrame, ..pv };
    assert!(wrong.apply(&xs).distance_m(&t_pv) > 10.0);

    // Exact inverse vs EPSG's approximate reverse (parameters negated).
    let back = pv.apply_inverse(&t_pv);
    assert!(back.distance_m(&xs) < 1e-9, "{}", back.distance_m(&xs));
    let approx = pv.reversed().apply(&t_pv);
    let d = approx.distance_m(&xs);
    assert!(d < 1e-3, "approximate reverse off by {d} m");
}

/// EPSG method 9603 example (Geocentric translations, WGS 84 → ED50, North Sea):
/// XA = 3 771 793.97, YA = 140 253.34, ZA = 5 124 304.35 m with dX = +84.87, dY = +96.49,
/// dZ = +116.95 m gives XB = 3 771 878.84, YB = 140 349.83, ZB = 5 124 421.30 m.
#[test]
fn helmert_epsg_translation_example() {
    let h = Helmert7::from_arcsec(
        [84.87, 96.49, 116.95],
        [0.0; 3],
        0.0,
        RotationConvention::PositionVector,
    );
    let b = h.apply(&Ecef::new(3_771_793.97, 140_253.34, 5_124_304.35));
    assert!(b.distance_m(&Ecef::new(3_771_878.84, 140_349.83, 5_124_421.30)) < 1e-6, "{b:?}");
}

/// Round-trip tolerance of the property tests. The brief asked for 1e-9 m, but that is one
/// unit in the last place of an f64 at the Earth's radius (ulp(6.4e6 m) = 9.3e-10 m, and
/// ulp(northing ≥ 8.4e6 m) = 1.9e-9 m), so no f64 implementation can guarantee it: merely
/// storing the intermediate ECEF or grid coordinates rounds by up to half that per axis.
/// Measured over 2·10⁶ random points: ECEF round trip ≤ 4.5e-9 m, UTM round trip ≤ 4.3e-9 m.
/// (GeographicLib's own CartConvert round trip on the testdata is quoted as ≤ 3e-9 m.)
const ROUND_TRIP_TOL_M: f64 = 1e-8;

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Geodetic → ECEF → geodetic everywhere from −1 km to 400 km height, on every named
    /// ellipsoid plus a sphere and a prolate ellipsoid, within [`ROUND_TRIP_TOL_M`].
    #[test]
    fn ecef_round_trip(lat in -90.0f64..=90.0, lon in -180.0f64..180.0, h in -1000.0f64..400_000.0, which in 0usize..7) {
        let ell = [
            Ellipsoid::WGS84,
            Ellipsoid::GRS80,
            Ellipsoid::CGCS2000,
            Ellipsoid::KRASSOVSKY_1940,
            Ellipsoid::IAG_1975,
            Ellipsoid::new("sphere", 6.371e6, 0.0).unwrap(),
            Ellipsoid::new("prolate", 6.4e6, -1.0 / 100.0).unwrap(),
        ][which];
        let g = Geodetic::from_degrees(lat, lon, h);
        let e = ell.geodetic_to_ecef(&g);
        let g2 = ell.ecef_to_geodetic(&e);
        let err = geodetic_error_m(&ell, &g2, &g);
        prop_assert!(err <= ROUND_TRIP_TOL_M, "err {err} m at {g:?} -> {g2:?}");
        prop_assert!(ell.geodetic_to_ecef(&g2).distance_m(&e) <= ROUND_TRIP_TOL_M);
    }

    /// TM forward → inverse within [`ROUND_TRIP_TOL_M`] over UTM zones (±5° around the central meridian,
    /// ±84° latitude, WGS 84) and prefixed 6° Gauss–Krüger zones on CGCS2000, Krassowsky 1940,
    /// IAG 1975 and GRS 80.
    #[test]
    fn tm_round_trip(lat in -84.0f64..=84.0, dlon in -5.0f64..=5.0, zone_no in 1u8..=60, gk in proptest::bool::ANY, which in 0usize..4) {
        let (ell, zone) = if gk {
            let ell = [Ellipsoid::CGCS2000, Ellipsoid::KRASSOVSKY_1940, Ellipsoid::IAG_1975, Ellipsoid::GRS80][which];
            (ell, georef::projection::Zone::gauss_kruger(georef::projection::GkZoneWidth::SixDegree, zone_no, true).unwrap())
        } else {
            let hemi = if lat < 0.0 { Hemisphere::South } else { Hemisphere::North };
            (Ellipsoid::WGS84, Zone::utm(zone_no, hemi).unwrap())
        };
        let lon = zone.central_meridian_rad().to_degrees() + dlon;
        let g = Geodetic::from_degrees(lat, lon, 0.0);
        let p = project(&ell, &g, zone).unwrap();
        let back = unproject(&ell, &p.grid).unwrap();
        let err = geodetic_error_m(&ell, &Geodetic::new(back.lat_rad, back.lon_rad, 0.0), &g);
        prop_assert!(err <= ROUND_TRIP_TOL_M, "err {err} m");
        prop_assert!((back.convergence_rad - p.convergence_rad).abs() < 1e-14);
        prop_assert!((back.scale - p.scale).abs() < 1e-14);
    }

    /// Helmert apply → apply_inverse is exact to rounding for realistic parameter sizes.
    #[test]
    fn helmert_round_trip(
        t in proptest::array::uniform3(-500.0f64..500.0),
        r in proptest::array::uniform3(-10.0f64..10.0),
        s in -30.0f64..30.0,
        x in proptest::array::uniform3(-7.0e6f64..7.0e6),
        cf in proptest::bool::ANY,
    ) {
        let conv = if cf { RotationConvention::CoordinateFrame } else { RotationConvention::PositionVector };
        let h = Helmert7::from_arcsec(t, r, s, conv);
        let p = Ecef::new(x[0], x[1], x[2]);
        prop_assert!(h.apply_inverse(&h.apply(&p)).distance_m(&p) < 1e-8);
    }
}
