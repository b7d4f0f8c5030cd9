//! Pixel → ground → pixel geometry with expected values worked out by hand.
//!
//! Common setup unless a test says otherwise: WGS84, POS at 30° N 114° E, 40 m above the
//! ellipsoid, level, heading north; gimbal on the base with the POS; camera of DESIGN §1 at
//! f = 17 mm (17 mm / 5.5 µm = 3090.909 px), 1920×1080, principal point at the image centre
//! (959.5, 539.5), no distortion; ground = ellipsoid height 0. Local ENU at the ground point
//! below the POS is used to express results.

#![allow(clippy::unwrap_used)]

use georef::attitude::{NovatelAngles, body_to_local};
use georef::camera::{BrownConrady, CameraConfig, CameraModel};
use georef::chain::{
    ChainConfig, ChainSigmas, GimbalAngles, KinematicChain, PosPlacement, PosPose, PoseRates,
};
use georef::collinearity::{
    ExteriorOrientation, MappingFrame, Opk, OpkConvention, ground_to_pixel, pixel_to_photo,
};
use georef::intersect::{
    Ellipsoid, IntersectError, RayObservation, ecef_to_geodetic, geodetic_to_ecef,
    intersect_height, intersect_two_rays, locate_pixel, locate_with_covariance,
};
use nalgebra::{Matrix3, SMatrix, SVector, Unit, Vector3};
use podd_testkit::testdata;

const ELL: Ellipsoid = Ellipsoid::WGS84;
const F_PX: f64 = 17.0 / 0.0055;

fn lat0() -> f64 {
    30f64.to_radians()
}
fn lon0() -> f64 {
    114f64.to_radians()
}

fn camera(d: BrownConrady) -> CameraModel {
    CameraModel::from_config(&CameraConfig {
        image_width_px: 1920,
        image_height_px: 1080,
        pixel_pitch_um: Some(5.5),
        focal_length_mm: Some(17.0),
        focal_length_px: None,
        principal_point_offset_px: [0.0, 0.0],
        distortion: d,
        sigma: Default::default(),
    })
    .unwrap()
}

fn pos(roll_deg: f64, pitch_deg: f64, az_deg: f64) -> PosPose {
    PosPose::from_geodetic(
        &ELL,
        lat0(),
        lon0(),
        40.0,
        NovatelAngles::from_deg(roll_deg, pitch_deg, az_deg).ned_from_frd(),
    )
}

fn chain(c: ChainConfig) -> KinematicChain {
    KinematicChain::from_config(&c).unwrap()
}

fn gimbal_deg(az: f64, el: f64) -> GimbalAngles {
    GimbalAngles { azimuth_rad: az.to_radians(), elevation_rad: el.to_radians() }
}

fn enu() -> MappingFrame {
    MappingFrame::local_enu(&ELL, lat0(), lon0(), 0.0)
}

/// Locates a pixel at ground height 0 and returns it in local ENU (m) plus its geodetic height.
fn locate_enu(
    c: &KinematicChain,
    p: &PosPose,
    g: &GimbalAngles,
    u: f64,
    v: f64,
) -> (Vector3<f64>, f64) {
    let pose = c.camera_pose(p, g);
    let x = locate_pixel(&ELL, &camera(BrownConrady::default()), &pose, u, v, 0.0).unwrap();
    (enu().to_map(&x), ecef_to_geodetic(&ELL, &x).2)
}

/// Collinearity check of a hand-computed ground point: eq. 2 must put it at the principal point.
fn assert_projects_to_principal_point(
    c: &KinematicChain,
    p: &PosPose,
    g: &GimbalAngles,
    enu_m: Vector3<f64>,
) {
    let eo = ExteriorOrientation::from_pose(&c.camera_pose(p, g), &enu());
    let px = ground_to_pixel(&camera(BrownConrady::default()), &eo, &enu_m).unwrap();
    assert!((px[0] - CX).abs() < 1e-4 && (px[1] - CY).abs() < 1e-4, "{px:?}");
}

/// Prime-vertical radius of curvature N at the site: the radius of the east-west normal section.
fn n_prime() -> f64 {
    let e2 = ELL.e2();
    ELL.a_m() / (1.0 - e2 * lat0().sin().powi(2)).sqrt()
}

const CX: f64 = 959.5;
const CY: f64 = 539.5;

#[test]
fn nadir_principal_point_maps_straight_below() {
    let c = chain(ChainConfig::default());
    let g = gimbal_deg(0.0, -90.0); // elevation −90° = straight down
    let (p, h) = locate_enu(&c, &pos(0.0, 0.0, 0.0), &g, CX, CY);
    assert!(p.xy().norm() < 1e-6, "{p}");
    assert!(h.abs() < 1e-3, "h = {h}");
    // Nadir, heading north: image right = east, image down = south (the optical x axis is the
    // payload's y = body right = east). 100 px off-centre at 40 m: 40·100/3090.909 = 1.294118 m.
    let d = 40.0 * 100.0 / F_PX;
    let (p, _) = locate_enu(&c, &pos(0.0, 0.0, 0.0), &g, CX + 100.0, CY);
    assert!((p.x - d).abs() < 1e-5 && p.y.abs() < 1e-6, "{p}");
    let (p, _) = locate_enu(&c, &pos(0.0, 0.0, 0.0), &g, CX, CY + 100.0);
    assert!(p.x.abs() < 1e-6 && (p.y + d).abs() < 1e-5, "{p}");
}

#[test]
fn gimbal_azimuth_90_depressed_30_looks_east() {
    let c = chain(ChainConfig::default());
    let (p, h) = locate_enu(&c, &pos(0.0, 0.0, 0.0), &gimbal_deg(90.0, -30.0), CX, CY);
    // Flat ground: E = 40/tan30° = 69.2820 m. The ellipsoid falls below the tangent plane by
    // E²/(2N) (0.38 mm here), so solve 40 − E·tan30° + E²/(2N) = 0:
    //   E = N·(tan30° − sqrt(tan²30° − 80/N)).
    let t = 30f64.to_radians().tan();
    let n = n_prime();
    let e_expected = n * (t - (t * t - 80.0 / n).sqrt());
    assert!((e_expected - 69.2827).abs() < 1e-3); // sanity of the hand formula (69.2820 + 0.65 mm)
    assert!((p.x - e_expected).abs() < 2e-4, "E = {} vs {e_expected}", p.x);
    assert!(p.y.abs() < 1e-6);
    assert!(h.abs() < 1e-3);
    // Ground → pixel of the hand-computed point (on the ellipsoid: z = −E²/(2N) in ENU).
    let g = gimbal_deg(90.0, -30.0);
    let ground = Vector3::new(e_expected, 0.0, -e_expected * e_expected / (2.0 * n));
    assert_projects_to_principal_point(&c, &pos(0.0, 0.0, 0.0), &g, ground);
    // ω/φ/κ by hand. Image right = payload y = south, image down = payload z = west-down
    // (E −0.5, U −0.866), so in ENU the photo axes are x = (0, −1, 0), y = (0.5, 0, 0.866),
    // z = x × y = (−0.866, 0, 0.5):  R = [[0, 0.5, −0.866], [−1, 0, 0], [0, 0.866, 0.5]].
    // ω-φ-κ: φ = asin(r02) = −60°, ω = atan2(−r12, r22) = 0, κ = atan2(−r01, r00) = −90°.
    // φ-ω-κ: ω = asin(−b3) = 0, φ = atan2(−a3, c3) = +60°, κ = atan2(b1, b2) = −90°.
    let eo = ExteriorOrientation::from_pose(&c.camera_pose(&pos(0.0, 0.0, 0.0), &g), &enu());
    let s3 = 3f64.sqrt() / 2.0;
    let r = Matrix3::new(0.0, 0.5, -s3, -1.0, 0.0, 0.0, 0.0, s3, 0.5);
    assert!((eo.rotation - r).amax() < 1e-9, "{}", eo.rotation);
    let opk = eo.opk(OpkConvention::OmegaPhiKappa);
    assert!(opk.omega_rad.abs() < 1e-9);
    assert!((opk.phi_rad.to_degrees() + 60.0).abs() < 1e-7);
    assert!((opk.kappa_rad.to_degrees() + 90.0).abs() < 1e-7);
    let pok = eo.opk(OpkConvention::PhiOmegaKappa);
    assert!(pok.omega_rad.abs() < 1e-9);
    assert!((pok.phi_rad.to_degrees() - 60.0).abs() < 1e-7);
    assert!((pok.kappa_rad.to_degrees() + 90.0).abs() < 1e-7);
}

