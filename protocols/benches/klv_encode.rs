//! Encoding one full ST 0601 packet per exposure: every tag podd emits (time stamp, mission and
//! sensor names, platform attitude with the full-range pitch/roll, sensor position and ellipsoid
//! height, FOV, gimbal angles, slant range, frame centre, the four corners as offsets and as full
//! coordinates, target location and CE90/LE90, security LS, UAS LS version) and its checksum.
//! Then the same with the exposure's ST 1107 packet appended, and the ST 0601 decoding for
//! comparison. (Issue 14 budget: < 5 µs for ST 0601 + ST 1107.)

#![allow(clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use protocols::klv::st0102::SecurityLocalSet;
use protocols::klv::st0601::{self, UasDatalink};
use protocols::klv::st1107::{Imapped, MetricGeopositioning};

fn packet() -> UasDatalink {
    let (lat, lon) = (54.3201, 10.1345);
    let corners = [(0.0021, -0.0033), (0.0021, 0.0035), (-0.0019, 0.0034), (-0.0020, -0.0032)];
    UasDatalink {
        precision_time_stamp_us: Some(1_766_534_400_123_456),
        mission_id: Some("podd-2026-12-24".into()),
        platform_tail_number: Some("D-EPOD".into()),
        platform_designation: Some("podd EO pod".into()),
        image_source_sensor: Some("EO nadir 24 MP".into()),
        image_coordinate_system: Some("Geodetic WGS84".into()),
        platform_heading_deg: Some(87.25),
        platform_pitch_deg: Some(2.1),
        platform_roll_deg: Some(-14.7),
        platform_pitch_full_deg: Some(2.1),
        platform_roll_full_deg: Some(-14.7),
        sensor_latitude_deg: Some(lat - 0.004),
        sensor_longitude_deg: Some(lon + 0.002),
        sensor_true_altitude_m: Some(612.4),
        sensor_ellipsoid_height_m: Some(652.1),
        sensor_horizontal_fov_deg: Some(38.2),
        sensor_vertical_fov_deg: Some(25.9),
        sensor_relative_azimuth_deg: Some(271.5),
        sensor_relative_elevation_deg: Some(-48.0),
        sensor_relative_roll_deg: Some(0.4),
        slant_range_m: Some(821.7),
        frame_center_latitude_deg: Some(lat),
        frame_center_longitude_deg: Some(lon),
        frame_center_elevation_m: Some(1.2),
        frame_center_hae_m: Some(40.9),
        offset_corner_latitude_deg: corners.map(|c| Some(c.0)),
        offset_corner_longitude_deg: corners.map(|c| Some(c.1)),
        corner_latitude_deg: corners.map(|c| Some(lat + c.0)),
        corner_longitude_deg: corners.map(|c| Some(lon + c.1)),
        target_location_latitude_deg: Some(lat + 0.0004),
        target_location_longitude_deg: Some(lon - 0.0002),
        target_location_elevation_m: Some(1.5),
        target_error_estimate_ce90_m: Some(2.4),
        target_error_estimate_le90_m: Some(3.1),
        platform_ground_speed_m_s: Some(41.0),
        ground_range_m: Some(610.0),
        security: Some(SecurityLocalSet::unclassified(14, "DEU")),
        uas_ls_version: Some(st0601::UAS_LS_VERSION),
        ..UasDatalink::default()
    }
}

/// The exposure's ST 1107 pose and camera model (ECEF position 5 bytes ≈ 4 mm steps, angles
/// 4 bytes ≈ 1e-9 semicircle, focal length and principal point 3 bytes).
fn pose() -> MetricGeopositioning {
    let im = |v: f64, n: u8| Some(Imapped::new(v, n));
    MetricGeopositioning {
        sensor_ecef_position_m: [im(3_707_223.4, 5), im(662_118.9, 5), im(5_156_120.7, 5)],
        sensor_ecef_velocity_m_s: [im(-3.2, 3), im(41.0, 3), im(0.4, 3)],
        sensor_absolute_azimuth_semicircles: im(1.508, 4),
        sensor_absolute_pitch_semicircles: im(-0.2667, 4),
        sensor_absolute_roll_semicircles: im(0.0022, 4),
        boresight_offset_m: [im(0.12, 2), im(-0.03, 2), im(0.41, 2)],
        boresight_delta_angle_semicircles: [im(0.0001, 3), im(-0.0002, 3), im(0.00005, 3)],
        principal_point_offset_y_mm: im(0.012, 3),
        principal_point_offset_x_mm: im(-0.007, 3),
        effective_focal_length_mm: im(35.12, 3),
        radial_distortion: [Some(0.0), Some(-2.1e-5), Some(3.3e-8), Some(0.0)],
        tangential_distortion: [Some(1.1e-6), Some(-4.0e-7), None],
        slant_range_m: Some(821.7),
        image_rows: Some(4000),
        image_columns: Some(6000),
        pixel_size_x_mm: im(0.00376, 2),
        pixel_size_y_mm: im(0.00376, 2),
        slant_range_pedigree: Some(2),
        precision_time_stamp_us: Some(1_766_534_400_123_456),
        document_version: Some(3),
        ..MetricGeopositioning::default()
    }
}

fn bench(c: &mut Criterion) {
    let p = packet();
    let bytes = p.to_bytes();
    let mut g = c.benchmark_group("klv_st0601");
    g.throughput(Throughput::Elements(1));
    let mut out = Vec::with_capacity(512);
    g.bench_function("encode_full_packet_with_corners", |b| {
        b.iter(|| {
            out.clear();
            black_box(&p).encode(&mut out);
            black_box(out.len())
        })
    });
    let q = pose();
    g.bench_function("encode_st0601_plus_st1107", |b| {
        b.iter(|| {
            out.clear();
            black_box(&p).encode(&mut out);
            black_box(&q).encode(&mut out);
            black_box(out.len())
        })
    });
    g.bench_function("decode_full_packet_with_corners", |b| {
        b.iter(|| st0601::decode(black_box(&bytes)).map(|d| d.checksum))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
