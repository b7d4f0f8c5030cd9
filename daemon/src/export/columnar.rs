//! (Geo)Parquet tables of a recording, written with arrow-rs: `eos.parquet` (one row per
//! exported exposure), `targets.parquet` (one row per `/target` message) and `health.parquet`
//! (one row per device per recorded HEALTH report; no geometry).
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

use crate::service::gpsd_json::DeviceHealth;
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
use super::map::{MapData, RecordedHealth};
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
    write_table(path, columns, &[], true)
}

/// Writes one table; the columns named in `nullable` may hold nulls; `geo`: GeoParquet (its
/// `geometry` column described in the `geo` metadata).
fn write_table(
    path: &Path,
    columns: Vec<(&str, DataType, ArrayRef)>,
    nullable: &[&str],
    geo: bool,
) -> Result<(), ExportError> {
    let pq = |e: parquet::errors::ParquetError| ExportError::Io(std::io::Error::other(e));
    let schema = Arc::new(Schema::new(
        columns
            .iter()
            .map(|(n, t, _)| Field::new(*n, t.clone(), nullable.contains(n)))
            .collect::<Vec<_>>(),
    ));
    let batch = RecordBatch::try_new(schema.clone(), columns.into_iter().map(|c| c.2).collect())
        .map_err(|e| ExportError::Io(std::io::Error::other(e)))?;
    let props = WriterProperties::builder()
        .set_key_value_metadata(geo.then(|| vec![KeyValue::new("geo".into(), geo_metadata())]))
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

/// `health.parquet`: one row per device per recorded HEALTH report (a report with no device
/// gives one row with a null device), the report's own fields repeated on each of its rows.
fn health_table(path: &Path, reports: &[RecordedHealth]) -> Result<(), ExportError> {
    // (report, device index or None)
    let rows: Vec<(&RecordedHealth, Option<usize>)> = reports
        .iter()
        .flat_map(|r| {
            let n = r.health.devices.len();
            let devices: Vec<Option<usize>> =
                if n == 0 { vec![None] } else { (0..n).map(Some).collect() };
            devices.into_iter().map(move |i| (r, i))
        })
        .collect();
    let dev = |i: &Option<usize>, r: &RecordedHealth| i.map(|i| r.health.devices[i].clone());
    let u64s = |f: &dyn Fn(&RecordedHealth) -> u64| -> ArrayRef {
        Arc::new(UInt64Array::from_iter_values(rows.iter().map(|(r, _)| f(r))))
    };
    // A device column: `f` of the row's device (null on a row without one).
    let dev_f64s = |f: &dyn Fn(&DeviceHealth) -> Option<f64>| -> ArrayRef {
        Arc::new(Float64Array::from(
            rows.iter().map(|(r, i)| dev(i, r).and_then(|d| f(&d))).collect::<Vec<_>>(),
        ))
    };
    let dev_u64s = |f: &dyn Fn(&DeviceHealth) -> Option<u64>| -> ArrayRef {
        Arc::new(UInt64Array::from(
            rows.iter().map(|(r, i)| dev(i, r).and_then(|d| f(&d))).collect::<Vec<_>>(),
        ))
    };
    let rec = |r: &RecordedHealth| r.health.recording.clone();
    let columns: Vec<(&str, DataType, ArrayRef)> = vec![
        (
            "log_time_utc_ns",
            DataType::UInt64,
            Arc::new(UInt64Array::from_iter_values(rows.iter().map(|(r, _)| r.log_time_ns))),
        ),
        (
            "host_ns",
            DataType::Int64,
            Arc::new(Int64Array::from_iter_values(rows.iter().map(|(r, _)| r.host_ns))),
        ),
        (
            "status",
            DataType::Utf8,
            Arc::new(StringArray::from_iter_values(rows.iter().map(|(r, _)| &r.health.status))),
        ),
        ("eos", DataType::UInt64, u64s(&|r| r.health.eos)),
        ("degraded", DataType::UInt64, u64s(&|r| r.health.degraded)),
        ("clients", DataType::UInt64, u64s(&|r| r.health.clients)),
        ("dropped", DataType::UInt64, u64s(&|r| r.health.dropped)),
        (
            "device",
            DataType::Utf8,
            Arc::new(StringArray::from(
                rows.iter().map(|(r, i)| dev(i, r).map(|d| d.name)).collect::<Vec<_>>(),
            )),
        ),
        (
            "device_ok",
            DataType::Boolean,
            Arc::new(BooleanArray::from(
                rows.iter().map(|(r, i)| dev(i, r).map(|d| d.ok)).collect::<Vec<_>>(),
            )),
        ),
        ("device_rate_hz", DataType::Float64, dev_f64s(&|d| Some(d.rate_hz))),
        ("device_errors", DataType::UInt64, dev_u64s(&|d| Some(d.errors))),
        (
            "device_reason",
            DataType::Utf8,
            Arc::new(StringArray::from(
                rows.iter().map(|(r, i)| dev(i, r).and_then(|d| d.reason)).collect::<Vec<_>>(),
            )),
        ),
        ("device_latency_p99_us", DataType::Float64, dev_f64s(&|d| d.latency.map(|l| l.p99_us))),
        ("device_latency_max_us", DataType::Float64, dev_f64s(&|d| d.latency.map(|l| l.max_us))),
        ("device_sync_missed", DataType::UInt64, dev_u64s(&|d| d.sync.map(|x| x.missed))),
        (
            "recording_state",
            DataType::Utf8,
            Arc::new(StringArray::from(
                rows.iter().map(|(r, _)| rec(r).map(|x| x.state)).collect::<Vec<_>>(),
            )),
        ),
        (
            "recording_lost_messages",
            DataType::UInt64,
            Arc::new(UInt64Array::from(
                rows.iter().map(|(r, _)| rec(r).map(|x| x.lost_messages)).collect::<Vec<_>>(),
            )),
        ),
    ];
    let nullable = [
        "device",
        "device_ok",
        "device_rate_hz",
        "device_errors",
        "device_reason",
        "device_latency_p99_us",
        "device_latency_max_us",
        "device_sync_missed",
        "recording_state",
        "recording_lost_messages",
    ];
    write_table(path, columns, &nullable, false)
}

/// Writes `eos.parquet` (the exported exposures), `targets.parquet` (every target) and
/// `health.parquet` (every recorded HEALTH report, a row per device) into `dir` (created if
/// missing); returns the files written.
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
    let (e, t, h) =
        (dir.join("eos.parquet"), dir.join("targets.parquet"), dir.join("health.parquet"));
    eo_table(&e, &eos, opts)?;
    target_table(&t, &d.targets)?;
    health_table(&h, &d.health)?;
    Ok(vec![e, t, h])
}