#[test]
fn pos_tilted_30_deg_moves_nadir_point() {
    let c = chain(ChainConfig::default());
    let g = gimbal_deg(0.0, -90.0);
    let d = 40.0 * 30f64.to_radians().tan(); // 23.0940 m (curvature effect < 0.1 mm)
    // Pitch +30° (nose up): the body's down axis rotates forward, i.e. north:
    // ned_from_frd·(0,0,1) = (sin30°, 0, cos30°).
    let (p, _) = locate_enu(&c, &pos(0.0, 30.0, 0.0), &g, CX, CY);
    assert!((p.y - d).abs() < 2e-4 && p.x.abs() < 1e-6, "{p}");
    assert_projects_to_principal_point(&c, &pos(0.0, 30.0, 0.0), &g, Vector3::new(0.0, d, 0.0));
    // Roll +30° (right wing down): the down axis rotates to the left, i.e. west:
    // (0, −sin30°, cos30°).
    let (p, _) = locate_enu(&c, &pos(30.0, 0.0, 0.0), &g, CX, CY);
    assert!((p.x + d).abs() < 2e-4 && p.y.abs() < 1e-6, "{p}");
    assert_projects_to_principal_point(&c, &pos(30.0, 0.0, 0.0), &g, Vector3::new(-d, 0.0, 0.0));
}

#[test]
fn lever_arm_only() {
    // Heading east; lever arm 1 m forward, 2 m right, 3 m up (FRD: [1, 2, −3]) → in ENU:
    // forward = east, right = south, up = up: camera at (1, −2, 43) relative to the ground point
    // under the POS; nadir principal point lands at (1, −2).
    let c = chain(ChainConfig { lever_arm_m: [1.0, 2.0, -3.0], ..Default::default() });
    let p0 = pos(0.0, 0.0, 90.0);
    let g = gimbal_deg(0.0, -90.0);
    let pose = c.camera_pose(&p0, &g);
    let cam = enu().to_map(&pose.position_ecef_m);
    assert!((cam - Vector3::new(1.0, -2.0, 43.0)).norm() < 1e-6, "{cam}");
    let (p, _) = locate_enu(&c, &p0, &g, CX, CY);
    assert!((p.xy() - nalgebra::Vector2::new(1.0, -2.0)).norm() < 1e-5, "{p}");
    assert_projects_to_principal_point(&c, &p0, &g, Vector3::new(1.0, -2.0, 0.0));
    // Heading east: image right = body right = south. 100 px at 43 m = 1.391176 m.
    let (p, _) = locate_enu(&c, &p0, &g, CX + 100.0, CY);
    assert!((p.y - (-2.0 - 43.0 * 100.0 / F_PX)).abs() < 1e-5 && (p.x - 1.0).abs() < 1e-5);
}

#[test]
fn boresight_only() {
    // Boresight pitch +0.1° about the payload y axis. At nadir the payload axes are x = down,
    // y = east, z = south, so Ry(+0.1°) tilts the line of sight from down towards −z = north:
    // 40 m · tan 0.1° = 0.069813 m north (DESIGN: "0.1° boresight at 40 m ≈ 7 cm").
    let c = chain(ChainConfig { boresight_rpy_deg: [0.0, 0.1, 0.0], ..Default::default() });
    let (p, _) = locate_enu(&c, &pos(0.0, 0.0, 0.0), &gimbal_deg(0.0, -90.0), CX, CY);
    assert!((p.y - 40.0 * 0.1f64.to_radians().tan()).abs() < 1e-6, "{p}");
    assert!(p.x.abs() < 1e-6);
    let ground = Vector3::new(0.0, 40.0 * 0.1f64.to_radians().tan(), 0.0);
    assert_projects_to_principal_point(&c, &pos(0.0, 0.0, 0.0), &gimbal_deg(0.0, -90.0), ground);
}

#[test]
fn gimbal_zero_offsets_are_subtracted() {
    // Encoder reads 10° / −80° at geometric 0° / −90°… i.e. zero offsets 10° and 10°.
    let c = chain(ChainConfig {
        gimbal: georef::chain::GimbalConfig {
            azimuth_zero_offset_deg: 10.0,
            elevation_zero_offset_deg: 10.0,
        },
        ..Default::default()
    });
    let (p, _) = locate_enu(&c, &pos(0.0, 0.0, 0.0), &gimbal_deg(10.0, -80.0), CX, CY);
    assert!(p.xy().norm() < 1e-6, "{p}");
}

#[test]
fn pos_on_payload_ignores_gimbal() {
    // The POS rides on the payload, looking along its forward axis: pitch −60° (nose down),
    // heading north → the line of sight hits the ground 40/tan60° = 23.094 m north.
    let c = chain(ChainConfig { pos_placement: PosPlacement::Payload, ..Default::default() });
    let p0 = pos(0.0, -60.0, 0.0);
    let (a, _) = locate_enu(&c, &p0, &gimbal_deg(0.0, 0.0), CX, CY);
    let (b, _) = locate_enu(&c, &p0, &gimbal_deg(37.0, -12.0), CX, CY);
    let d = 40.0 / 60f64.to_radians().tan();
    assert!((a.y - d).abs() < 2e-4 && a.x.abs() < 1e-6, "{a}");
    assert!((a - b).norm() < 1e-9);
}

#[test]
fn mount_rotation_equals_gimbal_rotation() {
    // A mount yawed 90° with gimbal azimuth 0 must look where the gimbal at 90° looks.
    let m = chain(ChainConfig { mount_rpy_deg: [0.0, 0.0, 90.0], ..Default::default() });
    let plain = chain(ChainConfig::default());
    let (a, _) = locate_enu(&m, &pos(0.0, 0.0, 0.0), &gimbal_deg(0.0, -30.0), CX, CY);
    let (b, _) = locate_enu(&plain, &pos(0.0, 0.0, 0.0), &gimbal_deg(90.0, -30.0), CX, CY);
    assert!((a - b).norm() < 1e-6);
}

