//! One MISB ST 0601 packet (UAS Datalink LS, version 19) per exposure, from podd's EO.
//!
//! # Time stamp (tag 2)
//!
//! ST 0603's MISP time counts SI microseconds since the MISP epoch, 1970-01-01T00:00:00Z, and
//! never steps at a leap second (it is TAI shifted by the 8.000 082 s TAI − UTC of the epoch:
//! KWIVER's `misp_timestamp_now` computes it as TAI − 8.000 082 s, and ST 1603 states the
//! leap-second difference between the MISP and GPS epochs as 19 − 8 = 11 s). GPS time is also a
//! continuous SI count, so the two differ by a constant and podd needs no leap-second table:
//! the GPS epoch (1980-01-06T00:00:00Z) is 315 964 800 calendar seconds after the MISP epoch
//! plus the 19 − 8.000 082 s that TAI − UTC grew in between, [`GPS_EPOCH_MISP_US`] =
//! 315 964 810 999 918 µs. Tag 2 is the exposure's mid-time:
//! `MISP µs = floor(mid_gps_ns / 1000) + GPS_EPOCH_MISP_US`. This reproduces the Motion Imagery
//! Handbook's reference vector (R-ST1402TIME-61): 2022-07-12T09:05:03.000700Z (GPS − UTC = 18 s)
//! is MISP 1 657 616 732 000 618 µs (unit test). (Decoders that print tag 2 as
//! UTC, as klvdata does, show a time 11 s + the GPS leap seconds ahead of UTC, which ST 0603
//! intends: MISP time is not UTC.)
//!
//! # Geometry
//!
//! * **Sensor** (tags 13, 14, 75): the camera's perspective centre (the EO's position) on WGS 84;
//!   tag 15 (true altitude above MSL) as `h − N` when a geoid undulation is known: the
//!   configured `[target] geoid_grid`'s at the sensor's own latitude and longitude, else the
//!   POS's own (INSPVAX/BESTPOS), else the tag is left out.
//! * **Platform heading/pitch/roll** (5, 6, 7 and full-range 90, 91): the POS body (FRD) attitude
//!   of the EO's interpolated POS solution as aerospace Z-Y-X Euler angles of `ned_from_body`
//!   (heading 0..360°). NovAtel's roll/pitch/azimuth are a different (Z-X-Y) sequence; they are
//!   turned into the rotation first. Values outside a tag's range are written as ST 0601's
//!   "out of range" (the signed tags' reserved value).
//! * **Sensor relative azimuth/elevation/roll** (18, 19, 20): the camera's orientation in the POS
//!   body frame, i.e. the gimbal angles with the mounting, encoder zero offsets and boresight of
//!   the kinematic chain applied, as Z-Y-X Euler angles of the sensor frame (x along the line of
//!   sight, y image right, z image down) in body FRD: azimuth clockwise from the body's nose,
//!   elevation up from the body's horizontal plane, roll about the line of sight.
//! * **H/V field of view** (16, 17): the angle between the rays through the middles of the left
//!   and right (top and bottom) sensor edges, distortion included, with the EO's own interior
//!   orientation (`ExposureEo::interior`: a zoom camera's at the exposure's zoom; `[camera]`
//!   when the EO has none). The frame centre and corners below use the same one.
//! * **Frame centre** (23, 24, 78; 25 when an undulation is known, the grid's at the frame
//!   centre) and **corners** (full tags
//!   82–89, corner 1 upper left, then upper right, lower right, lower left): the image centre
//!   pixel and the sensor's outer pixel corners (pixel edges at −0.5 and size − 0.5) located on
//!   the configured `[target]` surface (constant ellipsoidal height or sea level = geoid +
//!   tide) from the EO's camera pose with [`pixel_on_surface`] — the same intersection as
//!   `?LOCATE`. A ray that misses the surface (or lands where the surface has no height) leaves
//!   its tags out.
//! * **Slant range** (21): camera to frame centre.
//! * **Target location** (40, 41; 42 when the undulation is known, as MSL) = the crosshair =
//!   the frame centre, with its error estimates from georef's `locate_with_covariance` (the
//!   EO's 6×6 pose covariance, `[target] pixel_sigma_px` and the surface's height σ at the frame
//!   centre, the same propagation as TARGET): **CE90** (45) is the radius of the circle about the located point
//!   that holds 90 % of the horizontal error distribution N(0, C), C the north/east 2×2 block —
//!   computed for the ellipse ([`ce90_m`]), not as 2.146 σ of a circular one; **LE90** (46) is
//!   1.6449 σ_up (the two-sided 90 % point of a normal). Both saturate at the tags' 4095 m.
//! * **Security** (48): ST 0102 UNCLASSIFIED with the `[outputs.klv]` country; **version** (65): 19.

