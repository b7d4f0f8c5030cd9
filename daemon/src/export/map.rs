//! Map exports of a recording: RFC 7946 GeoJSON and OGC KML 2.2 (Google Earth).
//!
//! What is drawn:
//!
//! * **exposure centres** — a Point per exported EO (the perspective centre), with the frame,
//!   image name, GPS time and position σ as properties;
//! * **image footprints** — a Polygon per exported EO: the four outer corners of the sensor
//!   (pixel edges at −0.5 and size − 0.5) located on the `[target]` surface of the recording's
//!   configuration (constant ellipsoidal height, or sea level = geoid + tide on the recorded
//!   grid) with [`pixel_on_surface`], the same intersection `?LOCATE` uses; property `surface`
//!   names it (`surface_height_m` is the constant height, `null` for other surfaces). Needs
//!   the camera and `[target]` of the recorded configuration; without them no footprints;
//! * **located targets** — a Point per `/target` message of the recording, and its
//!   **95 % horizontal error ellipse**: a 72-vertex polygon of the ellipse `xᵀ C⁻¹ x = 5.991`
//!   (χ² with 2 degrees of freedom at 95 %, i.e. 2.4477 σ along each principal axis), C the 2×2
//!   north/east covariance. C is the target's recorded covariance (`cov_neu_m2`); for
//!   recordings made before targets carried it, the full covariance of georef's
//!   [`locate_with_covariance`] re-run for the request (its EO from the recording, the
//!   recorded camera and `[target]` surface) when that reproduces the recorded point within 1 mm;
//!   otherwise the recorded north/east σ's with no correlation (property `covariance`
//!   says which: `"full"` or `"diagonal"`).
//!
//! Coordinates are WGS 84 longitude, latitude (degrees, 9 decimals) and ellipsoidal height (m).
//! GeoJSON: one FeatureCollection, positions `[lon, lat, h]` (RFC 7946 §3.1.1), polygon rings
//! closed and counter-clockwise (§3.1.6), each feature's property `kind` one of `exposure`,
//! `footprint`, `target`, `target_ellipse`. KML: a Document with one Folder per kind; KML
//! heights are above mean sea level, so every geometry is `clampToGround` and the ellipsoidal
//! heights are carried in ExtendedData.

use std::fmt::Write as _;
use std::sync::Arc;

use georef::attitude::ecef_from_ned;
use georef::camera::CameraModel;
use georef::intersect::{Ellipsoid, ecef_to_geodetic};
use georef::surface::{SurfaceKind, TargetSurface};
use nalgebra::{Matrix2, SMatrix, Vector3};
use podd_core::locate::{Target, TargetConfig, pixel_on_surface, pixel_with_covariance};
use protocols::novatel::header::WEEK_NS;
use serde_json::{Value, json};

use super::formats::{ExportOptions, image_name};
use super::pose::{ExportEo, ExportError};

/// χ²(2 dof) at 95 %: the squared Mahalanobis radius of the 95 % horizontal ellipse.
pub const CHI2_2DOF_95: f64 = 5.991_464_547_107_979;

/// Vertices of an error-ellipse polygon (the ring closes with a 73rd, equal to the first).
pub const ELLIPSE_VERTICES: usize = 72;

/// The surface footprints and target covariances are computed on: the recorded camera and
/// `[target]`.
#[derive(Debug, Clone)]
pub struct Surface {
    /// Interior orientation.
    pub camera: CameraModel,
    /// The `[target]` σ's.
    pub target: TargetConfig,
    /// The `[target]` surface (its grid loaded: [`crate::service::config::target_surface`]).
    pub surface: Arc<dyn TargetSurface>,
}

impl Surface {
    /// The constant height of an ellipsoid-height surface (`None` for other surfaces).
    fn constant_height_m(&self) -> Option<f64> {
        (self.surface.kind() == SurfaceKind::Ellipsoid).then_some(self.target.height_m)
    }
}