// ---------- collinearity ----------

#[test]
fn nadir_opk_and_eq2() {
    let c = chain(ChainConfig::default());
    let g = gimbal_deg(0.0, -90.0);
    let pose = c.camera_pose(&pos(0.0, 0.0, 0.0), &g);
    let frame = enu();
    let eo = ExteriorOrientation::from_pose(&pose, &frame);
    // Nadir, image top = north: R = I, ω = φ = κ = 0, camera at (0, 0, 40).
    assert!((eo.rotation - Matrix3::identity()).amax() < 1e-9, "{}", eo.rotation);
    assert!((eo.centre_m - Vector3::new(0.0, 0.0, 40.0)).norm() < 1e-6);
    // Eq. 2 by hand with R = I: x = −f·ΔX/ΔZ = −f·1.294118/(−40) = +100 px; y = 0.
    let d = 40.0 * 100.0 / F_PX;
    let px =
        ground_to_pixel(&camera(BrownConrady::default()), &eo, &Vector3::new(d, 0.0, 0.0)).unwrap();
    assert!((px[0] - (CX + 100.0)).abs() < 1e-6 && (px[1] - CY).abs() < 1e-6);
    // Heading east: image right = south, so the photo x axis is (0, −1, 0): κ = −90°.
    let pose = c.camera_pose(&pos(0.0, 0.0, 90.0), &g);
    let eo = ExteriorOrientation::from_pose(&pose, &frame);
    for conv in [OpkConvention::OmegaPhiKappa, OpkConvention::PhiOmegaKappa] {
        let a = eo.opk(conv);
        assert!(a.omega_rad.abs() < 1e-9 && a.phi_rad.abs() < 1e-9);
        assert!((a.kappa_rad.to_degrees() + 90.0).abs() < 1e-7, "{conv:?} {a:?}");
    }
}

#[test]
fn tilted_30_eq2_by_hand() {
    // ω = 30°, φ = κ = 0 (either convention): R = Rx(30°); the camera (looking along −z_photo)
    // looks north-down, 30° off nadir. Centre (0, 0, 40).
    let eo = ExteriorOrientation::from_opk(
        Vector3::new(0.0, 0.0, 40.0),
        &Opk { omega_rad: 30f64.to_radians(), phi_rad: 0.0, kappa_rad: 0.0 },
        OpkConvention::OmegaPhiKappa,
    );
    let f = F_PX;
    // The principal ray hits (0, 40·tan30°, 0) = (0, 23.094, 0).
    let y30 = 40.0 * 30f64.to_radians().tan();
    let p = eo.ground_to_photo(f, &Vector3::new(0.0, y30, 0.0)).unwrap();
    assert!(p[0].abs() < 1e-9 && p[1].abs() < 1e-9, "{p:?}");
    // The nadir point (0, 0, 0): ΔX = (0, 0, −40); with R = Rx(30°): c1 = 0, c2 = sin30°,
    // c3 = cos30°: x = 0, y = −f·(−40·0.5)/(−40·0.8660) = −f·tan30° (below the centre).
    let p = eo.ground_to_photo(f, &Vector3::zeros()).unwrap();
    assert!(p[0].abs() < 1e-9 && (p[1] + f * 30f64.to_radians().tan()).abs() < 1e-9);
    // And back onto the plane Z = 0.
    let g = eo.photo_to_plane(f, p, 0.0).unwrap();
    assert!(g.norm() < 1e-9);
    // Behind the camera → None.
    assert!(eo.ground_to_photo(f, &Vector3::new(0.0, 0.0, 100.0)).is_none());
}

#[test]
fn opk_matrices_match_textbook_formulas() {
    for &(o, p, k) in &[(0.1f64, -0.2f64, 0.3f64), (-0.5, 0.4, 2.5), (0.02, 0.01, -3.0)] {
        let (so, co, sp, cp, sk, ck) = (o.sin(), o.cos(), p.sin(), p.cos(), k.sin(), k.cos());
        // Chinese textbook φ-ω-κ (Y-primary).
        let textbook = Matrix3::new(
            cp * ck - sp * so * sk,
            -cp * sk - sp * so * ck,
            -sp * co,
            co * sk,
            co * ck,
            -so,
            sp * ck + cp * so * sk,
            -sp * sk + cp * so * ck,
            cp * co,
        );
        // ω-φ-κ (X-primary), R = Rx(ω)Ry(φ)Rz(κ) written out.
        let western = Matrix3::new(
            cp * ck,
            -cp * sk,
            sp,
            co * sk + so * sp * ck,
            co * ck - so * sp * sk,
            -so * cp,
            so * sk - co * sp * ck,
            so * ck + co * sp * sk,
            co * cp,
        );
        let angles = Opk { omega_rad: o, phi_rad: p, kappa_rad: k };
        for (conv, expect) in
            [(OpkConvention::PhiOmegaKappa, textbook), (OpkConvention::OmegaPhiKappa, western)]
        {
            let eo = ExteriorOrientation::from_opk(Vector3::zeros(), &angles, conv);
            assert!((eo.rotation - expect).amax() < 1e-15, "{conv:?}");
            let back = eo.opk(conv);
            assert!((back.omega_rad - o).abs() < 1e-12);
            assert!((back.phi_rad - p).abs() < 1e-12);
            assert!((back.kappa_rad - k).abs() < 1e-12);
        }
    }
}

fn oblique_setup() -> (CameraModel, georef::chain::CameraPose) {
    let cam = camera(BrownConrady { k1: -0.15, k2: 0.05, k3: 0.0, p1: 2e-4, p2: -1e-4 });
    let c = chain(ChainConfig {
        lever_arm_m: [0.3, -0.2, 0.5],
        camera_offset_m: [0.1, 0.0, 0.05],
        boresight_rpy_deg: [0.05, -0.03, 0.1],
        mount_rpy_deg: [0.5, -0.4, 1.0],
        ..Default::default()
    });
    let p = PosPose::from_geodetic(
        &ELL,
        lat0(),
        lon0(),
        800.0,
        body_to_local(3f64.to_radians(), -2f64.to_radians(), 47f64.to_radians()),
    );
    (cam, c.camera_pose(&p, &gimbal_deg(75.0, -40.0)))
}

#[test]
fn pixel_ground_pixel_round_trip() {
    let (cam, pose) = oblique_setup();
    let frame = enu();
    let eo = ExteriorOrientation::from_pose(&pose, &frame);
    let mut worst: f64 = 0.0;
    for i in 0..=8 {
        for j in 0..=6 {
            let (u, v) = (i as f64 * 239.0 + 3.0, j as f64 * 178.0 + 2.0);
            let g = locate_pixel(&ELL, &cam, &pose, u, v, 12.0).unwrap();
            let (_, _, h) = ecef_to_geodetic(&ELL, &g);
            assert!((h - 12.0).abs() < 1e-3, "height {h}");
            let px = ground_to_pixel(&cam, &eo, &frame.to_map(&g)).unwrap();
            worst = worst.max((px[0] - u).abs()).max((px[1] - v).abs());
        }
    }
    assert!(worst < 1e-6, "worst {worst} px");
}

