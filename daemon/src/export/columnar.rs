//! (Geo)Parquet tables of a recording, written with arrow-rs: `eos.parquet` (one row per
//! exported exposure) and `targets.parquet` (one row per `/target` message).
//!
//! Each file has a `geometry` column of ISO WKB `Point Z` (longitude, latitude in degrees,
//! ellipsoidal height in metres, WGS 84) and the GeoParquet 1.1 `geo` key-value metadata naming
//! it as the primary column (no `crs` member: OGC:CRS84 longitude/latitude; the third
//! coordinate is the WGS 84 ellipsoidal height). Columns are uncompressed (no codec is built).
//!
//! HEALTH is not in a recording (the daemon reports it on its socket only), so there is no
//! health table.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{
    ArrayRef, BinaryArray, BooleanArray, Float64Array, Int32Array, Int64Array, RecordBatch,
    StringArray, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use podd_core::locate::Target;
use protocols::novatel::header::WEEK_NS;

use super::formats::{ExportOptions, image_name};
use super::map::MapData;
use super::pose::{ExportEo, ExportError};

/// ISO WKB of a little-endian `Point Z`.
pub fn wkb_point_z(x: f64, y: f64, z: f64) -> Vec<u8> {
    let mut b = Vec::with_capacity(29);
    b.push(1);
    b.extend_from_slice(&1001u32.to_le_bytes());
    for v in [x, y, z] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b
}

/// The GeoParquet 1.1 `geo` metadata for a `geometry` column of points.
fn geo_metadata() -> String {
    serde_json::json!({
        "version": "1.1.0",
        "primary_column": "geometry",
        "columns": {"geometry": {"encoding": "WKB", "geometry_types": ["Point Z"]}},
    })
    .to_string()
}

fn f64s(v: impl IntoIterator<Item = f64>) -> ArrayRef {
    Arc::new(Float64Array::from_iter_values(v))
}

fn write(path: &Path, columns: Vec<(&str, DataType, ArrayRef)>) -> Result<(), ExportError> {
    let pq = |e: parquet::errors::ParquetError| ExportError::Io(std::io::Error::other(e));
    let schema = Arc::new(Schema::new(
        columns.iter().map(|(n, t, _)| Field::new(*n, t.clone(), false)).collect::<Vec<_>>(),
    ));
    let batch = RecordBatch::try_new(schema.clone(), columns.into_iter().map(|c| c.2).collect())
        .map_err(|e| ExportError::Io(std::io::Error::other(e)))?;
    let props = WriterProperties::builder()
        .set_key_value_metadata(Some(vec![KeyValue::new("geo".into(), geo_metadata())]))
        .build();
    let file = std::fs::File::create(path)?;
    let mut w = ArrowWriter::try_new(file, schema, Some(props)).map_err(pq)?;
    w.write(&batch).map_err(pq)?;
    w.close().map_err(pq)?;
    Ok(())
}