use georef::attitude::{body_to_local, ecef_from_ned};
use georef::camera::CameraModel;
use georef::geoid::GeoidGrid;
use georef::intersect::{Ellipsoid, ecef_to_geodetic};
use georef::surface::TargetSurface;
use nalgebra::{Matrix2, Matrix3, Rotation3, UnitQuaternion, Vector3};
use podd_core::fusion::engine::ExposureEo;
use podd_core::locate::{TargetConfig, pixel_on_surface, pixel_with_covariance};
use protocols::klv::set::RawItem;
use protocols::klv::st0102::SecurityLocalSet;
use protocols::klv::st0601::{UAS_LS_VERSION, UasDatalink};
use protocols::klv::st1010::Sdcc;
use protocols::klv::st1107::{Imapped, MetricGeopositioning};

use crate::service::config::KlvOutput;

/// The GPS epoch (1980-01-06T00:00:00Z) in MISP time, µs (see the module documentation).
pub const GPS_EPOCH_MISP_US: u64 = 315_964_810_999_918;

/// MISP time (ST 0603, µs) of a GPS time in ns (floor to the µs). GPS times before the GPS
/// epoch give the MISP count all the same (the MISP epoch is earlier).
pub fn misp_time_us(gps_ns: i64) -> u64 {
    let us = i128::from(gps_ns.div_euclid(1000)) + i128::from(GPS_EPOCH_MISP_US);
    u64::try_from(us.max(0)).unwrap_or(0)
}

/// The two-sided 90 % point of the standard normal: LE90 = `LE90_PER_SIGMA` · σ_up.
pub const LE90_PER_SIGMA: f64 = 1.644_853_626_951_472_2;

/// Quadrature nodes of [`p_inside`]: cos² of the midpoints of [`CE90_NODES`] equal steps over
/// a quarter period.
static CE90_COS2: std::sync::LazyLock<[f64; CE90_NODES]> = std::sync::LazyLock::new(|| {
    let h = std::f64::consts::FRAC_PI_2 / CE90_NODES as f64;
    std::array::from_fn(|k| ((k as f64 + 0.5) * h).cos().powi(2))
});

/// Nodes of the CE90 quadrature (see [`p_inside`]).
const CE90_NODES: usize = 48;

/// P(|x| ≤ r) for x ~ N(0, diag(λ₁, λ₂)) (λ₁ ≥ λ₂ ≥ 0, λ₁ > 0) and its derivative in r.
///
/// In polar form with the angle substituted by tan θ = √(λ₂/λ₁) tan φ (which maps the error
/// ellipse to a circle), the probability is a one-dimensional integral with no peak:
/// with b(φ) = λ₁ cos²φ + λ₂ sin²φ,
/// P = 1 − (2/π) ∫₀^{π/2} exp(−r²/(2 b(φ))) dφ and dP/dr = (2/π) ∫₀^{π/2} (r/b) exp(−r²/(2b)) dφ.
/// The integrand is smooth and periodic, so the midpoint rule converges geometrically, at the
/// same rate for every axis ratio (λ₂ = 0 included): at the CE90 radius 32 nodes give it to
/// 1e-12, [`CE90_NODES`] to rounding (checked against 20 000 nodes for σ₁/σ₂ = 1 … 100).
fn p_inside(l1: f64, l2: f64, r: f64) -> (f64, f64) {
    let h = std::f64::consts::FRAC_PI_2 / CE90_NODES as f64;
    let half_r2 = 0.5 * r * r;
    let (mut q, mut d) = (0.0, 0.0);
    for &c2 in CE90_COS2.iter() {
        let b = l2 + (l1 - l2) * c2;
        let e = (-half_r2 / b).exp();
        q += e;
        d += e / b;
    }
    let k = 2.0 / std::f64::consts::PI * h;
    (1.0 - k * q, k * d * r)
}

/// CE90 of a horizontal covariance (m²): the radius of the circle about the mean holding 90 %
/// of N(0, C). It lies between the one-dimensional 1.6449 σ_max and the circular 2.1460 σ_max;
/// Newton's method on [`p_inside`] inside that bracket (a step leaving the bracket bisects
/// instead) converges in about five steps.
pub fn ce90_m(c: &Matrix2<f64>) -> f64 {
    // The eigenvalues of the symmetric 2×2 in closed form.
    let (a, b, d) = (c[(0, 0)], 0.5 * (c[(0, 1)] + c[(1, 0)]), c[(1, 1)]);
    let (mean, half) = (0.5 * (a + d), (0.25 * (a - d) * (a - d) + b * b).sqrt());
    let (l1, l2) = ((mean + half).max(0.0), (mean - half).max(0.0));
    if l1 == 0.0 || !l1.is_finite() || !l2.is_finite() {
        return if l1 == 0.0 { 0.0 } else { f64::NAN };
    }
    let s1 = l1.sqrt();
    let (mut lo, mut hi) = (LE90_PER_SIGMA * s1 * 0.999, 2.146 * s1 * 1.001);
    let mut r = LE90_PER_SIGMA * s1 + (2.146 - LE90_PER_SIGMA) * s1 * (l2 / l1).sqrt();
    for _ in 0..50 {
        let (p, dp) = p_inside(l1, l2, r);
        if p < 0.9 {
            lo = r;
        } else {
            hi = r;
        }
        let newton = r - (p - 0.9) / dp;
        let next = if newton > lo && newton < hi { newton } else { 0.5 * (lo + hi) };
        if (next - r).abs() <= 1e-10 * s1 {
            return next;
        }
        r = next;
    }
    r
}