#[test]
fn ground_pixel_ground_round_trip() {
    let (cam, pose) = oblique_setup();
    let frame = enu();
    let eo = ExteriorOrientation::from_pose(&pose, &frame);
    // Ground points around the principal ray's footprint, at various heights.
    let centre = frame.to_map(&locate_pixel(&ELL, &cam, &pose, CX, CY, 0.0).unwrap());
    for (k, off) in [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(50.0, -30.0, 5.0),
        Vector3::new(-80.0, 60.0, -3.0),
        Vector3::new(120.0, 100.0, 20.0),
    ]
    .iter()
    .enumerate()
    {
        let gm = centre + off;
        let g_ecef = frame.to_ecef(&gm);
        let h = ecef_to_geodetic(&ELL, &g_ecef).2;
        let px = ground_to_pixel(&cam, &eo, &gm).unwrap();
        assert!(cam.contains(px[0], px[1]), "{k}: {px:?}");
        let back = locate_pixel(&ELL, &cam, &pose, px[0], px[1], h).unwrap();
        assert!((back - g_ecef).norm() < 1e-3, "{k}: {}", (back - g_ecef).norm());
        // pixel_to_photo inverts the distortion part of ground_to_pixel.
        let photo = pixel_to_photo(&cam, px[0], px[1]).unwrap();
        let ideal = eo.ground_to_photo(cam.focal_length_px, &gm).unwrap();
        assert!((photo[0] - ideal[0]).abs() < 1e-6 && (photo[1] - ideal[1]).abs() < 1e-6);
    }
    // EO → pose → EO is lossless.
    let back = ExteriorOrientation::from_pose(&eo.to_pose(&frame), &frame);
    assert!((back.rotation - eo.rotation).amax() < 1e-12);
}

// ---------- intersection ----------

#[test]
fn geodetic_ecef_against_geographiclib() {
    let path = testdata()
        .join("geodesy/GENERATED_GeographicLib-2.1.2_CartConvert_geodetic_to_ECEF_WGS84.txt");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("testdata missing at {}: {e}", path.display()));
    let mut n = 0;
    let (mut worst_fwd, mut worst_inv_h, mut worst_inv_ang) = (0.0f64, 0.0f64, 0.0f64);
    for line in text.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty()) {
        let v: Vec<f64> = line.split_whitespace().map(|x| x.parse().unwrap()).collect();
        let (lat, lon, h) = (v[0].to_radians(), v[1].to_radians(), v[2]);
        let x = Vector3::new(v[3], v[4], v[5]);
        worst_fwd = worst_fwd.max((geodetic_to_ecef(&ELL, lat, lon, h) - x).norm());
        let (la, lo, hh) = ecef_to_geodetic(&ELL, &x);
        worst_inv_h = worst_inv_h.max((hh - h).abs());
        // Horizontal error in metres (longitude is undefined at the poles).
        let dlon = if v[0].abs() < 90.0 {
            georef::interpolate::wrap_pi(lo - lon).abs() * lat.cos()
        } else {
            0.0
        };
        worst_inv_ang = worst_inv_ang.max((la - lat).abs().max(dlon) * ELL.a_m());
        n += 1;
    }
    assert!(n >= 580, "{n} rows");
    // CartConvert prints 9 decimals (1 nm).
    assert!(worst_fwd < 5e-9, "forward {worst_fwd} m");
    assert!(worst_inv_h < 1e-8, "inverse height {worst_inv_h} m");
    assert!(worst_inv_ang < 1e-8, "inverse horizontal {worst_inv_ang} m");
}

#[test]
fn ray_height_intersection_hits_the_height() {
    let o = geodetic_to_ecef(&ELL, 0.4, -1.2, 5000.0);
    let (la, lo, _) = ecef_to_geodetic(&ELL, &o);
    let ned = georef::attitude::ecef_from_ned(la, lo);
    let mut worst = 0.0f64;
    for &h in &[-50.0, 0.0, 100.0, 1200.0, 3000.0] {
        for &dep_deg in &[90.0f64, 60.0, 30.0, 10.0, 3.0] {
            for &az_deg in &[0.0f64, 45.0, 200.0] {
                let (d, a) = (dep_deg.to_radians(), az_deg.to_radians());
                let dir = Unit::new_normalize(
                    ned * Vector3::new(d.cos() * a.cos(), d.cos() * a.sin(), d.sin()),
                );
                let p = intersect_height(&ELL, &o, &dir, h).unwrap();
                let (_, _, hh) = ecef_to_geodetic(&ELL, &p);
                assert!((hh - h).abs() < 1e-5, "h {h} dep {dep_deg}: {hh}");
                worst = worst.max((hh - h).abs());
                // On the ray, in front.
                let t = (p - o).dot(&dir);
                assert!(t > 0.0 && (o + dir.as_ref() * t - p).norm() < 1e-6);
            }
        }
    }
    eprintln!("worst geodetic height error of ray/height intersections: {worst:e} m");
    // Upwards: no intersection; origin below the surface: error.
    let up = Unit::new_normalize(ned * Vector3::new(0.0, 0.0, -1.0));
    assert!(intersect_height(&ELL, &o, &up, 0.0).is_err());
    let down = Unit::new_normalize(ned * Vector3::new(0.0, 0.0, 1.0));
    assert!(intersect_height(&ELL, &o, &down, 5200.0).is_err());
}

