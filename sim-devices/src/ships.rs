//! Ships on the sea surface: the scenario's `[[ships]]` moved exactly through their manoeuvres.
//!
//! A ship's reference point moves in the site's local frame (see `SCENARIO.md`: the site's
//! tangent-plane point `(north, east)` taken to the ellipsoidal height `site.h_m`, the sea
//! surface). Its course ψ (clockwise from the local north) and speed v are constant between
//! manoeuvres; during one, `dψ/dt = ω` and `dv/dt = a` (both constant). With `c = north + i·east`,
//! `dc/dt = v·e^{iψ}`, so over a piece of length τ from (c₀, ψ₀, v₀):
//!
//! `c(τ) = c₀ + e^{iψ₀}·[((v₀ + aτ)·e^{iωτ} − v₀)/(iω) + a·(e^{iωτ} − 1)/ω²]`
//!
//! (the limit `c₀ + e^{iψ₀}·(v₀τ + aτ²/2)` for ω = 0). Where |ωτ| < 1 the bracket is summed as
//! its power series `Σₖ (iω)ᵏ/k!·(v₀τ^{k+1}/(k+1) + aτ^{k+2}/(k+2))` instead (no cancellation),
//! to 30 terms: the remainder is below 10⁻³⁰ of the leading term. The error is then that of f64
//! arithmetic (sub-µm over an hour); there is no integration step.
//!
//! The truth velocity ([`ShipState::vel_ned_mps`]) is the true one: the time derivative of the
//! ship's ECEF position (the local velocity through the Jacobian of the local-frame → ECEF map,
//! by central differences of ±10 m, relative error below 10⁻⁹) in the NED frame *at the ship*,
//! so its course differs from the local-frame course by the meridian convergence (≈ 0.03° at
//! 5 km east of the site at 36° N).

use nalgebra::{Complex, Vector2, Vector3};

use crate::geodesy::Geodetic;
use crate::scenario::{ShipSpec, Site};

/// One piece of a ship's motion: constant turn rate and acceleration from `t0_s` on.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    /// Start, s after the scenario start.
    t0_s: f64,
    /// Local-frame position at the start, `north + i·east`, m.
    c0: Complex<f64>,
    /// Course at the start, rad clockwise from the local north.
    course0_rad: f64,
    /// Speed at the start, m/s.
    speed0_mps: f64,
    /// Turn rate, rad/s (+ = clockwise = starboard).
    omega_rps: f64,
    /// Acceleration along the track, m/s².
    accel_mps2: f64,
}

impl Piece {
    /// Displacement, course and speed `tau_s` after the piece's start (τ may be negative).
    fn advance(&self, tau_s: f64) -> (Complex<f64>, f64, f64) {
        let (v0, a, w, t) = (self.speed0_mps, self.accel_mps2, self.omega_rps, tau_s);
        let bracket = if (w * t).abs() < 1.0 {
            // Σₖ (iω)ᵏ/k! · (v₀ t^{k+1}/(k+1) + a t^{k+2}/(k+2)).
            let iw = Complex::new(0.0, w);
            let mut term = Complex::new(1.0, 0.0); // (iω)ᵏ/k!
            let mut tk = t; // t^{k+1}
            let mut sum = Complex::new(0.0, 0.0);
            for k in 0..30 {
                let kf = f64::from(k);
                sum += term * (v0 * tk / (kf + 1.0) + a * tk * t / (kf + 2.0));
                term = term * iw / (kf + 1.0);
                tk *= t;
            }
            sum
        } else {
            let iw = Complex::new(0.0, w);
            let e = Complex::from_polar(1.0, w * t);
            (e * (v0 + a * t) - v0) / iw + (e - 1.0) * (a / (w * w))
        };
        let c = self.c0 + Complex::from_polar(1.0, self.course0_rad) * bracket;
        (c, self.course0_rad + w * t, v0 + a * t)
    }
}

/// A ship's true state at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShipState {
    /// The scenario's ship id.
    pub id: u32,
    /// Local frame: north of the site origin, m.
    pub north_m: f64,
    /// Local frame: east of the site origin, m.
    pub east_m: f64,
    /// Course in the local frame, rad clockwise from the local north (not wrapped).
    pub course_local_rad: f64,
    /// Speed in the local frame, m/s.
    pub speed_local_mps: f64,
    /// The reference point on the sea surface.
    pub geodetic: Geodetic,
    /// Same, ECEF m.
    pub ecef_m: Vector3<f64>,
    /// True velocity in the NED frame at the ship, m/s (down ≈ 0: the ship stays at `site.h_m`).
    pub vel_ned_mps: Vector3<f64>,
}

impl ShipState {
    /// Course over ground from the true velocity, deg clockwise from the ship's north, in [0, 360).
    pub fn course_deg(&self) -> f64 {
        self.vel_ned_mps.y.atan2(self.vel_ned_mps.x).to_degrees().rem_euclid(360.0)
    }

    /// Speed over ground from the true velocity (horizontal), m/s.
    pub fn speed_mps(&self) -> f64 {
        self.vel_ned_mps.x.hypot(self.vel_ned_mps.y)
    }
}

/// One ship bound to its site.
#[derive(Debug, Clone, PartialEq)]
pub struct Ship {
    /// The scenario's ship id.
    pub id: u32,
    origin: Geodetic,
    sea_h_m: f64,
    pieces: Vec<Piece>,
}

