//! Geodetic (latitude, longitude, ellipsoidal height) ⇄ Earth-centred Earth-fixed Cartesian
//! coordinates.
//!
//! The forward direction is the closed form `X = (N + h) cosφ cosλ`, `Y = (N + h) cosφ sinλ`,
//! `Z = (N(1 − e²) + h) sinφ`. The reverse direction is the analytical solution of H. Vermeille,
//! *An analytical method to transform geocentric into geodetic coordinates*, J. Geod. 85 (2011)
//! 105–117, which is exact (rounding-limited, nanometres) everywhere, including the poles, the
//! equatorial plane and points deep inside the Earth (inside the evolute of the meridian
//! ellipse). Prolate ellipsoids are handled by exchanging the roles of the axis and the equator.
//!
//! ```
//! use georef::{Ecef, Ellipsoid, Geodetic};
//!
//! let w = Ellipsoid::WGS84;
//! let e: Ecef = w.geodetic_to_ecef(&Geodetic::from_degrees(47.0, 8.0, 500.0));
//! let g: Geodetic = w.ecef_to_geodetic(&e);
//! assert!((g.height_m - 500.0).abs() < 1e-8);
//! ```

use nalgebra::Vector3;

use crate::ellipsoid::Ellipsoid;

/// Geodetic coordinates on an ellipsoid: latitude and longitude in radians, ellipsoidal height
/// in metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Geodetic {
    /// Geodetic latitude φ in radians, positive north, in [−π/2, π/2].
    pub lat_rad: f64,
    /// Longitude λ in radians, positive east.
    pub lon_rad: f64,
    /// Height above the ellipsoid along the normal, in metres.
    pub height_m: f64,
}

impl Geodetic {
    /// Builds from radians and metres.
    pub const fn new(lat_rad: f64, lon_rad: f64, height_m: f64) -> Self {
        Geodetic { lat_rad, lon_rad, height_m }
    }

    /// Builds from latitude and longitude in degrees and height in metres.
    pub fn from_degrees(lat_deg: f64, lon_deg: f64, height_m: f64) -> Self {
        Geodetic { lat_rad: lat_deg.to_radians(), lon_rad: lon_deg.to_radians(), height_m }
    }

    /// Latitude in degrees.
    pub fn lat_deg(&self) -> f64 {
        self.lat_rad.to_degrees()
    }

    /// Longitude in degrees.
    pub fn lon_deg(&self) -> f64 {
        self.lon_rad.to_degrees()
    }
}

/// Earth-centred Earth-fixed Cartesian coordinates in metres (X towards lat 0 lon 0, Z towards
/// the north pole).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ecef {
    /// X in metres.
    pub x_m: f64,
    /// Y in metres.
    pub y_m: f64,
    /// Z in metres.
    pub z_m: f64,
}

impl Ecef {
    /// Builds from metres.
    pub const fn new(x_m: f64, y_m: f64, z_m: f64) -> Self {
        Ecef { x_m, y_m, z_m }
    }

    /// As an nalgebra column vector `[x, y, z]ᵀ` (metres).
    pub fn to_vector(&self) -> Vector3<f64> {
        Vector3::new(self.x_m, self.y_m, self.z_m)
    }

    /// From an nalgebra column vector `[x, y, z]ᵀ` (metres).
    pub fn from_vector(v: &Vector3<f64>) -> Self {
        Ecef { x_m: v.x, y_m: v.y, z_m: v.z }
    }

    /// Euclidean distance to another point in metres.
    pub fn distance_m(&self, other: &Ecef) -> f64 {
        (self.to_vector() - other.to_vector()).norm()
    }
}

impl Ellipsoid {
    /// Geodetic → ECEF (closed form).
    pub fn geodetic_to_ecef(&self, g: &Geodetic) -> Ecef {
        let (sphi, cphi) = g.lat_rad.sin_cos();
        let (slam, clam) = g.lon_rad.sin_cos();
        let e2 = self.e2();
        let n = self.a_m() / (1.0 - e2 * sphi * sphi).sqrt();
        let r = (n + g.height_m) * cphi;
        Ecef { x_m: r * clam, y_m: r * slam, z_m: (n * (1.0 - e2) + g.height_m) * sphi }
    }

    /// ECEF → geodetic (Vermeille 2011, exact everywhere).
    ///
    /// On the polar axis the longitude is `atan2(y, x)` of the signed zeros (0 or ±π); the
    /// longitude is returned in (−π, π].
    pub fn ecef_to_geodetic(&self, p: &Ecef) -> Geodetic {
        let lon_rad = p.y_m.atan2(p.x_m);
        let r = p.x_m.hypot(p.y_m);
        let (lat_rad, height_m) = if self.f() >= 0.0 {
            let (num, den, h) = meridian_foot_oblate(self.a_m(), self.e2(), r, p.z_m);
            (num.atan2(den), h)
        } else {
            // Prolate: in the meridian plane, swap the axis and the equator. The ellipse then
            // has semi-major axis b along the old polar axis and semi-minor a along the old
            // equatorial direction; the normal's angle φ' from the new major axis is
            // 90° − |φ|.
            let b = self.b_m();
            let e2_swapped = 1.0 - (self.a_m() / b).powi(2);
            let (num, den, h) = meridian_foot_oblate(b, e2_swapped, p.z_m.abs(), r);
            // num ∝ sin φ' = cos φ, den ∝ cos φ' = |sin φ|.
            (den.copysign(p.z_m).atan2(num), h)
        };
        Geodetic { lat_rad, lon_rad, height_m }
    }
}