#[test]
fn two_ray_intersection_by_hand() {
    // Ray 1 along +x from the origin; ray 2 along +y from (5, −10, 2): the common perpendicular
    // joins (5, 0, 0) and (5, 0, 2): midpoint (5, 0, 1), miss 2 m, ranges 5 m and 10 m, 90°.
    let fix = intersect_two_rays(
        &Vector3::zeros(),
        &Vector3::x_axis(),
        &Vector3::new(5.0, -10.0, 2.0),
        &Vector3::y_axis(),
        1e-3,
    )
    .unwrap();
    assert!((fix.point_ecef_m - Vector3::new(5.0, 0.0, 1.0)).norm() < 1e-12);
    assert!((fix.miss_distance_m - 2.0).abs() < 1e-12);
    assert!((fix.range1_m - 5.0).abs() < 1e-12 && (fix.range2_m - 10.0).abs() < 1e-12);
    assert!((fix.intersection_angle_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    // Behind ray 2.
    let r = intersect_two_rays(
        &Vector3::zeros(),
        &Vector3::x_axis(),
        &Vector3::new(5.0, 10.0, 2.0),
        &Vector3::y_axis(),
        1e-3,
    );
    assert!(r.is_err());
}

#[test]
fn two_frames_recover_a_ground_point() {
    // Two exposures 30 m apart along a north track at 40 m, looking at the same ground point.
    let cam = camera(BrownConrady::default());
    let c = chain(ChainConfig::default());
    let target = geodetic_to_ecef(&ELL, lat0(), lon0(), 3.0);
    let frame = enu();
    let mut rays = Vec::new();
    for north in [-15.0, 15.0] {
        let pe = frame.to_ecef(&Vector3::new(0.0, north, 40.0));
        let p = PosPose::from_ecef(&ELL, pe, body_to_local(0.0, 0.0, 0.0));
        let pose = c.camera_pose(&p, &gimbal_deg(0.0, -90.0));
        let eo = ExteriorOrientation::from_pose(&pose, &frame);
        let px = ground_to_pixel(&cam, &eo, &frame.to_map(&target)).unwrap();
        let ray = cam.pixel_to_ray_cam(px[0], px[1]).unwrap();
        rays.push((
            pose.position_ecef_m,
            Unit::new_normalize(pose.ecef_from_cam * ray.into_inner()),
        ));
    }
    let fix = intersect_two_rays(&rays[0].0, &rays[0].1, &rays[1].0, &rays[1].1, 1e-3).unwrap();
    assert!((fix.point_ecef_m - target).norm() < 1e-6);
    assert!(fix.miss_distance_m < 1e-6);
}

// ---------- covariance ----------

fn nadir_cov(sig: ChainSigmas, rates: PoseRates, pixel_sigma: f64) -> (f64, f64, Matrix3<f64>) {
    let c = chain(ChainConfig::default());
    let p = pos(0.0, 0.0, 0.0);
    let g = gimbal_deg(0.0, -90.0);
    let cov6 = c.pose_covariance(&p, &g, &rates, &sig);
    let pose = c.camera_pose(&p, &g);
    let lp = locate_with_covariance(
        &ELL,
        &camera(BrownConrady::default()),
        &pose,
        &cov6,
        CX,
        CY,
        pixel_sigma,
        0.0,
        0.0,
    )
    .unwrap();
    (lp.covariance_ned_m2[(0, 0)].sqrt(), lp.covariance_ned_m2[(1, 1)].sqrt(), lp.covariance_ned_m2)
}

#[test]
fn covariance_boresight_and_time_by_hand() {
    // Boresight pitch σ = 0.1° at 40 m nadir → σ_N = 40·0.1·π/180 = 0.069813 m, σ_E = 0.
    let (sn, se, _) = nadir_cov(
        ChainSigmas { boresight_rad: [0.0, 0.1f64.to_radians(), 0.0], ..Default::default() },
        PoseRates::default(),
        0.0,
    );
    assert!((sn - 0.069_813_170).abs() < 1e-6 && se < 1e-7, "{sn} {se}");
    // DESIGN §3: 30°/s gimbal rate, 1 ms time error, 40 m → 40·(π/6)·1e-3 = 0.020944 m
    // (elevation rate at nadir sweeps the line of sight north-south).
    let (sn, se, _) = nadir_cov(
        ChainSigmas { time_s: 1e-3, ..Default::default() },
        PoseRates { gimbal_rate_rps: [0.0, 30f64.to_radians()], ..Default::default() },
        0.0,
    );
    assert!((sn - 0.020_943_951).abs() < 1e-6 && se < 1e-7, "{sn} {se}");
    // Platform velocity 10 m/s east, 1 ms → 1 cm east.
    let (sn, se, _) = nadir_cov(
        ChainSigmas { time_s: 1e-3, ..Default::default() },
        PoseRates { velocity_ned_mps: Vector3::new(0.0, 10.0, 0.0), ..Default::default() },
        0.0,
    );
    assert!((se - 0.01).abs() < 1e-8 && sn < 1e-7, "{sn} {se}");
}

#[test]
fn covariance_pos_spec_by_hand() {
    // DESIGN §1 POS 1σ: roll 0.015°, pitch 0.005°, heading 0.015°, position 0.02 m; 0.5 px.
    // Nadir principal point at 40 m, level, heading north:
    //   σ_N² = 0.02² + (40·0.005°)² + (40·0.5/3090.909)²   (pitch tilts the LOS north)
    //   σ_E² = 0.02² + (40·0.015°)² + (40·0.5/3090.909)²   (roll tilts it west/east)
    //   heading rotates about the vertical line of sight: no effect at the principal point.
    let d = |deg: f64| 40.0 * deg.to_radians();
    let px = 40.0 * 0.5 / F_PX;
    let sn_expected = (0.02f64.powi(2) + d(0.005).powi(2) + px * px).sqrt();
    let se_expected = (0.02f64.powi(2) + d(0.015).powi(2) + px * px).sqrt();
    let (sn, se, cov) = nadir_cov(
        ChainSigmas {
            position_ned_m: [0.02, 0.02, 0.02],
            attitude_rpy_rad: [0.015f64.to_radians(), 0.005f64.to_radians(), 0.015f64.to_radians()],
            ..Default::default()
        },
        PoseRates::default(),
        0.5,
    );
    assert!((sn - sn_expected).abs() < 1e-7, "{sn} vs {sn_expected}");
    assert!((se - se_expected).abs() < 1e-7, "{se} vs {se_expected}");
    // A vertical POS error moves the nadir ray's hit point nowhere horizontally, and the
    // height is fixed by the surface: the vertical variance is ~0.
    assert!(cov[(2, 2)].abs() < 1e-10);
    // Radial 2-D σ ≈ 3.0–3.2 cm, consistent with DESIGN §9's 3.21 cm floor.
    let radial = (sn * sn + se * se).sqrt();
    assert!((0.030..0.033).contains(&radial), "{radial}");
}

#[test]
fn covariance_lever_arm_times_heading_by_hand() {
    // Lever arm 2 m to the right, heading σ 0.01 rad: the camera swings ±2·0.01 m north-south.
    let c = chain(ChainConfig { lever_arm_m: [0.0, 2.0, 0.0], ..Default::default() });
    let cov: SMatrix<f64, 6, 6> = c.pose_covariance(
        &pos(0.0, 0.0, 0.0),
        &gimbal_deg(0.0, -90.0),
        &PoseRates::default(),
        &ChainSigmas { attitude_rpy_rad: [0.0, 0.0, 0.01], ..Default::default() },
    );
    assert!((cov[(0, 0)].sqrt() - 0.02).abs() < 1e-9, "{}", cov[(0, 0)]);
    assert!(cov[(1, 1)].abs() < 1e-12);
    // Heading error is a rotation about the vertical (NED z): attitude σ_z = 0.01.
    assert!((cov[(5, 5)].sqrt() - 0.01).abs() < 1e-9);
    assert!(cov[(3, 3)].abs() < 1e-14 && cov[(4, 4)].abs() < 1e-14);
}

#[test]
fn covariance_lever_arm_and_zero_offset_tolerances_by_hand() {
    // Heading east, lever arm σ 0.1 m forward and 0.02 m down: the camera centre is uncertain
    // by 0.1 m east and 0.02 m down, nothing north, and its attitude not at all.
    let c = chain(ChainConfig { lever_arm_m: [1.0, 0.0, 0.0], ..Default::default() });
    let cov: SMatrix<f64, 6, 6> = c.pose_covariance(
        &pos(0.0, 0.0, 90.0),
        &gimbal_deg(0.0, -90.0),
        &PoseRates::default(),
        &ChainSigmas { lever_arm_m: [0.1, 0.0, 0.02], ..Default::default() },
    );
    assert!((cov[(1, 1)].sqrt() - 0.1).abs() < 1e-9, "{cov}");
    assert!((cov[(2, 2)].sqrt() - 0.02).abs() < 1e-9, "{cov}");
    assert!(cov[(0, 0)].abs() < 1e-12 && cov.fixed_view::<3, 3>(3, 3).norm() < 1e-14);
    // An elevation zero-offset σ of 0.1° at nadir from 40 m tilts the line of sight like a
    // boresight pitch: σ_N = 40·0.1·π/180 m; an azimuth zero-offset σ turns the nadir line of
    // sight about itself: nothing at the principal point.
    let (sn, se, _) = nadir_cov(
        ChainSigmas {
            zero_offset_rad: [0.5f64.to_radians(), 0.1f64.to_radians()],
            ..Default::default()
        },
        PoseRates::default(),
        0.0,
    );
    assert!((sn - 0.069_813_170).abs() < 1e-6 && se < 1e-7, "{sn} {se}");
    // In quadrature with the encoder σ.
    let (sn2, _, _) = nadir_cov(
        ChainSigmas {
            gimbal_rad: [0.0, 0.1f64.to_radians()],
            zero_offset_rad: [0.0, 0.1f64.to_radians()],
            ..Default::default()
        },
        PoseRates::default(),
        0.0,
    );
    assert!((sn2 - 0.069_813_170 * 2f64.sqrt()).abs() < 1e-6, "{sn2}");
}

#[test]
fn chain_config_from_toml() {
    let c: ChainConfig = toml::from_str(
        r#"
        pos_placement = "payload"
        lever_arm_m = [0.1, 0.2, 0.3]
        boresight_rpy_deg = [0.01, 0.02, 0.03]
        [gimbal]
        azimuth_zero_offset_deg = 1.5
        "#,
    )
    .unwrap();
    assert_eq!(c.pos_placement, PosPlacement::Payload);
    assert_eq!(c.gimbal.azimuth_zero_offset_deg, 1.5);
    assert_eq!(c.mount_rpy_deg, [0.0; 3]);
    let bad = toml::from_str::<ChainConfig>("lever_arm = [0, 0, 0]");
    assert!(bad.is_err(), "unknown keys must be rejected");
}

#[test]
fn covariance_time_error_through_body_rate_by_hand() {
    // Yaw rate 0.1 rad/s (body z = down, heading north), lever arm 2 m to the right, δt σ 1 ms:
    // the attitude error is a rotation about NED z of 0.1·1e-3 = 1e-4 rad, and the lever arm
    // swings the camera 2·1e-4 = 2e-4 m north-south (right = east; rotating east about down
    // moves it towards south).
    let c = chain(ChainConfig { lever_arm_m: [0.0, 2.0, 0.0], ..Default::default() });
    let cov = c.pose_covariance(
        &pos(0.0, 0.0, 0.0),
        &gimbal_deg(0.0, -90.0),
        &PoseRates { body_rate_rps: Vector3::new(0.0, 0.0, 0.1), ..Default::default() },
        &ChainSigmas { time_s: 1e-3, ..Default::default() },
    );
    assert!((cov[(5, 5)].sqrt() - 1e-4).abs() < 1e-10, "{}", cov[(5, 5)]);
    assert!((cov[(0, 0)].sqrt() - 2e-4).abs() < 1e-9, "{}", cov[(0, 0)]);
    // Position north and attitude z errors are perfectly anti-correlated (yaw + moves the right
    // arm towards the south): correlation −1.
    let rho = cov[(0, 5)] / (cov[(0, 0)] * cov[(5, 5)]).sqrt();
    assert!((rho + 1.0).abs() < 1e-6, "{rho}");
}

/// Property test: for random POS attitudes, gimbal angles, lever arms, boresights, distortion
/// and pixels, pixel → ground (ellipsoid at height h) → pixel (collinearity, eq. 2) returns the
/// pixel, and the ground point has geodetic height h.
mod random_geometry {
    use super::ELL;
    use georef::attitude::body_to_local;
    use georef::camera::{BrownConrady, CameraConfig, CameraModel};
    use georef::chain::{ChainConfig, GimbalAngles, KinematicChain, PosPlacement, PosPose};
    use georef::collinearity::{ExteriorOrientation, MappingFrame, ground_to_pixel};
    use georef::intersect::{IntersectError, ecef_to_geodetic, locate_pixel};
    use proptest::prelude::*;
    use proptest::test_runner::{Config, FileFailurePersistence};

    proptest! {
        #![proptest_config(Config {
            cases: 512,
            failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
            ..Config::default()
        })]
        #[test]
        fn pixel_ground_pixel(
            lat_deg in -80.0f64..80.0,
            lon_deg in -180.0f64..180.0,
            alt_m in 20.0f64..3000.0,
            ground_m in -50.0f64..15.0,
            roll_deg in -20.0f64..20.0,
            pitch_deg in -20.0f64..20.0,
            az_deg in 0.0f64..360.0,
            g_az_deg in -180.0f64..180.0,
            g_el_deg in -90.0f64..-20.0,
            lever in prop::array::uniform3(-3.0f64..3.0),
            bs in prop::array::uniform3(-0.5f64..0.5),
            payload in any::<bool>(),
            k1 in -0.2f64..0.1,
            p1 in -1e-3f64..1e-3,
            u in 0.0f64..1919.0,
            v in 0.0f64..1079.0,
        ) {
            let cam = CameraModel::from_config(&CameraConfig {
                image_width_px: 1920,
                image_height_px: 1080,
                pixel_pitch_um: Some(5.5),
                focal_length_mm: Some(17.0),
                focal_length_px: None,
                principal_point_offset_px: [4.0, -3.0],
                distortion: BrownConrady { k1, k2: 0.02, k3: 0.0, p1, p2: -p1 / 2.0 },
                sigma: Default::default(),
            })
            .unwrap();
            let chain = KinematicChain::from_config(&ChainConfig {
                pos_placement: if payload { PosPlacement::Payload } else { PosPlacement::Base },
                lever_arm_m: lever,
                boresight_rpy_deg: bs,
                mount_rpy_deg: if payload { [0.0, -60.0, 0.0] } else { [0.0; 3] },
                ..Default::default()
            })
            .unwrap();
            let pos = PosPose::from_geodetic(
                &ELL,
                lat_deg.to_radians(),
                lon_deg.to_radians(),
                alt_m,
                body_to_local(roll_deg.to_radians(), pitch_deg.to_radians(), az_deg.to_radians()),
            );
            let pose = chain.camera_pose(
                &pos,
                &GimbalAngles { azimuth_rad: g_az_deg.to_radians(), elevation_rad: g_el_deg.to_radians() },
            );
            let g = match locate_pixel(&ELL, &cam, &pose, u, v, ground_m) {
                Ok(g) => g,
                // Rays above the horizon are legitimately rejected.
                Err(IntersectError::NoIntersection { .. }) => return Ok(()),
                Err(e) => panic!("{e}"),
            };
            let (_, _, h) = ecef_to_geodetic(&ELL, &g);
            prop_assert!((h - ground_m).abs() < 1e-5, "height {h} vs {ground_m}");
            let frame = MappingFrame::local_enu(&ELL, lat_deg.to_radians(), lon_deg.to_radians(), 0.0);
            let eo = ExteriorOrientation::from_pose(&pose, &frame);
            let px = ground_to_pixel(&cam, &eo, &frame.to_map(&g)).unwrap();
            // 1e-5 px: ECEF coordinates carry ~1 nm (≈ 1e-9 px·f/range), far below this.
            prop_assert!((px[0] - u).abs() < 1e-5 && (px[1] - v).abs() < 1e-5, "{px:?} vs ({u}, {v})");
        }
    }
}