/// What a map export draws.
#[derive(Debug, Clone, Default)]
pub struct MapData {
    /// Exposures (all, degraded included; [`ExportOptions::include_degraded`] filters).
    pub eos: Vec<ExportEo>,
    /// Located targets (`/target`).
    pub targets: Vec<Target>,
    /// Camera and surface, when the recording carries its configuration.
    pub surface: Option<Surface>,
    /// The daemon's HEALTH reports (`/health`), with their log time (UTC ns) and host time.
    pub health: Vec<RecordedHealth>,
}

/// One recorded HEALTH report.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedHealth {
    /// MCAP log time: UTC ns for the daemon's recordings.
    pub log_time_ns: u64,
    /// Host `CLOCK_MONOTONIC` time of the report, ns.
    pub host_ns: i64,
    /// The report as the socket sent it.
    pub health: crate::service::gpsd_json::Health,
}

/// A 95 % horizontal error ellipse.
#[derive(Debug, Clone, PartialEq)]
pub struct Ellipse {
    /// Semi-major axis, m.
    pub semi_major_m: f64,
    /// Semi-minor axis, m.
    pub semi_minor_m: f64,
    /// Bearing of the major axis from true north, clockwise, deg in [0, 180).
    pub major_bearing_deg: f64,
    /// Whether the full north/east covariance was used (else the σ's, uncorrelated).
    pub full_covariance: bool,
    /// Closed ring (lon deg, lat deg, h m), counter-clockwise.
    pub ring: Vec<[f64; 3]>,
}

fn geodetic_deg(p: &Vector3<f64>) -> [f64; 3] {
    let (lat, lon, h) = ecef_to_geodetic(&Ellipsoid::WGS84, p);
    [lon.to_degrees(), lat.to_degrees(), h]
}