fn eo_table(path: &Path, eos: &[&ExportEo], opts: &ExportOptions) -> Result<(), ExportError> {
    let geo: Vec<(f64, f64, f64)> = eos
        .iter()
        .map(|e| {
            let (lat, lon, h) = e.geodetic();
            (lat.to_degrees(), lon.to_degrees(), h)
        })
        .collect();
    let opk: Vec<[f64; 3]> = eos.iter().map(|e| e.opk_enu_rad().map(f64::to_degrees)).collect();
    let col = |i: usize| f64s(eos.iter().map(move |e| e.camera_ecef_m[i]));
    let q = |i: usize| f64s(eos.iter().map(move |e| e.ecef_from_cam_wxyz[i]));
    let sig = |i: usize| f64s(eos.iter().map(move |e| e.position_sigma_ned_m[i]));
    let o = |i: usize| f64s(opk.iter().map(move |a| a[i]));
    let columns: Vec<(&str, DataType, ArrayRef)> = vec![
        (
            "frame",
            DataType::UInt64,
            Arc::new(UInt64Array::from_iter_values(eos.iter().map(|e| e.frame))),
        ),
        (
            "image",
            DataType::Utf8,
            Arc::new(StringArray::from_iter_values(
                eos.iter().map(|e| image_name(&opts.image_name, e.frame)),
            )),
        ),
        (
            "mid_gps_ns",
            DataType::Int64,
            Arc::new(Int64Array::from_iter_values(eos.iter().map(|e| e.mid_gps_ns))),
        ),
        (
            "gps_week",
            DataType::Int32,
            Arc::new(Int32Array::from_iter_values(
                eos.iter().map(|e| e.mid_gps_ns.div_euclid(WEEK_NS) as i32),
            )),
        ),
        (
            "gps_sow_s",
            DataType::Float64,
            f64s(eos.iter().map(|e| e.mid_gps_ns.rem_euclid(WEEK_NS) as f64 * 1e-9)),
        ),
        ("lat_deg", DataType::Float64, f64s(geo.iter().map(|g| g.0))),
        ("lon_deg", DataType::Float64, f64s(geo.iter().map(|g| g.1))),
        ("height_m", DataType::Float64, f64s(geo.iter().map(|g| g.2))),
        ("ecef_x_m", DataType::Float64, col(0)),
        ("ecef_y_m", DataType::Float64, col(1)),
        ("ecef_z_m", DataType::Float64, col(2)),
        ("q_ecef_from_cam_w", DataType::Float64, q(0)),
        ("q_ecef_from_cam_x", DataType::Float64, q(1)),
        ("q_ecef_from_cam_y", DataType::Float64, q(2)),
        ("q_ecef_from_cam_z", DataType::Float64, q(3)),
        ("omega_enu_deg", DataType::Float64, o(0)),
        ("phi_enu_deg", DataType::Float64, o(1)),
        ("kappa_enu_deg", DataType::Float64, o(2)),
        ("sigma_north_m", DataType::Float64, sig(0)),
        ("sigma_east_m", DataType::Float64, sig(1)),
        ("sigma_down_m", DataType::Float64, sig(2)),
        (
            "degraded",
            DataType::Boolean,
            Arc::new(BooleanArray::from(eos.iter().map(|e| e.degraded).collect::<Vec<_>>())),
        ),
        (
            "geometry",
            DataType::Binary,
            Arc::new(BinaryArray::from_iter_values(geo.iter().map(|g| wkb_point_z(g.1, g.0, g.2)))),
        ),
    ];
    write(path, columns)
}

fn target_table(path: &Path, t: &[Target]) -> Result<(), ExportError> {
    let f = |g: fn(&Target) -> f64| f64s(t.iter().map(g));
    let columns: Vec<(&str, DataType, ArrayRef)> = vec![
        (
            "frame",
            DataType::UInt64,
            Arc::new(UInt64Array::from_iter_values(t.iter().map(|x| x.frame))),
        ),
        (
            "mid_gps_ns",
            DataType::Int64,
            Arc::new(Int64Array::from_iter_values(t.iter().map(|x| x.gps_ns))),
        ),
        ("u_px", DataType::Float64, f(|x| x.u)),
        ("v_px", DataType::Float64, f(|x| x.v)),
        ("lat_deg", DataType::Float64, f(|x| x.lat)),
        ("lon_deg", DataType::Float64, f(|x| x.lon)),
        ("height_m", DataType::Float64, f(|x| x.alt_hae)),
        ("sigma_north_m", DataType::Float64, f(|x| x.sigma_neu_m[0])),
        ("sigma_east_m", DataType::Float64, f(|x| x.sigma_neu_m[1])),
        ("sigma_up_m", DataType::Float64, f(|x| x.sigma_neu_m[2])),
        ("range_m", DataType::Float64, f(|x| x.range_m)),
        (
            "degraded",
            DataType::Boolean,
            Arc::new(BooleanArray::from(t.iter().map(|x| x.degraded).collect::<Vec<_>>())),
        ),
        (
            "geometry",
            DataType::Binary,
            Arc::new(BinaryArray::from_iter_values(
                t.iter().map(|x| wkb_point_z(x.lon, x.lat, x.alt_hae)),
            )),
        ),
    ];
    write(path, columns)
}

/// Writes `eos.parquet` (the exported exposures) and `targets.parquet` (every target) into
/// `dir` (created if missing); returns the files written.
pub fn write_parquet(
    d: &MapData,
    opts: &ExportOptions,
    dir: &Path,
) -> Result<Vec<PathBuf>, ExportError> {
    let eos: Vec<&ExportEo> =
        d.eos.iter().filter(|e| opts.include_degraded || !e.degraded).collect();
    if eos.is_empty() {
        return Err(ExportError::Empty);
    }
    std::fs::create_dir_all(dir)?;
    let (e, t) = (dir.join("eos.parquet"), dir.join("targets.parquet"));
    eo_table(&e, &eos, opts)?;
    target_table(&t, &d.targets)?;
    Ok(vec![e, t])
}