#[test]
fn two_ray_covariance_by_hand() {
    use georef::intersect::intersect_two_rays_with_covariance;
    // Nadir cameras heading north at (N = −15, 40 m) and (N = +15, 40 m) above a ground point P.
    // A pixel error δ moves a ray's footprint at depth Z = 40 m by s = 40·δ/f (σ_s = 6.47 mm for
    // 0.5 px). East: both rays shift independently, the midpoint by the mean → σ_E = σ_s/√2.
    // North/down (in the N-Z plane the rays meet): with footprints shifted s1, s2 the lines
    // N = s1 − (15 + s1)·Z/40 and N = s2 + (15 − s2)·Z/40 meet at Z/40 ≈ (s1 − s2)/30,
    // N ≈ (s1 + s2)/2 → σ_N = σ_s/√2, σ_D = (40/30)·√2·σ_s.
    let cam = camera(BrownConrady::default());
    let c = chain(ChainConfig::default());
    let frame = enu();
    let target = frame.to_ecef(&Vector3::zeros());
    let mut obs = Vec::new();
    for north in [-15.0, 15.0] {
        let pe = frame.to_ecef(&Vector3::new(0.0, north, 40.0));
        let p = PosPose::from_ecef(&ELL, pe, body_to_local(0.0, 0.0, 0.0));
        let pose = c.camera_pose(&p, &gimbal_deg(0.0, -90.0));
        let eo = ExteriorOrientation::from_pose(&pose, &frame);
        let px = ground_to_pixel(&cam, &eo, &frame.to_map(&target)).unwrap();
        obs.push(RayObservation {
            camera: &cam,
            pose,
            pose_covariance: SMatrix::zeros(),
            u_px: px[0],
            v_px: px[1],
            pixel_sigma_px: 0.5,
        });
    }
    let (fix, cov) = intersect_two_rays_with_covariance(&ELL, &obs[0], &obs[1], 1e-3).unwrap();
    assert!((fix.point_ecef_m - target).norm() < 1e-6);
    let s = 40.0 * 0.5 / F_PX;
    let half = s / 2f64.sqrt();
    assert!((cov[(0, 0)].sqrt() - half).abs() < 1e-6, "σN {}", cov[(0, 0)].sqrt());
    assert!((cov[(1, 1)].sqrt() - half).abs() < 1e-6, "σE {}", cov[(1, 1)].sqrt());
    let sd = 40.0 / 30.0 * 2f64.sqrt() * s;
    assert!((cov[(2, 2)].sqrt() - sd).abs() < 1e-5, "σD {} vs {sd}", cov[(2, 2)].sqrt());
    // Camera 1 position σ east 1 cm only: ray 1 shifts east 1 cm, the midpoint half of it.
    let mut a = obs[0];
    let mut b = obs[1];
    a.pixel_sigma_px = 0.0;
    b.pixel_sigma_px = 0.0;
    a.pose_covariance[(1, 1)] = 1e-4;
    let (_, cov) = intersect_two_rays_with_covariance(&ELL, &a, &b, 1e-3).unwrap();
    assert!((cov[(1, 1)].sqrt() - 0.005).abs() < 1e-8, "{}", cov[(1, 1)].sqrt());
    assert!(cov[(0, 0)].abs() < 1e-12 && cov[(2, 2)].abs() < 1e-12);
}