impl Ship {
    /// Bind a ship spec to its site. Manoeuvres are taken in start order (the scenario's
    /// validation rejects overlapping ones).
    pub fn new(site: &Site, spec: &ShipSpec) -> Self {
        let origin = Geodetic::from_deg(site.lat_deg, site.lon_deg, site.h_m);
        let mut first = Piece {
            t0_s: 0.0,
            c0: Complex::new(spec.north_m, spec.east_m),
            course0_rad: spec.course_deg.to_radians(),
            speed0_mps: spec.speed_mps,
            omega_rps: 0.0,
            accel_mps2: 0.0,
        };
        let mut manoeuvres = spec.manoeuvre.clone();
        manoeuvres.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        let mut pieces = Vec::new();
        for m in &manoeuvres {
            // The cruise up to the manoeuvre, then the manoeuvre itself.
            let (c, course, speed) = first.advance(m.start_s - first.t0_s);
            if m.start_s > first.t0_s {
                pieces.push(first);
            }
            let turn = Piece {
                t0_s: m.start_s,
                c0: c,
                course0_rad: course,
                speed0_mps: speed,
                omega_rps: m.turn_rate_dps.to_radians(),
                accel_mps2: m.accel_mps2,
            };
            let (c, course, speed) = turn.advance(m.duration_s);
            pieces.push(turn);
            first = Piece {
                t0_s: m.start_s + m.duration_s,
                c0: c,
                course0_rad: course,
                speed0_mps: speed,
                omega_rps: 0.0,
                accel_mps2: 0.0,
            };
        }
        pieces.push(first);
        Self { id: spec.id, origin, sea_h_m: site.h_m, pieces }
    }

    /// Local-frame position (north, east) m, course (rad, clockwise from the local north) and
    /// speed (m/s) at `t_s` after the scenario start (before the start: the first piece run
    /// backwards).
    pub fn local(&self, t_s: f64) -> (Vector2<f64>, f64, f64) {
        let p = self.pieces.iter().rev().find(|p| p.t0_s <= t_s).unwrap_or(&self.pieces[0]);
        let (c, course, speed) = p.advance(t_s - p.t0_s);
        (Vector2::new(c.re, c.im), course, speed)
    }

    /// The sea-surface point of a local-frame position (as the control points are placed).
    pub fn place(&self, north_m: f64, east_m: f64) -> Geodetic {
        let mut g = self.origin.offset_ned(&Vector3::new(north_m, east_m, 0.0));
        g.h_m = self.sea_h_m;
        g
    }

    /// True state at `t_ns` after the scenario start.
    pub fn state(&self, t_ns: i64) -> ShipState {
        let (ne, course, speed) = self.local(t_ns as f64 * 1e-9);
        let geodetic = self.place(ne.x, ne.y);
        let ecef = geodetic.to_ecef();
        // Jacobian of (north, east) → ECEF by central differences.
        const H: f64 = 10.0;
        let d = |dn: f64, de: f64| self.place(ne.x + dn, ne.y + de).to_ecef();
        let j_n = (d(H, 0.0) - d(-H, 0.0)) / (2.0 * H);
        let j_e = (d(0.0, H) - d(0.0, -H)) / (2.0 * H);
        let vel_ecef = j_n * (speed * course.cos()) + j_e * (speed * course.sin());
        ShipState {
            id: self.id,
            north_m: ne.x,
            east_m: ne.y,
            course_local_rad: course,
            speed_local_mps: speed,
            geodetic,
            ecef_m: ecef,
            vel_ned_mps: geodetic.r_ecef_ned().transpose() * vel_ecef,
        }
    }
}

/// The scenario's ships, in file order.
pub fn ships(site: &Site, specs: &[ShipSpec]) -> Vec<Ship> {
    specs.iter().map(|s| Ship::new(site, s)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn piece(w: f64, a: f64) -> Piece {
        Piece {
            t0_s: 0.0,
            c0: Complex::new(0.0, 0.0),
            course0_rad: 0.3,
            speed0_mps: 7.0,
            omega_rps: w,
            accel_mps2: a,
        }
    }

    /// The series and the closed form agree where both are accurate (|ωτ| near 1).
    #[test]
    fn series_meets_closed_form() {
        for (w, a) in [(0.05, 0.2), (-0.05, -0.1), (0.05, 0.0)] {
            let p = piece(w, a);
            let below = p.advance(19.999_999).0;
            let above = p.advance(20.000_001).0;
            // 2 µs apart at ≤ 11 m/s: 22 µm.
            assert!((below - above).norm() < 3e-5, "{w} {a}: {}", (below - above).norm());
        }
    }

    /// Fine midpoint integration of dc/dt = v e^{iψ} matches the closed form to < 1 mm.
    #[test]
    fn closed_form_matches_fine_integration() {
        for (w, a) in [(0.0, 0.0), (0.05, 0.0), (0.052, 0.15), (-0.3, -0.05), (1e-9, 0.1)] {
            let p = piece(w, a);
            let tau = 40.0;
            let n = 400_000;
            let dt = tau / f64::from(n);
            let mut c = Complex::new(0.0, 0.0);
            for k in 0..n {
                let t = (f64::from(k) + 0.5) * dt;
                c += Complex::from_polar(7.0 + a * t, 0.3 + w * t) * dt;
            }
            let (exact, _, _) = p.advance(tau);
            assert!((exact - c).norm() < 1e-3, "{w} {a}: {}", (exact - c).norm());
        }
    }
}