/// The pixels a packet locates: the image centre, then the outer corners upper left, upper
/// right, lower right, lower left (ST 0601 corner points 1–4).
pub fn frame_pixels(camera: &CameraModel) -> [[f64; 2]; 5] {
    let (w, h) = (f64::from(camera.width_px), f64::from(camera.height_px));
    let (cu, cv) = ((w - 1.0) / 2.0, (h - 1.0) / 2.0);
    [[cu, cv], [-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]]
}

/// What a packet is made from besides the EO.
#[derive(Debug, Clone, Copy)]
pub struct PacketContext<'a> {
    /// The camera's interior orientation (`[camera]`): the image size, and the interior of an
    /// EO that carries none of its own.
    pub camera: &'a CameraModel,
    /// The `[target]` σ's (`pixel_sigma_px`).
    pub target: &'a TargetConfig,
    /// The `[target]` surface frame centre and corners are located on (the one `?LOCATE`
    /// uses: [`podd_core::locate::pixel_on_surface`]).
    pub surface: &'a dyn TargetSurface,
    /// The `[outputs.klv]` names.
    pub names: &'a KlvOutput,
    /// Geoid undulation N (m) at the sensor, when known (the POS's): enables the MSL tags 15, 25
    /// when there is no geoid grid.
    pub geoid_undulation_m: Option<f64>,
    /// The `[target] geoid_grid`, when configured: N at each point's own latitude and
    /// longitude for the MSL tags 15 and 25, in preference to the POS's undulation.
    pub geoid: Option<&'a GeoidGrid>,
    /// The sensor's pixel pitch (mm), `[camera] pixel_pitch_um`, for ST 1107's focal-plane
    /// lengths; none: [`NOMINAL_PIXEL_PITCH_MM`].
    pub pixel_pitch_mm: Option<f64>,
}

/// The pixel pitch ST 1107 packets state when `[camera]` gives none, mm: the focal length,
/// principal point and pixel size tags then stay consistent in pixels (what intersecting a
/// pixel needs), though not the sensor's physical millimetres.
pub const NOMINAL_PIXEL_PITCH_MM: f64 = 0.001;

/// The ST 1107 document version podd writes (tag 44).
pub const ST1107_VERSION: u64 = 3;

impl PacketContext<'_> {
    /// The geoid undulation at (lat, lon) rad for an MSL tag: the configured grid's (None where
    /// it has no value), else the POS's own, else None (the tag is left out).
    fn undulation_m(&self, lat_rad: f64, lon_rad: f64) -> Option<f64> {
        match self.geoid {
            Some(g) => g.undulation_m(lat_rad, lon_rad).ok(),
            None => self.geoid_undulation_m,
        }
    }
}

/// Aerospace Z-Y-X Euler angles (yaw, pitch, roll, rad) of a rotation.
fn yaw_pitch_roll(r: &Rotation3<f64>) -> [f64; 3] {
    let (roll, pitch, yaw) = r.euler_angles();
    [yaw, pitch, roll]
}

/// The sensor frame (x line of sight, y image right, z image down) in the optical frame (x
/// right, y down, z line of sight): `cam_from_sensor`.
fn cam_from_sensor() -> Matrix3<f64> {
    Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0)
}