/// `n` nadir cameras at 40 m on a north line from −span/2 to +span/2, looking at the ground
/// point under the middle, with the pixel each sees it at.
fn nadir_line(
    cam: &CameraModel,
    n: usize,
    span_m: f64,
    pose_cov: SMatrix<f64, 6, 6>,
) -> (Vec<RayObservation<'_>>, Vector3<f64>) {
    let c = chain(ChainConfig::default());
    let frame = enu();
    let target = frame.to_ecef(&Vector3::zeros());
    let obs = (0..n)
        .map(|k| {
            let north = -span_m / 2.0 + span_m * k as f64 / (n - 1) as f64;
            let pe = frame.to_ecef(&Vector3::new(0.0, north, 40.0));
            let p = PosPose::from_ecef(&ELL, pe, body_to_local(0.0, 0.0, 0.0));
            let pose = c.camera_pose(&p, &gimbal_deg(0.0, -90.0));
            let eo = ExteriorOrientation::from_pose(&pose, &frame);
            let px = ground_to_pixel(cam, &eo, &frame.to_map(&target)).unwrap();
            RayObservation {
                camera: cam,
                pose,
                pose_covariance: pose_cov,
                u_px: px[0],
                v_px: px[1],
                pixel_sigma_px: 0.5,
            }
        })
        .collect();
    (obs, target)
}

#[test]
fn multi_ray_with_two_rays_is_the_two_ray_midpoint_by_hand() {
    // The symmetric pair of `two_ray_covariance_by_hand`: equal weights, so the least-squares
    // point is the midpoint of the common perpendicular and its σ the same by-hand values.
    use georef::intersect::intersect_rays_with_covariance;
    let cam = camera(BrownConrady::default());
    let (obs, target) = nadir_line(&cam, 2, 30.0, SMatrix::zeros());
    let fix = intersect_rays_with_covariance(&ELL, &obs, &[0, 1], None, 1e-3).unwrap();
    assert!((fix.point_ecef_m - target).norm() < 1e-6, "{}", (fix.point_ecef_m - target).norm());
    assert_eq!(fix.rays, 2);
    assert!(fix.rms_miss_m < 1e-6);
    let cov = fix.covariance_ned_m2;
    let s = 40.0 * 0.5 / F_PX;
    let half = s / 2f64.sqrt();
    assert!((cov[(0, 0)].sqrt() - half).abs() < 1e-6, "σN {}", cov[(0, 0)].sqrt());
    assert!((cov[(1, 1)].sqrt() - half).abs() < 1e-6, "σE {}", cov[(1, 1)].sqrt());
    let sd = 40.0 / 30.0 * 2f64.sqrt() * s;
    assert!((cov[(2, 2)].sqrt() - sd).abs() < 1e-5, "σD {} vs {sd}", cov[(2, 2)].sqrt());
    // Too narrow a spread is refused.
    let narrow = intersect_rays_with_covariance(&ELL, &obs, &[0, 1], None, 1.0);
    assert!(matches!(narrow, Err(IntersectError::ParallelRays { .. })), "{narrow:?}");
    assert!(matches!(
        intersect_rays_with_covariance(&ELL, &obs[..1], &[0], None, 1e-3),
        Err(IntersectError::TooFewRays { rays: 1 })
    ));
}

