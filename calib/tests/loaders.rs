//! CSV loaders: control points in a declared coordinate system against an independent
//! reference vector, observations in both pixel conventions, and clear errors on bad input.

#![allow(clippy::unwrap_used)]

use calib::io::{
    CoordinateSystem, PixelOrigin, ellipsoid_by_name, parse_control_points, parse_exposures,
    parse_observations,
};
use calib::{CalibError, PointRole};
use georef::Ellipsoid;
use georef::projection::{Hemisphere, Zone};
use nalgebra::Vector3;

/// JuliaGeo/Geodesy.jl test/conversion.jl (copied into testdata/geodesy/
/// upstream_fixed_geodesy_vectors.txt): lat 42.3673, lon −71.0960, h 0 on WGS84 is
/// ECEF (1529073.1560519305, −4465040.019013103, 4275835.339260307) and UTM 19N
/// (327412.48528248386, 4692686.244318043).
const ECEF: [f64; 3] = [1529073.1560519305, -4465040.019013103, 4275835.339260307];

#[test]
fn grid_and_geodetic_control_points_match_the_reference_vector() {
    let grid =
        "id,easting_m,northing_m,h_m,role\nA,327412.48528248386,4692686.244318043,0.0,check\n";
    let sys = CoordinateSystem::Grid {
        ellipsoid: ellipsoid_by_name("WGS84").unwrap(),
        zone: Zone::utm(19, Hemisphere::North).unwrap(),
        to_wgs84: None,
    };
    let p = parse_control_points("grid.csv", grid, &sys, [0.01; 3], PointRole::Control).unwrap();
    assert_eq!(p[0].role, PointRole::Check);
    assert!((p[0].ecef_m - Vector3::from(ECEF)).norm() < 1e-3, "{:?}", p[0].ecef_m);

    let geo = "# surveyed\nid,lat_deg,lon_deg,h_m,sigma_e_m,sigma_n_m,sigma_u_m\nA,42.3673,-71.0960,0.0,0.01,0.02,0.03\n";
    let sys = CoordinateSystem::Geodetic { ellipsoid: Ellipsoid::WGS84, to_wgs84: None };
    let p = parse_control_points("geo.csv", geo, &sys, [0.0; 3], PointRole::Control).unwrap();
    assert!((p[0].ecef_m - Vector3::from(ECEF)).norm() < 1e-6);
    assert_eq!(p[0].sigma_enu_m, [0.01, 0.02, 0.03]);
    assert_eq!(ellipsoid_by_name("Xian80").unwrap(), Ellipsoid::IAG_1975);
    assert!(ellipsoid_by_name("Mars").is_err());
}

#[test]
fn observations_in_both_pixel_conventions() {
    let text =
        "exposure,point_id,u_true_px,v_true_px,u_obs_px,v_obs_px\n3,CP001,10.0,20.0,10.5,20.5\n";
    let c = parse_observations("o.csv", text, 0.5, PixelOrigin::Corner).unwrap();
    assert_eq!((c[0].exposure, c[0].u_px, c[0].v_px, c[0].sigma_px), (3, 10.0, 20.0, 0.5));
    let text = "exposure,point_id,u_px,v_px,sigma_px\n3,CP001,10.0,20.0,0.3\n";
    let c = parse_observations("o.csv", text, 0.5, PixelOrigin::Centre).unwrap();
    assert_eq!((c[0].u_px, c[0].sigma_px), (10.0, 0.3));
}

#[test]
fn bad_input_is_a_clear_error() {
    let text = "exposure,point_id,u_px,v_px\n1,A,1,2\n2,B,x,2\n";
    match parse_observations("o.csv", text, 0.5, PixelOrigin::Centre) {
        Err(CalibError::Csv { line, msg, .. }) => {
            assert_eq!(line, 3);
            assert!(msg.contains("\"x\""), "{msg}");
        }
        other => panic!("{other:?}"),
    }
    let missing =
        parse_observations("o.csv", "exposure,u_px,v_px\n1,1,2\n", 0.5, PixelOrigin::Centre);
    assert!(matches!(missing, Err(CalibError::Csv { line: 1, .. })));
    let short = parse_exposures("e.csv", "id,mid_gps_ns\n1,2\n");
    assert!(matches!(short, Err(CalibError::Csv { line: 1, .. })));
    assert!(parse_observations("o.csv", "", 0.5, PixelOrigin::Centre).is_err());
    let truncated = parse_observations(
        "o.csv",
        "exposure,point_id,u_px,v_px\n1,A,1\n",
        0.5,
        PixelOrigin::Centre,
    );
    assert!(matches!(truncated, Err(CalibError::Csv { line: 2, .. })));
}