/// Makes a closed ring counter-clockwise in (lon, lat) (RFC 7946 right-hand rule).
fn close_ccw(mut ring: Vec<[f64; 3]>) -> Vec<[f64; 3]> {
    let n = ring.len();
    let area2: f64 = (0..n)
        .map(|i| {
            let (a, b) = (ring[i], ring[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum();
    if area2 < 0.0 {
        ring.reverse();
    }
    if let Some(&first) = ring.first() {
        ring.push(first);
    }
    ring
}

/// The footprint of an exposure on the surface: the ground points of the sensor's corners
/// (top-left, top-right, bottom-right, bottom-left) as a closed counter-clockwise ring, or
/// `None` when a corner ray misses the surface (camera below it, or looking above the horizon).
pub fn footprint(eo: &ExportEo, surface: &Surface) -> Option<Vec<[f64; 3]>> {
    let c = &surface.camera;
    let (w, h) = (f64::from(c.width_px) - 0.5, f64::from(c.height_px) - 0.5);
    let pose = eo.pose();
    let mut ring = Vec::with_capacity(5);
    for (u, v) in [(-0.5, -0.5), (w, -0.5), (w, h), (-0.5, h)] {
        let hit = pixel_on_surface(c, &pose, &*surface.surface, u, v).ok()?;
        ring.push(geodetic_deg(&hit.point_ecef_m));
    }
    Some(close_ccw(ring))
}

/// The 95 % ellipse of a 2×2 north/east covariance (m²) centred on `centre_ecef_m`.
pub fn ellipse(centre_ecef_m: &Vector3<f64>, cov_ne_m2: &Matrix2<f64>, full: bool) -> Ellipse {
    let (lat, lon, _) = ecef_to_geodetic(&Ellipsoid::WGS84, centre_ecef_m);
    let ecef_from_ned = ecef_from_ned(lat, lon);
    let eig = cov_ne_m2.symmetric_eigen();
    let (i_max, i_min) = if eig.eigenvalues[0] >= eig.eigenvalues[1] { (0, 1) } else { (1, 0) };
    let k = CHI2_2DOF_95.sqrt();
    let a = k * eig.eigenvalues[i_max].max(0.0).sqrt();
    let b = k * eig.eigenvalues[i_min].max(0.0).sqrt();
    let major = eig.eigenvectors.column(i_max).into_owned();
    let minor = eig.eigenvectors.column(i_min).into_owned();
    // Bearing of (north, east) = atan2(east, north).
    let bearing = major[1].atan2(major[0]).to_degrees().rem_euclid(180.0);
    let ring = (0..ELLIPSE_VERTICES)
        .map(|i| {
            let t = std::f64::consts::TAU * i as f64 / ELLIPSE_VERTICES as f64;
            let ne = major * (a * t.cos()) + minor * (b * t.sin());
            geodetic_deg(&(centre_ecef_m + ecef_from_ned * Vector3::new(ne[0], ne[1], 0.0)))
        })
        .collect();
    Ellipse {
        semi_major_m: a,
        semi_minor_m: b,
        major_bearing_deg: bearing,
        full_covariance: full,
        ring: close_ccw(ring),
    }
}

/// The 95 % ellipse of a target: its recorded north/east covariance (`cov_neu_m2`, recorded
/// since 2026-12), else the full covariance re-computed from its EO when possible (see the
/// module docs), else its σ's.
pub fn target_ellipse(t: &Target, eos: &[ExportEo], surface: Option<&Surface>) -> Ellipse {
    let centre = Vector3::from(t.ecef_m);
    let [nn, ne, _, ee, _, _] = t.cov_neu_m2;
    if nn > 0.0 && ee > 0.0 {
        return ellipse(&centre, &Matrix2::new(nn, ne, ne, ee), true);
    }
    let full = surface.and_then(|s| {
        let eo = eos.iter().rev().find(|e| e.frame == t.frame)?;
        let cov = SMatrix::<f64, 6, 6>::from_fn(|r, c| eo.covariance[r][c]);
        let (_, p) = pixel_with_covariance(
            &s.camera,
            &eo.pose(),
            &cov,
            &*s.surface,
            s.target.pixel_sigma_px,
            t.u,
            t.v,
        )
        .ok()?;
        ((p.point_ecef_m - centre).norm() < 1e-3)
            .then(|| p.covariance_ned_m2.fixed_view::<2, 2>(0, 0).into_owned())
    });
    match full {
        Some(c) => ellipse(&centre, &c, true),
        None => {
            let [n, e, _] = t.sigma_neu_m;
            ellipse(&centre, &Matrix2::new(n * n, 0.0, 0.0, e * e), false)
        }
    }
}

fn r9(x: f64) -> f64 {
    (x * 1e9).round() / 1e9
}

fn r3(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}

fn pos(p: [f64; 3]) -> Value {
    json!([r9(p[0]), r9(p[1]), r3(p[2])])
}

fn exposures<'a>(d: &'a MapData, opts: &ExportOptions) -> Vec<&'a ExportEo> {
    d.eos.iter().filter(|e| opts.include_degraded || !e.degraded).collect()
}

fn centre_deg(e: &ExportEo) -> [f64; 3] {
    let (lat, lon, h) = e.geodetic();
    [lon.to_degrees(), lat.to_degrees(), h]
}

fn gps_week_sow(ns: i64) -> (i64, f64) {
    (ns.div_euclid(WEEK_NS), ns.rem_euclid(WEEK_NS) as f64 * 1e-9)
}

/// RFC 7946 GeoJSON of `d` (see the module docs).
pub fn geojson(d: &MapData, opts: &ExportOptions) -> Result<String, ExportError> {
    let eos = exposures(d, opts);
    if eos.is_empty() {
        return Err(ExportError::Empty);
    }
    let mut features = Vec::new();
    for e in &eos {
        let (week, sow) = gps_week_sow(e.mid_gps_ns);
        let [sn, se, sd] = e.position_sigma_ned_m;
        let image = image_name(&opts.image_name, e.frame);
        features.push(json!({
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": pos(centre_deg(e))},
            "properties": {
                "kind": "exposure", "frame": e.frame, "image": image,
                "mid_gps_ns": e.mid_gps_ns, "gps_week": week, "gps_sow_s": sow,
                "sigma_north_m": sn, "sigma_east_m": se, "sigma_down_m": sd,
                "degraded": e.degraded,
            },
        }));
        if let Some(ring) = d.surface.as_ref().and_then(|s| footprint(e, s)) {
            features.push(json!({
                "type": "Feature",
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [ring.into_iter().map(pos).collect::<Vec<_>>()],
                },
                "properties": {
                    "kind": "footprint", "frame": e.frame, "image": image,
                    "mid_gps_ns": e.mid_gps_ns,
                    "surface": d.surface.as_ref().map(|s| s.surface.kind().name()),
                    "surface_height_m": d.surface.as_ref().and_then(Surface::constant_height_m),
                    "degraded": e.degraded,
                },
            }));
        }
    }
    for t in &d.targets {
        let el = target_ellipse(t, &d.eos, d.surface.as_ref());
        let [sn, se, su] = t.sigma_neu_m;
        features.push(json!({
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": pos([t.lon, t.lat, t.alt_hae])},
            "properties": {
                "kind": "target", "frame": t.frame, "u_px": t.u, "v_px": t.v,
                "sigma_north_m": sn, "sigma_east_m": se, "sigma_up_m": su,
                "range_m": t.range_m, "degraded": t.degraded,
            },
        }));
        features.push(json!({
            "type": "Feature",
            "geometry": {
                "type": "Polygon",
                "coordinates": [el.ring.iter().copied().map(pos).collect::<Vec<_>>()],
            },
            "properties": {
                "kind": "target_ellipse", "frame": t.frame, "u_px": t.u, "v_px": t.v,
                "confidence": 0.95, "semi_major_m": el.semi_major_m,
                "semi_minor_m": el.semi_minor_m, "major_bearing_deg": el.major_bearing_deg,
                "covariance": if el.full_covariance { "full" } else { "diagonal" },
            },
        }));
    }
    let fc = json!({"type": "FeatureCollection", "features": features});
    let mut s = serde_json::to_string_pretty(&fc).map_err(|e| ExportError::Read(e.to_string()))?;
    s.push('\n');
    Ok(s)
}

fn xml_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c => o.push(c),
        }
    }
    o
}