/// Solves the meridian-plane problem for an oblate ellipse (semi-major `a`, `0 ≤ e² < 1`) and
/// the point at distance `r ≥ 0` from the axis and `z` along it.
///
/// Returns `(sin-like, cos-like, h)`: the latitude is `atan2` of the first two (which are
/// proportional to sin φ and cos φ) and `h` is the ellipsoidal height.
fn meridian_foot_oblate(a: f64, e2: f64, r: f64, z: f64) -> (f64, f64, f64) {
    let e4 = e2 * e2;
    let one_m_e2 = 1.0 - e2;
    // Vermeille's normalised coordinates.
    let p = (r / a).powi(2);
    let q = one_m_e2 * (z / a).powi(2);
    let rr = (p + q - e4) / 6.0;
    if e4 * q == 0.0 && rr <= 0.0 {
        // On the equatorial plane within the evolute (r ≤ a e²), or a sphere at its centre:
        // the general formulas give 0/0. The nearest foot points are at
        // tan²φ = (e⁴ − p)/(p(1 − e²)), with h = −a √(1 − e²) √(e² − p)/e.
        if e2 == 0.0 {
            // Sphere, at the centre: any direction; choose the pole on z's side.
            return (1.0_f64.copysign(z), 0.0, -a);
        }
        let num = ((e4 - p) / one_m_e2).max(0.0).sqrt().copysign(z);
        let den = p.sqrt();
        let h = -a * one_m_e2.sqrt() * (e2 - p).max(0.0).sqrt() / e2.sqrt();
        return (num, den, h);
    }
    // Multiply Vermeille's s by r³ and t by r so that r = 0 never divides.
    let big_s = e4 * p * q / 4.0; // = s r³
    let r2 = rr * rr;
    let r3 = rr * r2;
    let disc = big_s * (2.0 * r3 + big_s); // = r⁶ s (2 + s)
    let u = if disc >= 0.0 {
        // One real root. T³ = r³ (1 + s ± √(s(2+s))); both signs give the same u, so take the
        // one that adds magnitudes (no cancellation).
        let base = r3 + big_s;
        let t3 = base + disc.sqrt().copysign(base);
        let t = t3.cbrt();
        rr + t + if t != 0.0 { r2 / t } else { 0.0 }
    } else {
        // Inside the evolute (r < 0, −2 < s < 0): t³ = e^{iθ} and t + 1/t = 2 cos(θ/3).
        let theta = (-disc).sqrt().atan2(-(r3 + big_s));
        rr + 2.0 * rr * (theta / 3.0).cos()
    };
    let v = (u * u + e4 * q).sqrt();
    // u + v > 0; for u < 0 evaluate it without cancellation.
    let uv = if u < 0.0 { e4 * q / (v - u) } else { u + v };
    let w = (e2 * (uv - q) / (2.0 * v)).max(0.0);
    let k = uv / ((uv + w * w).sqrt() + w);
    // D = k r/(k + e²); tan φ = z/D; h = (k + e² − 1)/k · √(D² + z²).
    let zk = z / k;
    let rk = r / (k + e2);
    // Vermeille's h = (1 − (1 − e²)/k)·√(D² + z²) cancels in its first factor (k ≈ 1 − e²).
    // Given φ, h = r cosφ + z sinφ − a√(1 − e² sin²φ) is better conditioned and first-order
    // insensitive to an error in φ (the distance to the foot point is stationary there).
    let hyp = zk.hypot(rk);
    let (sphi, cphi) = (zk / hyp, rk / hyp);
    let h = r * cphi + z * sphi - a * (1.0 - e2 * sphi * sphi).sqrt();
    (zk, rk, h)
}

/// Geodetic (latitude, longitude in radians, ellipsoidal height in m) → ECEF (m), through
/// [`Ellipsoid::geodetic_to_ecef`], on bare vectors.
pub fn geodetic_to_ecef(ell: &Ellipsoid, lat_rad: f64, lon_rad: f64, h_m: f64) -> Vector3<f64> {
    ell.geodetic_to_ecef(&Geodetic { lat_rad, lon_rad, height_m: h_m }).to_vector()
}

