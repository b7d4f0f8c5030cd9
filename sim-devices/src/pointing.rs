//! The gimbal pointing program: true gimbal axis angles over time. `track` stares at a ship's
//! true position at each instant ([`crate::ships`]).

use nalgebra::Vector3;

use crate::chain::Chain;
use crate::geodesy::Geodetic;
use crate::scenario::{GimbalProgram, Site};
use crate::ships::Ship;
use crate::trajectory::BodyState;

/// Triangle wave of amplitude `a` and slope ±`rate` (same units per second), zero at t = 0.
pub fn triangle(a: f64, rate: f64, t_s: f64) -> f64 {
    if a <= 0.0 || rate <= 0.0 {
        return 0.0;
    }
    let period = 4.0 * a / rate;
    2.0 * a / std::f64::consts::PI * (2.0 * std::f64::consts::PI * t_s / period).sin().asin()
}

/// A pointing program bound to its site.
#[derive(Debug, Clone)]
pub struct Pointing {
    program: GimbalProgram,
    target_ecef: Option<Vector3<f64>>,
    /// The tracked ship (`track`).
    ship: Option<Ship>,
}

impl Pointing {
    /// Bind a program to a site and the scenario's ships (`track` looks its ship up by id; a
    /// scenario whose tracked ship is missing does not validate, and then the gimbal holds
    /// (0, 0)).
    pub fn new(site: &Site, program: &GimbalProgram, ships: &[Ship]) -> Self {
        let target_ecef = match *program {
            GimbalProgram::Stare { north_m, east_m, up_m, .. } => {
                let s = Geodetic::from_deg(site.lat_deg, site.lon_deg, site.h_m);
                let mut g = s.offset_ned(&Vector3::new(north_m, east_m, 0.0));
                g.h_m = site.h_m + up_m;
                Some(g.to_ecef())
            }
            _ => None,
        };
        let ship = match *program {
            GimbalProgram::Track { ship, .. } => ships.iter().find(|s| s.id == ship).cloned(),
            _ => None,
        };
        Self { program: program.clone(), target_ecef, ship }
    }

    /// True gimbal (azimuth, elevation), rad, at `t_ns` after start for this body state.
    pub fn angles(&self, t_ns: i64, body: &BodyState, chain: &Chain) -> (f64, f64) {
        let t = t_ns as f64 * 1e-9;
        match self.program {
            GimbalProgram::Fixed { azimuth_deg, elevation_deg } => {
                (azimuth_deg.to_radians(), elevation_deg.to_radians())
            }
            GimbalProgram::Stare { sweep_amplitude_deg, sweep_rate_dps, .. } => {
                let (az, el) = chain.look_at(body, &self.target_ecef.expect("stare target"));
                (az + triangle(sweep_amplitude_deg, sweep_rate_dps, t).to_radians(), el)
            }
            GimbalProgram::Track { sweep_amplitude_deg, sweep_rate_dps, .. } => {
                let Some(ship) = &self.ship else { return (0.0, 0.0) };
                let (az, el) = chain.look_at(body, &ship.state(t_ns).ecef_m);
                (az + triangle(sweep_amplitude_deg, sweep_rate_dps, t).to_radians(), el)
            }
            GimbalProgram::Scan { centre_azimuth_deg, amplitude_deg, rate_dps, elevation_deg } => (
                (centre_azimuth_deg + triangle(amplitude_deg, rate_dps, t)).to_radians(),
                elevation_deg.to_radians(),
            ),
        }
    }
}
