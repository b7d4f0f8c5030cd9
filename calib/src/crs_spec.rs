//! The control points' coordinate system from a short text spec (what `podctl calibrate
//! --cp-system` and `--cp-to-wgs84` take):
//!
//! * `geodetic[:ELLIPSOID]` — `lat_deg`, `lon_deg`, `h_m` columns (default `geodetic:WGS84`);
//! * `utm:ZONE{N|S}[:ELLIPSOID]` — `northing_m`, `easting_m`, `h_m` (e.g. `utm:50N`);
//! * `gk3:ZONE[:prefixed][:ELLIPSOID]`, `gk6:…` — Gauss–Krüger 3° / 6° zones as used with
//!   Beijing 54, Xi'an 80 and CGCS2000 (e.g. `gk3:38:XIAN80`); `prefixed` when the easting
//!   carries the zone number in front.
//!
//! Ellipsoid names are [`ellipsoid_by_name`]'s. The datum shift to WGS84 is a seven-parameter
//! Helmert transformation given as `tx,ty,tz,rx,ry,rz,ds[,pv|cf]`: metres, arc-seconds, ppm,
//! and the rotation convention (`pv` position vector, EPSG 9606 — the default, PROJ's
//! `+towgs84`; `cf` coordinate frame, EPSG 9607).

use georef::helmert::{Helmert7, RotationConvention};
use georef::projection::{GkZoneWidth, Hemisphere, Zone};

use crate::error::CalibError;
use crate::io::{CoordinateSystem, ellipsoid_by_name};

fn bad(spec: &str, why: impl std::fmt::Display) -> CalibError {
    CalibError::Input(format!("coordinate system {spec:?}: {why}"))
}

/// Parses a coordinate-system spec (see the module doc) with an optional Helmert spec.
pub fn parse_coordinate_system(
    spec: &str,
    to_wgs84: Option<&str>,
) -> Result<CoordinateSystem, CalibError> {
    let helmert = to_wgs84.map(parse_helmert).transpose()?;
    let parts: Vec<&str> = spec.split(':').map(str::trim).collect();
    let ellipsoid = |rest: &[&str]| match rest {
        [] => Ok(georef::Ellipsoid::WGS84),
        [name] => ellipsoid_by_name(name),
        _ => Err(bad(spec, "too many fields")),
    };
    match parts.as_slice() {
        [kind, rest @ ..] if kind.eq_ignore_ascii_case("geodetic") => {
            Ok(CoordinateSystem::Geodetic { ellipsoid: ellipsoid(rest)?, to_wgs84: helmert })
        }
        [kind, zone, rest @ ..] if kind.eq_ignore_ascii_case("utm") => {
            let (num, hemi) = zone.split_at(zone.len().saturating_sub(1));
            let hemisphere = match hemi {
                "N" | "n" => Hemisphere::North,
                "S" | "s" => Hemisphere::South,
                _ => return Err(bad(spec, "UTM zone needs N or S, e.g. utm:50N")),
            };
            let number: u8 = num.parse().map_err(|_| bad(spec, "zone is not a number"))?;
            let zone = Zone::utm(number, hemisphere).map_err(|e| bad(spec, e))?;
            Ok(CoordinateSystem::Grid { ellipsoid: ellipsoid(rest)?, zone, to_wgs84: helmert })
        }
        [kind, zone, rest @ ..]
            if kind.eq_ignore_ascii_case("gk3") || kind.eq_ignore_ascii_case("gk6") =>
        {
            let width = if kind.eq_ignore_ascii_case("gk3") {
                GkZoneWidth::ThreeDegree
            } else {
                GkZoneWidth::SixDegree
            };
            let number: u8 = zone.parse().map_err(|_| bad(spec, "zone is not a number"))?;
            let (prefixed, rest) = match rest {
                [p, r @ ..] if p.eq_ignore_ascii_case("prefixed") => (true, r),
                r => (false, r),
            };
            let zone = Zone::gauss_kruger(width, number, prefixed).map_err(|e| bad(spec, e))?;
            Ok(CoordinateSystem::Grid { ellipsoid: ellipsoid(rest)?, zone, to_wgs84: helmert })
        }
        _ => Err(bad(spec, "expected geodetic[:ELL], utm:ZONE{N|S}[:ELL] or gk3|gk6:ZONE[:ELL]")),
    }
}

/// Parses `tx,ty,tz,rx,ry,rz,ds[,pv|cf]` (m, arc-seconds, ppm).
pub fn parse_helmert(spec: &str) -> Result<Helmert7, CalibError> {
    let f: Vec<&str> = spec.split(',').map(str::trim).collect();
    let err = |why: &str| CalibError::Input(format!("datum shift {spec:?}: {why}"));
    if f.len() != 7 && f.len() != 8 {
        return Err(err("give tx,ty,tz (m), rx,ry,rz (arc-seconds), ds (ppm)[,pv|cf]"));
    }
    let mut v = [0.0f64; 7];
    for (k, s) in f.iter().take(7).enumerate() {
        v[k] = s.parse().map_err(|_| err(&format!("{s:?} is not a number")))?;
        if !v[k].is_finite() {
            return Err(err(&format!("{s:?} is not finite")));
        }
    }
    let convention = match f.get(7).copied() {
        None | Some("pv") => RotationConvention::PositionVector,
        Some("cf") => RotationConvention::CoordinateFrame,
        Some(o) => return Err(err(&format!("convention {o:?}: pv or cf"))),
    };
    Ok(Helmert7::from_arcsec([v[0], v[1], v[2]], [v[3], v[4], v[5]], v[6], convention))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_bad_ones_say_why() {
        assert!(matches!(
            parse_coordinate_system("geodetic", None),
            Ok(CoordinateSystem::Geodetic { to_wgs84: None, .. })
        ));
        let Ok(CoordinateSystem::Grid { zone, ellipsoid, to_wgs84: Some(h) }) =
            parse_coordinate_system("gk3:38:XIAN80", Some("1,2,3,0.5,0,0,2,cf"))
        else {
            panic!("gk3 spec")
        };
        assert_eq!(ellipsoid, georef::Ellipsoid::IAG_1975);
        assert!(matches!(zone, Zone::GaussKruger { number: 38, prefixed: false, .. }));
        assert_eq!(h.convention, RotationConvention::CoordinateFrame);
        assert!(matches!(
            parse_coordinate_system("utm:50N", None),
            Ok(CoordinateSystem::Grid { zone: Zone::Utm { number: 50, .. }, .. })
        ));
        for (s, needle) in [
            ("utm:50", "N or S"),
            ("utm:61N", "61"),
            ("gk3:x", "not a number"),
            ("mercator", "expected"),
            ("geodetic:MARS", "unknown ellipsoid"),
        ] {
            let e = parse_coordinate_system(s, None).unwrap_err().to_string();
            assert!(e.contains(needle), "{s}: {e}");
        }
        assert!(parse_helmert("1,2,3").unwrap_err().to_string().contains("tx,ty,tz"));
        assert!(parse_helmert("1,2,3,4,5,6,x").unwrap_err().to_string().contains("\"x\""));
        assert!(parse_helmert("1,2,3,4,5,6,7,zz").unwrap_err().to_string().contains("pv or cf"));
    }
}