#[test]
fn multi_ray_covariance_matches_monte_carlo_with_gauss_markov_pose_errors() {
    // 8 exposures 2 s apart along a 40 m baseline at 40 m; each camera pose error is a
    // Gauss–Markov draw (τ = 10 s: ρ = e^(−0.2) between neighbours) with σ 2 cm per position
    // axis and 0.1 mrad per attitude axis, pixels 0.5 px white. 4000 simulated flights through
    // the same estimator; the empirical covariance of the located point must match the predicted
    // one within 10 % in variance (a variance from 4000 draws scatters by √(2/4000) = 2.2 %).
    // The same prediction with independent pose errors is far off in height, so the test can
    // tell whether the correlation is modelled.
    use georef::intersect::intersect_rays_with_covariance;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let cam = camera(BrownConrady::default());
    let sig = [0.02, 0.02, 0.02, 1e-4, 1e-4, 1e-4];
    let pose_cov =
        SMatrix::<f64, 6, 6>::from_diagonal(&SVector::<f64, 6>::from(sig.map(|s| s * s)));
    let (obs, target) = nadir_line(&cam, 8, 40.0, pose_cov);
    let times: Vec<i64> = (0..8).map(|k| k * 2_000_000_000).collect();
    let tau = 10_000_000_000;
    let predicted = intersect_rays_with_covariance(&ELL, &obs, &times, Some(tau), 1e-3).unwrap();
    let independent = intersect_rays_with_covariance(&ELL, &obs, &times, None, 1e-3).unwrap();
    let rho = (-0.2f64).exp();
    let frame = enu();
    let ned_from_ecef = georef::attitude::ecef_from_ned(lat0(), lon0()).inverse();
    let _ = &frame;
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let draws = 4000;
    let mut acc = Matrix3::<f64>::zeros();
    for _ in 0..draws {
        let mut e = [0.0f64; 6].map(|_| unit.sample(&mut rng));
        let mut moved = obs.clone();
        for (k, o) in moved.iter_mut().enumerate() {
            if k > 0 {
                for x in &mut e {
                    *x = rho * *x + (1.0 - rho * rho).sqrt() * unit.sample(&mut rng);
                }
            }
            let (lat, lon, _) = georef::intersect::ecef_to_geodetic(&ELL, &o.pose.position_ecef_m);
            let ecef_from_ned = georef::attitude::ecef_from_ned(lat, lon);
            let dp = Vector3::new(e[0] * sig[0], e[1] * sig[1], e[2] * sig[2]);
            let dth = Vector3::new(e[3] * sig[3], e[4] * sig[4], e[5] * sig[5]);
            o.pose.position_ecef_m += ecef_from_ned * dp;
            o.pose.ecef_from_cam = nalgebra::UnitQuaternion::from_scaled_axis(ecef_from_ned * dth)
                * o.pose.ecef_from_cam;
            o.u_px += 0.5 * unit.sample(&mut rng);
            o.v_px += 0.5 * unit.sample(&mut rng);
        }
        let fix = intersect_rays_with_covariance(&ELL, &moved, &times, Some(tau), 1e-3).unwrap();
        let d = ned_from_ecef * (fix.point_ecef_m - target);
        acc += d * d.transpose();
    }
    let empirical = acc / draws as f64;
    let p = predicted.covariance_ned_m2;
    for k in 0..3 {
        let ratio = empirical[(k, k)] / p[(k, k)];
        eprintln!(
            "axis {k}: empirical σ {:.4} m, predicted {:.4} m (independent model {:.4} m), ratio {ratio:.3}",
            empirical[(k, k)].sqrt(),
            p[(k, k)].sqrt(),
            independent.covariance_ned_m2[(k, k)].sqrt()
        );
        assert!((0.9..1.1).contains(&ratio), "axis {k}: empirical/predicted variance {ratio:.3}");
    }
    let wrong = empirical[(2, 2)] / independent.covariance_ned_m2[(2, 2)];
    assert!(
        !(0.8..1.25).contains(&wrong),
        "the independent model is not distinguishable: {wrong:.3}"
    );
}

#[test]
fn tower_crane_footprint_matches_the_paper() {
    // Paper §4.3 / DESIGN §7: nadir camera at 40 m, f = 17 mm, 10.56 mm × 5.94 mm sensor →
    // 24.8 m × 14 m footprint (40·10.56/17 = 24.847 m, 40·5.94/17 = 13.976 m). The sensor edges
    // are the outer pixel edges, u = −0.5 … 1919.5 and v = −0.5 … 1079.5.
    let c = chain(ChainConfig::default());
    let g = gimbal_deg(0.0, -90.0);
    let p0 = pos(0.0, 0.0, 0.0);
    let (tl, _) = locate_enu(&c, &p0, &g, -0.5, -0.5);
    let (br, _) = locate_enu(&c, &p0, &g, 1919.5, 1079.5);
    let width = br.x - tl.x;
    let height = tl.y - br.y; // image top = north
    assert!((width - 40.0 * 10.56 / 17.0).abs() < 1e-4, "{width}");
    assert!((height - 40.0 * 5.94 / 17.0).abs() < 1e-4, "{height}");
}

/// The mounting's full covariance (a calibration's): with no correlation it gives exactly what
/// the independent σ's give; with the correlation a calibration at nadir finds between the
/// boresight pitch and the elevation zero offset (the same rotation axis: only their difference
/// p − z tilts the line of sight), their effect on the located point cancels, where treating
/// them as independent adds them in quadrature.
#[test]
fn a_correlated_mounting_covariance_enters_as_a_whole() {
    use georef::chain::MOUNTING_PARAMETERS;
    let s = 0.1f64.to_radians();
    let lever = [0.03, 0.02, 0.05];
    let independent = ChainSigmas {
        boresight_rad: [s, s, s],
        lever_arm_m: lever,
        zero_offset_rad: [s, s],
        ..Default::default()
    };
    let sig8 = [s, s, s, lever[0], lever[1], lever[2], s, s];
    let diag = SMatrix::<f64, 8, 8>::from_diagonal(&SVector::from(sig8.map(|x| x * x)));
    let full = ChainSigmas { mounting_covariance: Some(diag), ..Default::default() };
    let (_, _, a) = nadir_cov(independent, PoseRates::default(), 0.0);
    let (_, _, b) = nadir_cov(full, PoseRates::default(), 0.0);
    assert!((a - b).norm() < 1e-12 * a.norm(), "{a} vs {b}");

    let (p, z) = (
        MOUNTING_PARAMETERS.iter().position(|n| *n == "boresight_pitch").unwrap(),
        MOUNTING_PARAMETERS.iter().position(|n| *n == "elevation_zero_offset").unwrap(),
    );
    let pair = |rho: f64| {
        let mut m = SMatrix::<f64, 8, 8>::zeros();
        m[(p, p)] = s * s;
        m[(z, z)] = s * s;
        m[(p, z)] = rho * s * s;
        m[(z, p)] = rho * s * s;
        nadir_cov(
            ChainSigmas { mounting_covariance: Some(m), ..Default::default() },
            PoseRates::default(),
            0.0,
        )
        .0
    };
    // 40 m · 0.1° = 0.0698 m each; uncorrelated √2 of that; fully correlated 0.
    assert!((pair(0.0) - 0.069_813_170 * 2f64.sqrt()).abs() < 1e-6, "{}", pair(0.0));
    assert!(pair(1.0) < 1e-6, "ρ = +1: {}", pair(1.0));
    assert!((pair(-1.0) - 2.0 * 0.069_813_170).abs() < 1e-6, "ρ = −1: {}", pair(-1.0));
}