fn kml_coords(points: &[[f64; 3]]) -> String {
    points
        .iter()
        .map(|p| format!("{:.9},{:.9},{:.3}", p[0], p[1], p[2]))
        .collect::<Vec<_>>()
        .join(" ")
}

fn kml_data(s: &mut String, fields: &[(&str, String)]) {
    s.push_str("<ExtendedData>");
    for (k, v) in fields {
        let _ = write!(s, "<Data name=\"{k}\"><value>{}</value></Data>", xml_escape(v));
    }
    s.push_str("</ExtendedData>");
}

fn kml_polygon(s: &mut String, ring: &[[f64; 3]]) {
    let _ = write!(
        s,
        "<Polygon><altitudeMode>clampToGround</altitudeMode><outerBoundaryIs><LinearRing>\
         <coordinates>{}</coordinates></LinearRing></outerBoundaryIs></Polygon>",
        kml_coords(ring)
    );
}

fn kml_point(s: &mut String, p: [f64; 3]) {
    let _ = write!(
        s,
        "<Point><altitudeMode>clampToGround</altitudeMode><coordinates>{}</coordinates></Point>",
        kml_coords(&[p])
    );
}

/// OGC KML 2.2 of `d` (see the module docs).
pub fn kml(d: &MapData, opts: &ExportOptions) -> Result<String, ExportError> {
    let eos = exposures(d, opts);
    if eos.is_empty() {
        return Err(ExportError::Empty);
    }
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str("<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n<Document>\n");
    s.push_str("<name>podd export</name>\n");
    s.push_str(
        "<Style id=\"footprint\"><LineStyle><color>ff00ffff</color><width>1</width></LineStyle>\
         <PolyStyle><color>3300ffff</color></PolyStyle></Style>\n\
         <Style id=\"ellipse\"><LineStyle><color>ff0000ff</color><width>2</width></LineStyle>\
         <PolyStyle><fill>0</fill></PolyStyle></Style>\n",
    );
    s.push_str("<Folder><name>Exposures</name>\n");
    for e in &eos {
        let (week, sow) = gps_week_sow(e.mid_gps_ns);
        let [sn, se, sd] = e.position_sigma_ned_m;
        let c = centre_deg(e);
        let _ = write!(
            s,
            "<Placemark><name>{}</name>",
            xml_escape(&image_name(&opts.image_name, e.frame))
        );
        kml_data(
            &mut s,
            &[
                ("frame", e.frame.to_string()),
                ("mid_gps_ns", e.mid_gps_ns.to_string()),
                ("gps_week", week.to_string()),
                ("gps_sow_s", format!("{sow:.9}")),
                ("height_ellipsoid_m", format!("{:.3}", c[2])),
                ("sigma_north_m", format!("{sn:.4}")),
                ("sigma_east_m", format!("{se:.4}")),
                ("sigma_down_m", format!("{sd:.4}")),
                ("degraded", e.degraded.to_string()),
            ],
        );
        kml_point(&mut s, c);
        s.push_str("</Placemark>\n");
    }
    s.push_str("</Folder>\n");
    if let Some(surface) = &d.surface {
        s.push_str("<Folder><name>Footprints</name>\n");
        for e in &eos {
            if let Some(ring) = footprint(e, surface) {
                let _ = write!(
                    s,
                    "<Placemark><name>{}</name><styleUrl>#footprint</styleUrl>",
                    xml_escape(&image_name(&opts.image_name, e.frame))
                );
                let mut fields = vec![
                    ("frame", e.frame.to_string()),
                    ("surface", surface.surface.kind().name().to_string()),
                ];
                if let Some(h) = surface.constant_height_m() {
                    fields.push(("surface_height_m", format!("{h:.3}")));
                }
                kml_data(&mut s, &fields);
                kml_polygon(&mut s, &ring);
                s.push_str("</Placemark>\n");
            }
        }
        s.push_str("</Folder>\n");
    }
    if !d.targets.is_empty() {
        s.push_str("<Folder><name>Targets</name>\n");
        for t in &d.targets {
            let [sn, se, su] = t.sigma_neu_m;
            let _ =
                write!(s, "<Placemark><name>target frame {} ({}, {})</name>", t.frame, t.u, t.v);
            kml_data(
                &mut s,
                &[
                    ("frame", t.frame.to_string()),
                    ("height_ellipsoid_m", format!("{:.3}", t.alt_hae)),
                    ("sigma_north_m", format!("{sn:.4}")),
                    ("sigma_east_m", format!("{se:.4}")),
                    ("sigma_up_m", format!("{su:.4}")),
                    ("degraded", t.degraded.to_string()),
                ],
            );
            kml_point(&mut s, [t.lon, t.lat, t.alt_hae]);
            s.push_str("</Placemark>\n");
            let el = target_ellipse(t, &d.eos, d.surface.as_ref());
            let _ = write!(
                s,
                "<Placemark><name>95 % ellipse, frame {}</name><styleUrl>#ellipse</styleUrl>",
                t.frame
            );
            kml_data(
                &mut s,
                &[
                    ("confidence", "0.95".into()),
                    ("semi_major_m", format!("{:.4}", el.semi_major_m)),
                    ("semi_minor_m", format!("{:.4}", el.semi_minor_m)),
                    ("major_bearing_deg", format!("{:.2}", el.major_bearing_deg)),
                    ("covariance", if el.full_covariance { "full" } else { "diagonal" }.into()),
                ],
            );
            kml_polygon(&mut s, &el.ring);
            s.push_str("</Placemark>\n");
        }
        s.push_str("</Folder>\n");
    }
    s.push_str("</Document>\n</kml>\n");
    Ok(s)
}
