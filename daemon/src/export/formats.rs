//! Per-exposure camera positions and orientations in the layouts photogrammetry tools
//! document. Angles in degrees, geographic coordinates in decimal degrees (9 decimals,
//! ~0.1 mm), heights in metres above the WGS84 ellipsoid (mm).
//!
//! | format | layout (source) | angles |
//! |---|---|---|
//! | [`Format::Odm`] | ODM `geo.txt`: first line the projection (`EPSG:4326`), then space-separated `image_name geo_x geo_y geo_z yaw pitch roll horz_accuracy vert_accuracy` with x = longitude, y = latitude (OpenDroneMap docs, "Image geolocation files") | camera yaw/pitch/roll in ODM's convention (`opendm/geo.py` reads columns 5–7 as yaw, pitch, roll in degrees; nadir with the image top north = 0, 0, 0 — see [`super::pose`]) |
//! | [`Format::Pix4d`] | Pix4D image geolocation and orientation file: no header (a `#` comment line is allowed), comma-separated `imagename, latitude, longitude, altitude, omega, phi, kappa, horizontal accuracy, vertical accuracy` — for WGS84 (EPSG:4326) the coordinate order is the CRS axis order, latitude first (Pix4D docs, "image geolocation and orientation import format") | ω/φ/κ, local ENU (true north) |
//! | [`Format::Metashape`] | Metashape reference CSV, for *Import Reference* with columns label, X = longitude, Y = latitude, Z = altitude, rotation as *Omega, Phi, Kappa*, then X/Y/Z accuracy; a `#` comment header names the columns | ω/φ/κ, local ENU (true north) |
//! | [`Format::Applanix`] | Applanix EO text as ArcGIS documents the POSPac export: the line `(position in Meters, orientation in Degrees, lat, long in Deg)`, a column-name line, then tab-separated `ID, # EVENT, TIME(s), EASTING, NORTHING, ELLIPSOID HEIGHT, OMEGA, PHI, KAPPA, LAT, LONG`; easting/northing in the UTM zone (WGS84) of the first exposure, TIME = GPS seconds of week | ω/φ/κ, UTM grid frame (grid north) |
//!
//! Frames and angle definitions: [`super::pose`]. Degraded EOs are skipped unless asked for.

use std::fmt::Write as _;

use georef::projection::{Hemisphere, Zone};
use protocols::novatel::header::WEEK_NS;

use super::pose::{ExportEo, ExportError, utm_for};

/// An export layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// OpenDroneMap `geo.txt`.
    Odm,
    /// Pix4D image geolocation/orientation CSV.
    Pix4d,
    /// Agisoft Metashape reference CSV.
    Metashape,
    /// Applanix (POSPac) EO text.
    Applanix,
    /// RFC 7946 GeoJSON (see [`super::map`]).
    Geojson,
    /// OGC KML 2.2 (see [`super::map`]).
    Kml,
    /// (Geo)Parquet tables in a folder (see [`super::columnar`]).
    Parquet,
    /// MISB ST 0601 KLV packets back to back (see [`super::klv`]).
    Klv,
    /// MPEG-TS with one asynchronous KLV stream (see [`super::klv`]).
    Ts,
    /// MPEG-TS with one synchronous KLV stream (see [`super::klv`]).
    TsSync,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s.to_ascii_lowercase().as_str() {
            "odm" => Format::Odm,
            "pix4d" => Format::Pix4d,
            "metashape" => Format::Metashape,
            "applanix" => Format::Applanix,
            "geojson" => Format::Geojson,
            "kml" => Format::Kml,
            "parquet" => Format::Parquet,
            "klv" => Format::Klv,
            "ts" => Format::Ts,
            "ts-sync" => Format::TsSync,
            _ => {
                return Err(format!(
                    "unknown export format `{s}` (odm, pix4d, metashape, applanix, geojson, kml, parquet, klv, ts, ts-sync)"
                ));
            }
        })
    }
}

impl Format {
    /// The file name tools look for or the usual one.
    pub fn default_file_name(self) -> &'static str {
        match self {
            Format::Odm => "geo.txt",
            Format::Pix4d => "pix4d_geolocation.csv",
            Format::Metashape => "metashape_reference.csv",
            Format::Applanix => "applanix_eo.txt",
            Format::Geojson => "exposures.geojson",
            Format::Kml => "exposures.kml",
            Format::Parquet => "parquet",
            Format::Klv => "exposures.klv",
            Format::Ts | Format::TsSync => "exposures.ts",
        }
    }
}

/// Export options.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportOptions {
    /// Image name pattern: `{frame}` is replaced by the frame number, `{frame:0N}` by the frame
    /// number zero-padded to N digits.
    pub image_name: String,
    /// Also export EOs the engine flagged degraded.
    pub include_degraded: bool,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self { image_name: "frame_{frame:06}.jpg".into(), include_degraded: false }
    }
}