/// The ST 0601 packet of one exposure (see the module documentation for every tag).
pub fn uas_datalink(eo: &ExposureEo, ctx: &PacketContext<'_>) -> UasDatalink {
    let ell = Ellipsoid::WGS84;
    let pose = eo.camera_pose();
    let mut p = UasDatalink {
        precision_time_stamp_us: Some(misp_time_us(eo.exposure.mid_gps_ns.ns())),
        mission_id: Some(ctx.names.mission_id.clone()),
        platform_designation: Some(ctx.names.platform_designation.clone()),
        image_source_sensor: Some(ctx.names.image_source_sensor.clone()),
        security: Some(SecurityLocalSet::unclassified(
            ctx.names.country_coding_method,
            &ctx.names.classifying_country,
        )),
        uas_ls_version: Some(UAS_LS_VERSION),
        ..Default::default()
    };

    // Platform attitude: the POS body in NED.
    let ned_from_body = body_to_local(eo.pos.roll_rad, eo.pos.pitch_rad, eo.pos.azimuth_rad);
    let [yaw, pitch, roll] = yaw_pitch_roll(&ned_from_body.to_rotation_matrix());
    p.platform_heading_deg = Some(yaw.to_degrees().rem_euclid(360.0));
    p.platform_pitch_deg = Some(pitch.to_degrees());
    p.platform_roll_deg = Some(roll.to_degrees());
    p.platform_pitch_full_deg = Some(pitch.to_degrees());
    p.platform_roll_full_deg = Some(roll.to_degrees());

    // Sensor position.
    let (lat, lon, h) = ecef_to_geodetic(&ell, &pose.position_ecef_m);
    p.sensor_latitude_deg = Some(lat.to_degrees());
    p.sensor_longitude_deg = Some(lon.to_degrees());
    p.sensor_ellipsoid_height_m = Some(h);
    p.sensor_true_altitude_m = ctx.undulation_m(lat, lon).map(|n| h - n);

    // Sensor orientation relative to the POS body (NED of the POS solution's position).
    let ned_from_ecef = ecef_from_ned(eo.pos.lat_rad, eo.pos.lon_rad).inverse();
    let ned_from_cam = ned_from_ecef * pose.ecef_from_cam.to_rotation_matrix();
    let body_from_sensor = Rotation3::from_matrix_unchecked(
        ned_from_body.to_rotation_matrix().inverse().into_inner()
            * ned_from_cam.into_inner()
            * cam_from_sensor(),
    );
    let [az, el, rl] = yaw_pitch_roll(&body_from_sensor);
    p.sensor_relative_azimuth_deg = Some(az.to_degrees().rem_euclid(360.0));
    p.sensor_relative_elevation_deg = Some(el.to_degrees());
    p.sensor_relative_roll_deg = Some(rl.to_degrees().rem_euclid(360.0));

    // Field of view through the middles of the sensor edges, with the interior orientation
    // the EO was fused with (a zoom camera's at its zoom; else `[camera]`).
    let eo_camera = eo.interior.as_ref().map(|i| i.camera(ctx.camera));
    let c = eo_camera.as_ref().unwrap_or(ctx.camera);
    let (w, hh) = (f64::from(c.width_px), f64::from(c.height_px));
    let (cu, cv) = ((w - 1.0) / 2.0, (hh - 1.0) / 2.0);
    let angle = |a: [f64; 2], b: [f64; 2]| -> Option<f64> {
        let ra = c.pixel_to_ray_cam(a[0], a[1]).ok()?;
        let rb = c.pixel_to_ray_cam(b[0], b[1]).ok()?;
        Some(ra.angle(&rb).to_degrees())
    };
    p.sensor_horizontal_fov_deg = angle([-0.5, cv], [w - 0.5, cv]);
    p.sensor_vertical_fov_deg = angle([cu, -0.5], [cu, hh - 0.5]);

    // Frame centre and corners on the target surface.
    let px = frame_pixels(c);
    let on_surface = |u: f64, v: f64| {
        pixel_on_surface(c, &pose, ctx.surface, u, v)
            .ok()
            .map(|hit| (hit, ecef_to_geodetic(&ell, &hit.point_ecef_m)))
    };
    if let Some((hit, (flat, flon, fh))) = on_surface(px[0][0], px[0][1]) {
        let q = hit.point_ecef_m;
        p.frame_center_latitude_deg = Some(flat.to_degrees());
        p.frame_center_longitude_deg = Some(flon.to_degrees());
        p.frame_center_hae_m = Some(fh);
        p.frame_center_elevation_m = ctx.undulation_m(flat, flon).map(|n| fh - n);
        p.slant_range_m = Some((q - pose.position_ecef_m).norm());
        // The crosshair is the frame centre: the target location, with its error estimates.
        p.target_location_latitude_deg = p.frame_center_latitude_deg;
        p.target_location_longitude_deg = p.frame_center_longitude_deg;
        p.target_location_elevation_m = p.frame_center_elevation_m;
        if let Ok((_, lp)) = pixel_with_covariance(
            c,
            &pose,
            &eo.covariance_matrix(),
            ctx.surface,
            ctx.target.pixel_sigma_px,
            px[0][0],
            px[0][1],
        ) {
            let cv = lp.covariance_ned_m2;
            let h = Matrix2::new(cv[(0, 0)], cv[(0, 1)], cv[(1, 0)], cv[(1, 1)]);
            let ce = ce90_m(&h);
            let le = LE90_PER_SIGMA * cv[(2, 2)].max(0.0).sqrt();
            p.target_error_estimate_ce90_m = ce.is_finite().then_some(ce);
            p.target_error_estimate_le90_m = le.is_finite().then_some(le);
        }
    }
    for (i, uv) in px[1..].iter().enumerate() {
        if let Some((_, (clat, clon, _))) = on_surface(uv[0], uv[1]) {
            p.corner_latitude_deg[i] = Some(clat.to_degrees());
            p.corner_longitude_deg[i] = Some(clon.to_degrees());
        }
    }
    p
}