/// Rotation ECEF → local NED (rows north, east, down in ECEF) at the geodetic latitude and
/// longitude of `p`, without trigonometry: [`crate::local::rotation_ecef_to_ned`] of the
/// latitude from one step of Bowring's (1976) iteration (parametric latitude `β` from
/// `tan β = a·z/(b·r)`, then `tan φ = (z + e′²·b·sin³β)/(r − e²·a·cos³β)`, sines and cosines
/// by normalising), the longitude's sine and cosine from `y/r` and `x/r` (`r = 0`, on the axis:
/// longitude 0). The latitude is within 1.5e-13 rad of [`ecef_to_geodetic`]'s for heights
/// from −1 to 10 km and 1.3e-12 rad at 30 km (this module's tests), so the frame agrees to
/// about that. A prolate ellipsoid takes the exact latitude and its sine and cosine.
pub fn rotation_ecef_to_ned_at(ell: &Ellipsoid, p: &Vector3<f64>) -> nalgebra::Matrix3<f64> {
    let r = (p.x * p.x + p.y * p.y).sqrt();
    let (sp, cp) = if ell.f() < 0.0 {
        ecef_to_geodetic(ell, p).0.sin_cos()
    } else {
        let (a, b, e2) = (ell.a_m(), ell.b_m(), ell.e2());
        let ep2 = e2 / (1.0 - e2);
        let (cb, sb) = (r * b, p.z * a);
        let nb = (cb * cb + sb * sb).sqrt();
        let (cb, sb) = (cb / nb, sb / nb);
        let num = p.z + ep2 * b * sb * sb * sb;
        let den = r - e2 * a * cb * cb * cb;
        let n = (num * num + den * den).sqrt();
        (num / n, den / n)
    };
    let (sl, cl) = if r > 0.0 { (p.y / r, p.x / r) } else { (0.0, 1.0) };
    #[rustfmt::skip]
    let m = nalgebra::Matrix3::new(
        -sp * cl, -sp * sl,  cp,
        -sl,       cl,       0.0,
        -cp * cl, -cp * sl, -sp,
    );
    m
}

/// ECEF (m) → geodetic `(lat_rad, lon_rad, h_m)`, through the exact
/// [`Ellipsoid::ecef_to_geodetic`] (Vermeille 2011), as a tuple.
pub fn ecef_to_geodetic(ell: &Ellipsoid, p: &Vector3<f64>) -> (f64, f64, f64) {
    let g = ell.ecef_to_geodetic(&Ecef::from_vector(p));
    (g.lat_rad, g.lon_rad, g.height_m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_trigonometry_free_frame_is_the_geodetic_one() {
        // Bowring's one step against the exact latitude: all latitudes (poles and equator
        // included), longitudes, heights −1 km to 30 km.
        let ell = Ellipsoid::WGS84;
        let mut worst = [0.0f64; 2];
        for i in 0..=180 {
            let lat = (-90.0 + i as f64).to_radians();
            for j in 0..12 {
                let lon = (-180.0 + 30.0 * j as f64 + 0.37 * i as f64).to_radians();
                for (k, h) in
                    [-1000.0, 0.0, 150.0, 3000.0, 10_000.0, 30_000.0].into_iter().enumerate()
                {
                    let p = geodetic_to_ecef(&ell, lat, lon, h);
                    let (la, lo, _) = ecef_to_geodetic(&ell, &p);
                    let exact = crate::local::rotation_ecef_to_ned(la, lo);
                    let d = (rotation_ecef_to_ned_at(&ell, &p) - exact).amax();
                    let w = &mut worst[usize::from(k == 5)];
                    *w = w.max(d);
                }
            }
        }
        assert!(worst[0] < 3e-13, "−1 to 10 km: {:e}", worst[0]);
        assert!(worst[1] < 3e-12, "30 km: {:e}", worst[1]);
    }

    #[test]
    fn geographiclib_doc_example() {
        // GeographicLib CartConvert docs: 33.3 44.4 6000 → 3816209.60 3737108.55 3485109.57.
        let e = Ellipsoid::WGS84.geodetic_to_ecef(&Geodetic::from_degrees(33.3, 44.4, 6000.0));
        assert!((e.x_m - 3_816_209.60).abs() < 0.006);
        assert!((e.y_m - 3_737_108.55).abs() < 0.006);
        assert!((e.z_m - 3_485_109.57).abs() < 0.006);
    }

    #[test]
    fn centre_and_equatorial_disc() {
        let w = Ellipsoid::WGS84;
        let g = w.ecef_to_geodetic(&Ecef::new(0.0, 0.0, 0.0));
        assert!((g.height_m + w.b_m()).abs() < 1e-6, "{g:?}");
        assert!((g.lat_rad.abs() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // A point on the equatorial plane inside the evolute round-trips.
        let p = Ecef::new(1000.0, 0.0, 0.0);
        let g = w.ecef_to_geodetic(&p);
        assert!(w.geodetic_to_ecef(&g).distance_m(&p) < 1e-8, "{g:?}");
    }
}