/// The image name of a frame under a pattern (see [`ExportOptions::image_name`]).
pub fn image_name(pattern: &str, frame: u64) -> String {
    let mut out = String::new();
    let mut rest = pattern;
    while let Some(i) = rest.find("{frame") {
        out.push_str(&rest[..i]);
        let tail = &rest[i + 6..];
        match tail.find('}') {
            Some(j) => {
                let spec = &tail[..j];
                let width = spec.strip_prefix(":0").and_then(|w| w.parse::<usize>().ok());
                match (spec, width) {
                    ("", _) => {
                        let _ = write!(out, "{frame}");
                    }
                    (_, Some(w)) => {
                        let _ = write!(out, "{frame:0w$}");
                    }
                    _ => out.push_str(&rest[i..i + 6 + j + 1]),
                }
                rest = &tail[j + 1..];
            }
            None => {
                out.push_str(&rest[i..]);
                rest = "";
            }
        }
    }
    out.push_str(rest);
    out
}

fn deg(r: f64) -> f64 {
    r.to_degrees()
}

/// EPSG code of a WGS84 UTM zone.
pub fn utm_epsg(zone: &Zone) -> Option<u32> {
    match zone {
        Zone::Utm { number, hemisphere: Hemisphere::North } => Some(32600 + u32::from(*number)),
        Zone::Utm { number, hemisphere: Hemisphere::South } => Some(32700 + u32::from(*number)),
        _ => None,
    }
}

/// Write `eos` in one of the tabular formats (`Odm`, `Pix4d`, `Metashape`, `Applanix`); the map
/// formats are written by [`super::map`] (`podd::export::export` dispatches).
pub fn export_table(
    format: Format,
    eos: &[ExportEo],
    opts: &ExportOptions,
) -> Result<String, ExportError> {
    let eos: Vec<&ExportEo> = eos.iter().filter(|e| opts.include_degraded || !e.degraded).collect();
    let first = eos.first().ok_or(ExportError::Empty)?;
    let mut s = String::new();
    match format {
        Format::Odm => {
            s.push_str("EPSG:4326\n");
            for e in &eos {
                let (lat, lon, h) = e.geodetic();
                let [y, p, r] = e.odm_yaw_pitch_roll_rad();
                let (ah, av) = e.accuracy_m();
                let _ = writeln!(
                    s,
                    "{} {:.9} {:.9} {:.3} {:.6} {:.6} {:.6} {:.3} {:.3}",
                    image_name(&opts.image_name, e.frame),
                    deg(lon),
                    deg(lat),
                    h,
                    deg(y),
                    deg(p),
                    deg(r),
                    ah,
                    av
                );
            }
        }
        Format::Pix4d => {
            s.push_str("#imagename,latitude,longitude,altitude,omega,phi,kappa,accuracy_horz,accuracy_vert\n");
            for e in &eos {
                let (lat, lon, h) = e.geodetic();
                let [o, p, k] = e.opk_enu_rad();
                let (ah, av) = e.accuracy_m();
                let _ = writeln!(
                    s,
                    "{},{:.9},{:.9},{:.3},{:.6},{:.6},{:.6},{:.3},{:.3}",
                    image_name(&opts.image_name, e.frame),
                    deg(lat),
                    deg(lon),
                    h,
                    deg(o),
                    deg(p),
                    deg(k),
                    ah,
                    av
                );
            }
        }
        Format::Metashape => {
            s.push_str(METASHAPE_HEADER);
            for e in &eos {
                let (lat, lon, h) = e.geodetic();
                let [o, p, k] = e.opk_enu_rad();
                let [sn, se, sd] = e.position_sigma_ned_m;
                let _ = writeln!(
                    s,
                    "{},{:.9},{:.9},{:.3},{:.6},{:.6},{:.6},{:.3},{:.3},{:.3}",
                    image_name(&opts.image_name, e.frame),
                    deg(lon),
                    deg(lat),
                    h,
                    deg(o),
                    deg(p),
                    deg(k),
                    se,
                    sn,
                    sd
                );
            }
        }
        Format::Applanix => {
            let (lat0, lon0, _) = first.geodetic();
            let (zone, tm) = utm_for(lat0, lon0);
            let week = first.mid_gps_ns.div_euclid(WEEK_NS);
            s.push_str(&applanix_header(&zone, week));
            for e in &eos {
                let (lat, lon, h) = e.geodetic();
                let f = tm.forward(lat, lon).map_err(|x| ExportError::Projection(x.to_string()))?;
                let ([o, p, k], _) = e.opk_grid_rad(&tm)?;
                // Seconds since the start of the first exposure's week (past 604800 s when the
                // recording crosses into the next week, so the times stay monotonic).
                let t_ns = e.mid_gps_ns - week * WEEK_NS;
                let _ = writeln!(
                    s,
                    "{}\t{}\t{}{}.{:09}\t{:.3}\t{:.3}\t{:.3}\t{:.6}\t{:.6}\t{:.6}\t{:.9}\t{:.9}",
                    image_name(&opts.image_name, e.frame),
                    e.frame,
                    if t_ns < 0 { "-" } else { "" },
                    t_ns.unsigned_abs() / 1_000_000_000,
                    t_ns.unsigned_abs() % 1_000_000_000,
                    f.easting_m,
                    f.northing_m,
                    h,
                    deg(o),
                    deg(p),
                    deg(k),
                    deg(lat),
                    deg(lon)
                );
            }
        }
        Format::Geojson
        | Format::Kml
        | Format::Parquet
        | Format::Klv
        | Format::Ts
        | Format::TsSync => {
            return Err(ExportError::Read(format!("{format:?} is not a text table format")));
        }
    }
    Ok(s)
}