/// ST 1107's sensor absolute azimuth, pitch and roll (rad) of a camera attitude: the sensor frame
/// (x boresight, y image right, z image down) in local NED as Z-Y-X Euler angles — azimuth from
/// true north to the boresight's horizontal projection, north to east positive (0..2π); pitch of
/// the boresight above the horizontal; roll about the boresight, clockwise looking along it.
pub fn sensor_absolute_angles(ned_from_cam: &Rotation3<f64>) -> [f64; 3] {
    let ned_from_sensor =
        Rotation3::from_matrix_unchecked(ned_from_cam.matrix() * cam_from_sensor());
    let [az, pitch, roll] = yaw_pitch_roll(&ned_from_sensor);
    [az.rem_euclid(std::f64::consts::TAU), pitch, roll]
}

/// The ST 1107 packet of one exposure, for photogrammetric exploitation: everything needed to
/// intersect any pixel of the frame rigorously, and how certain it is.
///
/// * **Pose**: the camera's perspective centre in ECEF (tags 1–3, 6-byte IMAPB: 15 µm steps;
///   5 bytes would be 3.9 mm), the POS velocity turned into ECEF (4–6, 3 bytes: 0.4 mm/s), and
///   the sensor absolute azimuth/pitch/roll ([`sensor_absolute_angles`]; 7–9, 5-byte IMAPB,
///   2⁻³⁸ semicircle = 1.1e-11 rad) in local NED at the perspective centre.
/// * **Covariance** (tag 32, ST 1010 SDCC-FLP right after the six items it describes, in the
///   order 1, 2, 3, 7, 8, 9): the EO's 6×6 pose covariance (position NED, attitude rotation
///   vector) propagated to ECEF metres and semicircles — rotation of the position block, and a
///   central-difference Jacobian (1 µrad steps) of the three angles with respect to a
///   left-multiplied rotation vector in NED; the cross terms follow.
/// * **Interior orientation**: focal length (21, and 47 beyond 10 m), principal point offset
///   from the frame centre (19 Y up, 20 X right, mm on the focal plane: ST 1107's photogrammetric
///   image axes), image rows/columns (34, 35) and pixel size (36, 37) from `pixel_pitch_mm`.
///   The frame centre is pixel ((w − 1)/2, (h − 1)/2) in podd's convention (pixel (0, 0) the
///   centre of the top-left pixel).
/// * **Slant range** to the frame centre on the `[target]` surface (31, pedigree 2 =
///   calculated), with the frame centre's line and sample (39, 40: from the top and left edges
///   of the image, so podd's pixel + 0.5).
/// * **Time** (43, MISP µs as tag 2 of ST 0601), document version (44).
///
/// **Left out:** lens distortion (22–28, 42). ST 1107 carries a correction polynomial of
/// measured image coordinates; podd's Brown–Conrady model maps ideal to distorted coordinates,
/// and turning one into the other would be a fit podd does not make. A tool reading only this
/// packet therefore models the lens without distortion; boresight offsets and delta angles
/// (13–18) are zero because the pose already is the camera's (podd's chain applies the
/// mounting and boresight); leap seconds (46) are not guessed.
pub fn metric_geopositioning(eo: &ExposureEo, ctx: &PacketContext<'_>) -> MetricGeopositioning {
    let ell = Ellipsoid::WGS84;
    let pose = eo.camera_pose();
    let c = eo.camera_model(ctx.camera);
    let pitch_mm =
        ctx.pixel_pitch_mm.filter(|p| p.is_finite() && *p > 0.0).unwrap_or(NOMINAL_PIXEL_PITCH_MM);
    let im = |v: f64, n: u8| Some(Imapped::new(v, n));
    let semi = |rad: f64| rad / std::f64::consts::PI;
    let p_ecef = pose.position_ecef_m;
    let (lat, lon, _) = ecef_to_geodetic(&ell, &p_ecef);
    let ecef_from_ned_cam = ecef_from_ned(lat, lon);
    let ned_from_cam = ecef_from_ned_cam.inverse() * pose.ecef_from_cam.to_rotation_matrix();
    let angles = sensor_absolute_angles(&ned_from_cam);
    let ecef_from_ned_pos = ecef_from_ned(eo.pos.lat_rad, eo.pos.lon_rad);
    let v_ecef = ecef_from_ned_pos * Vector3::from(eo.pos.vel_ned_mps);
    let f_mm = c.focal_length_px * pitch_mm;
    let (w, h) = (f64::from(c.width_px), f64::from(c.height_px));
    let mut m = MetricGeopositioning {
        sensor_ecef_position_m: [im(p_ecef.x, 6), im(p_ecef.y, 6), im(p_ecef.z, 6)],
        sensor_ecef_velocity_m_s: [im(v_ecef.x, 3), im(v_ecef.y, 3), im(v_ecef.z, 3)],
        sensor_absolute_azimuth_semicircles: im(semi(angles[0]), 5),
        sensor_absolute_pitch_semicircles: im(semi(angles[1]), 5),
        sensor_absolute_roll_semicircles: im(semi(angles[2]), 5),
        principal_point_offset_x_mm: im((c.cx_px - (w - 1.0) / 2.0) * pitch_mm, 3),
        principal_point_offset_y_mm: im(-(c.cy_px - (h - 1.0) / 2.0) * pitch_mm, 3),
        image_rows: u16::try_from(c.height_px).ok(),
        image_columns: u16::try_from(c.width_px).ok(),
        pixel_size_x_mm: im(pitch_mm, 3),
        pixel_size_y_mm: im(pitch_mm, 3),
        precision_time_stamp_us: Some(misp_time_us(eo.exposure.mid_gps_ns.ns())),
        document_version: Some(ST1107_VERSION),
        ..MetricGeopositioning::default()
    };
    if f_mm < 10_000.0 {
        m.effective_focal_length_mm = im(f_mm, 4);
    } else {
        m.effective_focal_length_extended_mm = im(f_mm, 4);
    }
    let (cu, cv) = ((w - 1.0) / 2.0, (h - 1.0) / 2.0);
    if let Ok(hit) = pixel_on_surface(&c, &pose, ctx.surface, cu, cv) {
        m.slant_range_m = Some((hit.point_ecef_m - p_ecef).norm());
        m.slant_range_pedigree = Some(2);
        m.line_coordinate = Some(cv + 0.5);
        m.sample_coordinate = Some(cu + 0.5);
    }
    // The pose covariance in the members' units (m, semicircles).
    let cov = eo.covariance_matrix();
    let r_pos = ecef_from_ned_pos.into_inner();
    let eps = 1e-6;
    let mut j_ang = Matrix3::zeros();
    for k in 0..3 {
        let mut d = Vector3::zeros();
        d[k] = eps;
        let plus = sensor_absolute_angles(&(Rotation3::new(d) * ned_from_cam));
        let minus = sensor_absolute_angles(&(Rotation3::new(-d) * ned_from_cam));
        for i in 0..3 {
            let mut diff = plus[i] - minus[i];
            // azimuth wraps at north
            diff = (diff + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            j_ang[(i, k)] = semi(diff / (2.0 * eps));
        }
    }
    // NED of the EO's attitude is the POS point's; the camera's differs by metres: negligible.
    let mut jac = nalgebra::SMatrix::<f64, 6, 6>::zeros();
    jac.fixed_view_mut::<3, 3>(0, 0).copy_from(&r_pos);
    jac.fixed_view_mut::<3, 3>(3, 3).copy_from(&j_ang);
    let c6 = jac * cov * jac.transpose();
    let rows: Vec<Vec<f64>> = (0..6).map(|i| (0..6).map(|j| c6[(i, j)]).collect()).collect();
    m.unknown.push(RawItem { tag: 32, value: Sdcc::from_covariance(&rows).to_bytes() });
    // The pack follows the six items it describes.
    m.item_order = vec![1, 2, 3, 7, 8, 9, 32];
    m
}

/// The rotation `ned_from_body` a packet's platform heading/pitch/roll (deg) stand for (the
/// inverse of what [`uas_datalink`] writes; for checks).
pub fn ned_from_body_of(heading_deg: f64, pitch_deg: f64, roll_deg: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(
        roll_deg.to_radians(),
        pitch_deg.to_radians(),
        heading_deg.to_radians(),
    )
}

/// The point of a geodetic position on WGS 84 (deg, deg, m), ECEF m (for checks).
pub fn ecef_of(lat_deg: f64, lon_deg: f64, h_m: f64) -> Vector3<f64> {
    georef::intersect::geodetic_to_ecef(
        &Ellipsoid::WGS84,
        lat_deg.to_radians(),
        lon_deg.to_radians(),
        h_m,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Tags 16/17 follow the EO's interior orientation: a zoom lens from 17 to 340 mm
    /// (5.5 µm pixels, 1920 × 1080, no distortion, principal point at the centre) at five zoom
    /// steps gives five different FOVs, each 2·atan(w/2f) (h for 17) of that step's f to the
    /// tags' quantisation (180°/65535 rounded: half a step); an EO without an interior keeps
    /// `[camera]`'s.
    #[test]
    fn fov_tags_follow_the_eos_zoom() {
        use georef::camera::{BrownConrady, InteriorSigmas};
        use georef::zoom::{LensNode, ZoomLens};
        use podd_core::fusion::eo::{InteriorUsed, SampleQuality};
        let (w, h) = (1920u32, 1080u32);
        let node = |position: u16, f_mm: f64| LensNode {
            position,
            focus: None,
            focal_length_px: f_mm / 5.5e-3,
            principal_point_offset_px: [0.0, 0.0],
            distortion: BrownConrady::default(),
            sigma: InteriorSigmas::default(),
        };
        let lens = ZoomLens::new(w, h, vec![node(0, 17.0), node(0x4000, 340.0)]).unwrap();
        let base =
            CameraModel::new(35.0 / 5.5e-3, 959.5, 539.5, w, h, BrownConrady::default()).unwrap();
        let target = TargetConfig::default();
        let surface = target.ellipsoid();
        let names = KlvOutput::default();
        let ctx = PacketContext {
            camera: &base,
            target: &target,
            surface: &surface,
            names: &names,
            geoid_undulation_m: None,
            geoid: None,
            pixel_pitch_mm: None,
        };
        let tags = |eo: &ExposureEo| {
            let p = uas_datalink(eo, &ctx);
            let d = protocols::klv::st0601::decode(&p.to_bytes()).unwrap().set;
            (d.sensor_horizontal_fov_deg.unwrap(), d.sensor_vertical_fov_deg.unwrap())
        };
        let half_step_deg = 0.5 * 180.0 / 65535.0 + 1e-9;
        let fov = |f_px: f64, n: u32| 2.0 * (f64::from(n) / (2.0 * f_px)).atan().to_degrees();
        let mut eo = podd_testkit::fixtures::eo_fixture(1, 1_300_000_000_000_000_000);
        let (h0, v0) = tags(&eo);
        assert!((h0 - fov(base.focal_length_px, w)).abs() <= half_step_deg, "{h0}");
        assert!((v0 - fov(base.focal_length_px, h)).abs() <= half_step_deg, "{v0}");
        let mut last = f64::INFINITY;
        for position in [0u16, 0x1000, 0x2000, 0x3000, 0x4000] {
            let (cam, sigma) = lens.interior_at(f64::from(position)).unwrap();
            eo.interior = Some(InteriorUsed::new(
                f64::from(position),
                0.0,
                SampleQuality::Interpolated,
                &cam,
                sigma,
            ));
            let (hf, vf) = tags(&eo);
            let f = cam.focal_length_px;
            assert!(
                (hf - fov(f, w)).abs() <= half_step_deg,
                "{position:#x}: {hf} vs {}",
                fov(f, w)
            );
            assert!(
                (vf - fov(f, h)).abs() <= half_step_deg,
                "{position:#x}: {vf} vs {}",
                fov(f, h)
            );
            assert!(hf < last - 10.0 * half_step_deg, "{position:#x}: FOV {hf} after {last}");
            last = hf;
        }
    }

    #[test]
    fn misp_time_is_gps_time_shifted_by_a_constant() {
        // The GPS epoch itself, and one exposure 2 000 weeks later: no leap seconds enter.
        assert_eq!(misp_time_us(0), 315_964_810_999_918);
        let t = 2000 * 604_800 * 1_000_000_000i64 + 123_456_789;
        assert_eq!(misp_time_us(t), 315_964_810_999_918 + 2000 * 604_800 * 1_000_000 + 123_456);
        // The Motion Imagery Handbook's vector: 2022-07-12T09:05:03.000700Z is MISP
        // 1 657 616 732 000 618 µs; that UTC is POSIX 1 657 616 703 s, GPS − UTC was 18 s.
        let gps_ns = ((1_657_616_703i64 + 18 - 315_964_800) * 1_000_000 + 700) * 1000;
        assert_eq!(misp_time_us(gps_ns), 1_657_616_732_000_618);
        // Floor, also before the epoch.
        assert_eq!(misp_time_us(-1), 315_964_810_999_917);
    }

    #[test]
    fn ce90_of_circles_lines_and_ellipses() {
        // Circular: r = σ √(−2 ln 0.1) = 2.1460 σ; one-dimensional: 1.6449 σ.
        let circ = ce90_m(&Matrix2::new(4.0, 0.0, 0.0, 4.0));
        assert!((circ - 2.0 * (-2.0 * 0.1f64.ln()).sqrt()).abs() < 1e-9, "{circ}");
        let line = ce90_m(&Matrix2::new(9.0, 0.0, 0.0, 0.0));
        assert!((line - 3.0 * LE90_PER_SIGMA).abs() < 1e-12, "{line}");
        // σ ratio 100 (integrated) and 30: a reference computed with 40 000 nodes (σ₁ = 1).
        let r100 = ce90_m(&Matrix2::new(1.0, 0.0, 0.0, 1e-4));
        assert!((r100 - 1.644_884_026_594_045).abs() < 1e-9, "{r100}");
        let r30 = ce90_m(&Matrix2::new(1.0, 0.0, 0.0, 1.0 / 900.0));
        assert!((r30 - 1.645_191_603_318_535).abs() < 1e-9, "{r30}");
        // Rotation does not matter.
        let (a, b) = (ce90_m(&Matrix2::new(5.0, 0.0, 0.0, 1.0)), {
            let r = nalgebra::Rotation2::new(0.7).into_inner();
            ce90_m(&(r * Matrix2::new(5.0, 0.0, 0.0, 1.0) * r.transpose()))
        });
        assert!((a - b).abs() < 1e-9, "{a} {b}");
        // σ = (√5, 1): against 2·10⁶ independent samples of a fixed-seed generator
        // (Box–Muller on a 64-bit xorshift, one sample per pair of uniforms). The fraction
        // inside the computed radius has binomial σ √(0.09/2e6) = 2.1e-4; 5σ = 1.1e-3.
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut uni = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            ((x >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let n = 2_000_000;
        let mut inside = 0usize;
        for _ in 0..n {
            let (u1, u2) = (uni(), uni());
            let rr = (-2.0 * u1.ln()).sqrt();
            let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
            let (e, nn) = (rr * c * 5f64.sqrt(), rr * s);
            inside += usize::from(e * e + nn * nn <= a * a);
        }
        let f = inside as f64 / n as f64;
        assert!((f - 0.9).abs() < 1.1e-3, "fraction inside CE90 {f}");
        // The packet's cost (printed, not asserted: the machine is shared).
        let t0 = std::time::Instant::now();
        let mut acc = 0.0;
        for i in 0..1000 {
            acc += ce90_m(&Matrix2::new(5.0 + f64::from(i) * 1e-3, 0.3, 0.3, 1.0));
        }
        println!("ce90_m: {:.2} µs per call ({acc:.1})", t0.elapsed().as_secs_f64() * 1e3);
        assert!(a > LE90_PER_SIGMA * 5f64.sqrt() && a < 2.146 * 5f64.sqrt(), "{a}");
    }

    /// CE90 by the polar form without the substitution: P(r) = 1/(2π√(λ₁λ₂)) ∫₀^2π
    /// (1 − exp(−r² a(θ)/2)) / a(θ) dθ, a(θ) = cos²θ/λ₁ + sin²θ/λ₂, on 20 000 midpoint nodes
    /// (enough to resolve its peak of width σ₂/σ₁ up to σ₁/σ₂ = 100), solved by bisection.
    fn ce90_reference(l1: f64, l2: f64) -> f64 {
        let n = 20_000;
        let h = std::f64::consts::FRAC_PI_2 / f64::from(n);
        let p = |r: f64| {
            let mut acc = 0.0;
            for k in 0..n {
                let (sn, cs) = ((f64::from(k) + 0.5) * h).sin_cos();
                let a = cs * cs / l1 + sn * sn / l2;
                acc += (1.0 - (-r * r * a / 2.0).exp()) / a;
            }
            4.0 * h * acc / (2.0 * std::f64::consts::PI * (l1 * l2).sqrt())
        };
        let (mut lo, mut hi) = (1.6 * l1.sqrt(), 2.2 * l1.sqrt());
        for _ in 0..60 {
            let m = 0.5 * (lo + hi);
            if p(m) < 0.9 { lo = m } else { hi = m }
        }
        0.5 * (lo + hi)
    }

    #[test]
    fn ce90_agrees_with_the_unsubstituted_integral_at_every_axis_ratio() {
        for (l1, l2) in
            [(1.0, 1.0), (4.0, 3.0), (2.0, 0.5), (1.0, 0.1), (9.0, 0.01), (1.0, 1e-3), (1.0, 1e-4)]
        {
            let (a, b) = (ce90_m(&Matrix2::new(l1, 0.0, 0.0, l2)), ce90_reference(l1, l2));
            assert!((a - b).abs() < 1e-10 * l1.sqrt(), "λ {l1} {l2}: {a} vs {b}");
        }
    }

    #[test]
    fn euler_angles_are_z_y_x() {
        let r = ned_from_body_of(30.0, 5.0, -2.0);
        let [y, p, rl] = yaw_pitch_roll(&r.to_rotation_matrix());
        assert!((y.to_degrees() - 30.0).abs() < 1e-9);
        assert!((p.to_degrees() - 5.0).abs() < 1e-9);
        assert!((rl.to_degrees() + 2.0).abs() < 1e-9);
        // Nose direction of the body: heading 30° from north, pitched up 5°.
        let nose = r * Vector3::x();
        assert!((nose.y.atan2(nose.x).to_degrees() - 30.0).abs() < 1e-9);
        assert!(((-nose.z).asin().to_degrees() - 5.0).abs() < 1e-9);
    }

    #[test]
    fn sensor_frame_looks_along_the_optical_axis() {
        let m = cam_from_sensor();
        assert_eq!(m * Vector3::x(), Vector3::z());
        assert_eq!(m * Vector3::y(), Vector3::x());
        assert_eq!(m * Vector3::z(), Vector3::y());
        assert!((m.determinant() - 1.0).abs() < 1e-12);
    }
}