/// The Metashape header: `#` comment lines (Metashape's *Import CSV* dialog and
/// `Chunk.importReference` skip them), naming the coordinate system, the angle convention and
/// the columns, with the `columns` string of `importReference` that reads the file.
pub const METASHAPE_HEADER: &str = "\
# podd camera reference for Agisoft Metashape (File > Import > Import Reference, CSV, delimiter comma)
# Coordinate system: WGS 84 (EPSG::4326); Z/Altitude is the height above the WGS 84 ellipsoid (m)
# Rotation angles: Omega, Phi, Kappa (deg), map_from_camera = Rx(omega)*Ry(phi)*Rz(kappa) in the local east-north-up frame at the camera; camera x right, y up, z back
# Accuracy (m, 1 sigma): X east, Y north, Z up
# Python: chunk.euler_angles = Metashape.EulerAnglesOPK; chunk.importReference(path, Metashape.ReferenceFormatCSV, columns=\"nxyzabcXYZ\", delimiter=\",\", crs=Metashape.CoordinateSystem(\"EPSG::4326\"))
#Label,X/Longitude,Y/Latitude,Z/Altitude,Omega,Phi,Kappa,X_accuracy,Y_accuracy,Z_accuracy
";

/// How many header lines [`export`] writes before the first exposure in `format`.
pub fn header_lines(format: Format) -> usize {
    match format {
        Format::Odm | Format::Pix4d => 1,
        Format::Geojson
        | Format::Kml
        | Format::Parquet
        | Format::Klv
        | Format::Ts
        | Format::TsSync => 0,
        Format::Metashape => METASHAPE_HEADER.lines().count(),
        Format::Applanix => applanix_header(&Zone::utm_for(0.0, 0.0), 0).lines().count(),
    }
}

/// The Applanix header: the POSPac MMS EO file's parameter lines for the mapping frame (datum,
/// projection, central meridian, grid origin, scale, false easting/northing — the lines
/// OSSIM's `ossimApplanixEOFile` reads), the rotation sequence, the `Grid:` line naming the
/// zone and datum, the GPS week of the `TIME(s)` column, then the unit line and the column
/// names ArcGIS documents.
pub fn applanix_header(zone: &Zone, gps_week: i64) -> String {
    let cm_deg = zone.central_meridian_rad().to_degrees();
    let (hemi, number) = match zone {
        Zone::Utm { number, hemisphere: Hemisphere::South } => ("South", *number),
        Zone::Utm { number, .. } => ("North", *number),
        other => ("North", other.number()),
    };
    let west = cm_deg - 3.0;
    let east = cm_deg + 3.0;
    let ew = |d: f64| {
        if d < 0.0 { format!("{:.0}W", -d) } else { format!("{d:.0}E") }
    };
    let stars = "*".repeat(96);
    format!(
        "{stars}\n\
 podd exterior orientation export, in the layout of an Applanix POSPac MMS EO file\n\
{stars}\n\
 Mapping frame datum: WGS84 ; Mapping frame projection : UTM;\n\
 central meridian = {cm_deg:.6} deg;\n\
 latitude of the grid origin = 0.000000 deg; grid scale factor = {k:.6}:\n\
 false easting = {fe:.6} m; false northing = {fn_:.6} m;\n\
 Sequence of the rotation from mapping to image frame:\n\
 First rotation is about the 'x' axis by the 'omega' angle.\n\
 Second rotation is about the 'y' axis by the 'phi' angle.\n\
 Third rotation is about the 'z' axis by the 'kappa' angle.\n\
 Kappa cardinal rotation: 0.000 deg\n\
 GPS week: {gps_week} (TIME(s) = GPS seconds since the start of this week)\n\
 POS/AV Computed Data at Camera Perspective Centre\n\
 Grid: UTM; Zone: UTM {hemi} {number} ({w} to {e}); Datum: WGS84; Ellipsoid: WGS 1984\n\
(position in Meters, orientation in Degrees, lat, long in Deg)\n\
ID\t# EVENT\tTIME(s)\tEASTING\tNORTHING\tELLIPSOID HEIGHT\tOMEGA\tPHI\tKAPPA\tLAT\tLONG\n",
        k = zone.central_scale(),
        fe = zone.false_easting_m(),
        fn_ = zone.false_northing_m(),
        w = ew(west),
        e = ew(east),
    )
}

/// The UTM zone an Applanix export of `eos` uses (EPSG code), for the report.
pub fn applanix_zone_epsg(eos: &[ExportEo]) -> Option<u32> {
    let (lat, lon, _) = eos.first()?.geodetic();
    utm_epsg(&utm_for(lat, lon).0)
}
